"""Embree (through ``embreex``) as a peer: closest hit and occlusion.

``embreex`` traces one ray at a time in a compiled loop on the calling
thread; its scene commit (the BVH build) uses Embree's own thread pool, i.e.
every core.  ``available()`` is False when embreex is not installed.
"""

from __future__ import annotations

import time

import numpy as np


def available() -> bool:
    try:
        import embreex  # noqa: F401
    except ImportError:
        return False
    return True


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
