"""The peers wtrace is measured against: Warp's mesh BVH and Embree (through ``embreex``).

* :class:`WarpMeshPeer`: ``wp.Mesh`` (SAH BVH on the CPU) queried with
  ``wp.mesh_query_ray`` / ``wp.mesh_query_ray_anyhit``.  The kernels live at
  module level so Warp compiles (and caches) them once.  Each query takes and
  returns NumPy arrays, like ``wtrace.trace``, so every peer's timing includes
  the same upload / read-back work.
* :class:`EmbreePeer`: ``embreex`` traces one ray at a time in a compiled loop
  on the calling thread; its scene commit (the BVH build) uses Embree's own
  thread pool, i.e. every core.  embreex is optional: :func:`embree_available`
  says whether it is installed and :func:`require_embree` raises a one-line
  :class:`~wtrace.bench.rows.BenchError` when it is not.
* Native Embree 4 (:mod:`wtrace.bench.native_embree`, the library the embreex
  wheel ships, called through ``ctypes``): only its default build is timed here
  (shared buffers, no robust flag), the figure issue 22's build target names.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import warp as wp

from ..accel.bvh import build_bvh
from ..base.limits import T_FAR
from .native_embree import build_times, native_embree_available
from .rows import BenchError, median_seconds


DEVICE = "cpu"


@wp.kernel
def closest_kernel(
    mesh: wp.uint64,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    t_max: wp.array(dtype=float),
    t_out: wp.array(dtype=float),
    face_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    q = wp.mesh_query_ray(mesh, origins[i], directions[i], t_max[i])
    if q.result:
        t_out[i] = q.t
        face_out[i] = q.face
    else:
        t_out[i] = wp.inf
        face_out[i] = -1


@wp.kernel
def anyhit_kernel(
    mesh: wp.uint64,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    t_max: wp.array(dtype=float),
    hit_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    hit_out[i] = wp.where(wp.mesh_query_ray_anyhit(mesh, origins[i], directions[i], t_max[i]), 1, 0)


def _tmax(tmax, n: int) -> np.ndarray:
    if tmax is None:
        return np.full(n, T_FAR, np.float32)
    a = np.asarray(tmax, np.float32)
    return np.full(n, float(a), np.float32) if a.ndim == 0 else np.ascontiguousarray(a)


class WarpMeshPeer:
    """A ``wp.Mesh`` (SAH BVH on the CPU) over a triangle mesh; ``build_seconds`` is its construction time."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, constructor: str = "sah"):
        v = np.ascontiguousarray(vertices, np.float32)
        f = np.ascontiguousarray(faces, np.int32).reshape(-1)
        points: wp.array = wp.array(v, dtype=wp.vec3, device=DEVICE)
        indices: wp.array = wp.array(f, dtype=wp.int32, device=DEVICE)
        start = time.perf_counter()
        self.mesh = wp.Mesh(points=points, indices=indices, bvh_constructor=constructor)
        self.build_seconds = time.perf_counter() - start

    def _inputs(self, origins: np.ndarray, directions: np.ndarray, tmax) -> list:
        """The mesh and the ray arrays, as both query kernels take them."""
        return [
            self.mesh.id,
            wp.array(np.ascontiguousarray(origins, np.float32), dtype=wp.vec3, device=DEVICE),
            wp.array(np.ascontiguousarray(directions, np.float32), dtype=wp.vec3, device=DEVICE),
            wp.array(_tmax(tmax, len(origins)), dtype=float, device=DEVICE),
        ]

    def closest(self, origins: np.ndarray, directions: np.ndarray, tmax=None) -> tuple[np.ndarray, np.ndarray]:
        """(t, face) per ray; t = inf and face = -1 on a miss."""
        n = len(origins)
        t = wp.empty(n, dtype=float, device=DEVICE)
        face = wp.empty(n, dtype=wp.int32, device=DEVICE)
        wp.launch(
            closest_kernel,
            dim=n,
            inputs=self._inputs(origins, directions, tmax),
            outputs=[t, face],
            device=DEVICE,
        )
        return t.numpy(), face.numpy()

    def anyhit(self, origins: np.ndarray, directions: np.ndarray, tmax=None) -> np.ndarray:
        """(N,) bool: some triangle within ``tmax``."""
        n = len(origins)
        hit = wp.empty(n, dtype=wp.int32, device=DEVICE)
        wp.launch(
            anyhit_kernel,
            dim=n,
            inputs=self._inputs(origins, directions, tmax),
            outputs=[hit],
            device=DEVICE,
        )
        return hit.numpy() != 0


def warm_up() -> None:
    """Compile / load this module's kernels (excluded from every timing)."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    peer = WarpMeshPeer(v, np.array([[0, 1, 2]], np.int32))
    o = np.array([[0.2, 0.2, -1.0]], np.float32)
    d = np.array([[0.0, 0.0, 1.0]], np.float32)
    peer.closest(o, d)
    peer.anyhit(o, d, 10.0)


def embree_available() -> bool:
    try:
        import embreex  # noqa: F401
    except ImportError:
        return False
    return True


def require_embree(what: str = "--peers") -> None:
    """Raise a one-line :class:`BenchError` unless embreex is installed."""
    if not embree_available():
        raise BenchError(f"{what} needs Embree: pip install embreex (or 'wtrace[bench]')")


class EmbreePeer:
    """An Embree scene over a triangle mesh; ``build_seconds`` is mesh upload + commit."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh

        tris = np.ascontiguousarray(np.asarray(vertices, np.float32)[np.asarray(faces)])
        probe_o = np.zeros((1, 3), np.float32)
        probe_d = np.array([[0.0, 0.0, 1.0]], np.float32)
        start = time.perf_counter()
        self.scene = rtcs.EmbreeScene()
        self._mesh = TriangleMesh(self.scene, tris)
        self.scene.run(probe_o, probe_d)  # embreex commits the scene on the first query
        self.build_seconds = time.perf_counter() - start

    def closest(self, origins: np.ndarray, directions: np.ndarray, tmax=None) -> tuple[np.ndarray, np.ndarray]:
        """(t, face) per ray; t = inf and face = -1 on a miss."""
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(directions, np.float32)
        dists = None if tmax is None else _dists(tmax, len(o))
        r = self.scene.run(o, d, dists=dists, output=True)
        face = np.asarray(r["primID"], np.int32)
        face = np.where(np.asarray(r["geomID"]) < 0, -1, face).astype(np.int32)
        t = np.where(face >= 0, r["tfar"], np.inf).astype(np.float32)
        return t, face

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tmax) -> np.ndarray:
        """(N,) bool: some triangle within ``tmax`` (embreex returns 0 for occluded, -1 for free)."""
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(directions, np.float32)
        ids = self.scene.run(o, d, dists=_dists(tmax, len(o)), query="OCCLUDED")
        return np.asarray(ids) >= 0


def _dists(tmax, n: int) -> np.ndarray:
    a = np.asarray(tmax, np.float32)
    return np.full(n, float(a), np.float32) if a.ndim == 0 else np.ascontiguousarray(a, np.float32).copy()


def time_build(vertices, faces, repeat: int, *, embree: bool = True) -> tuple[dict, Any, Any]:
    """Median BVH build seconds of wtrace (1 and 2 threads), ``wp.Mesh`` (SAH) and, when present, Embree.

    Keys ``wtrace_build_s``, ``wtrace_build2_s``, ``warp_mesh_build_s``, ``embree_build_s`` (embreex:
    upload + commit of a robust scene) and ``embree_native_build_s`` (native Embree 4's default build on
    every core, shared buffers; when the library is found).
    Returns (dict, warp peer, embree peer or None): the peers built last, for queries.
    """
    warm_up()
    out = {}
    out["wtrace_build_s"], _ = median_seconds(lambda: build_bvh(vertices, faces, threads=1), repeat)
    out["wtrace_build2_s"], _ = median_seconds(lambda: build_bvh(vertices, faces, threads=2), repeat)
    out["warp_mesh_build_s"], warp = median_seconds(lambda: WarpMeshPeer(vertices, faces), repeat)
    emb = None
    if embree and embree_available():
        out["embree_build_s"], emb = median_seconds(lambda: EmbreePeer(vertices, faces), repeat)
    if embree and native_embree_available():
        out["embree_native_build_s"] = float(np.median(build_times(vertices, faces, repeat)))
    return out, warp, emb
