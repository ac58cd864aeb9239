"""Warp's built-in mesh BVH as a peer: ``wp.mesh_query_ray`` / ``wp.mesh_query_ray_anyhit``.

The kernels live at module level so Warp compiles (and caches) them once.
Each query function takes and returns NumPy arrays, like ``wtrace.trace``, so
the timings of all peers include the same upload / read-back work.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

wp.config.enable_backward = False
wp.config.quiet = True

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
        return np.full(n, 3.0e38, np.float32)
    a = np.asarray(tmax, np.float32)
    return np.full(n, float(a), np.float32) if a.ndim == 0 else np.ascontiguousarray(a)


class WarpMeshPeer:
    """A ``wp.Mesh`` (SAH BVH on the CPU) over a triangle mesh; ``build_seconds`` is its construction time."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, constructor: str = "sah"):
        v = np.ascontiguousarray(vertices, np.float32)
        f = np.ascontiguousarray(faces, np.int32).reshape(-1)
        points = wp.array(v, dtype=wp.vec3, device=DEVICE)
        indices = wp.array(f, dtype=wp.int32, device=DEVICE)
        start = time.perf_counter()
        self.mesh = wp.Mesh(points=points, indices=indices, bvh_constructor=constructor)
        self.build_seconds = time.perf_counter() - start

    def closest(self, origins: np.ndarray, directions: np.ndarray, tmax=None) -> tuple[np.ndarray, np.ndarray]:
        """(t, face) per ray; t = inf and face = -1 on a miss."""
        n = len(origins)
        t = wp.empty(n, dtype=float, device=DEVICE)
        face = wp.empty(n, dtype=wp.int32, device=DEVICE)
        wp.launch(
            closest_kernel,
            dim=n,
            inputs=[
                self.mesh.id,
                wp.array(np.ascontiguousarray(origins, np.float32), dtype=wp.vec3, device=DEVICE),
                wp.array(np.ascontiguousarray(directions, np.float32), dtype=wp.vec3, device=DEVICE),
                wp.array(_tmax(tmax, n), dtype=float, device=DEVICE),
            ],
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
            inputs=[
                self.mesh.id,
                wp.array(np.ascontiguousarray(origins, np.float32), dtype=wp.vec3, device=DEVICE),
                wp.array(np.ascontiguousarray(directions, np.float32), dtype=wp.vec3, device=DEVICE),
                wp.array(_tmax(tmax, n), dtype=float, device=DEVICE),
            ],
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
