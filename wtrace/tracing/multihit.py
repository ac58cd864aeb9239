"""``trace_all``: every triangle each ray crosses, nearest first, in one tree walk per ray.

The kernel (``kernels/multihit.py``) keeps the nearest hits in a fixed-size
buffer per ray.  Most rays cross few surfaces, so a first pass gives every ray
a small buffer; the rays that filled it run again with room for ``max_hits + 1``
(one more than kept, which tells whether a ray was truncated), or, unbounded,
with a doubled buffer until no ray fills it.  Memory is the buffer, not rays x
``max_hits``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ..accel.bvh import Bvh
from ..accel.device import bvh_arrays, face_indices, wide_arrays
from ..kernels.multihit import multi_hit_kernel
from ..base.parallel import map_slices, resolve_threads
from .closest import check_bvh, check_device, ray_batch

#: Buffer entries per ray in the first pass.
FIRST_PASS_HITS = 16
#: Relative distance within which two edge reports of adjacent triangles are one crossing.
SAME_CROSSING_REL = 1e-4


@dataclass(repr=False)
class AllHits:
    """Every hit of every ray, grouped by ray in input order, nearest first within a ray.

    Attributes
    ----------
    ray : (M,) int64, the ray of each hit.
    triangle : (M,) int64, original triangle id of each hit.
    t : (M,) float32, hit distance in units of the ray's direction.
    counts : (N,) int64, hits per ray (``ray`` is ``np.repeat(arange(N), counts)``).
    truncated : (N,) bool, the ray crosses more than ``max_hits`` surfaces (only the nearest are kept).
    """

    ray: np.ndarray
    triangle: np.ndarray
    t: np.ndarray
    counts: np.ndarray
    truncated: np.ndarray

    def __repr__(self) -> str:
        return f"AllHits(rays={len(self.counts)}, hits={len(self.t)}, truncated={int(self.truncated.sum())})"


def _check_max_hits(max_hits) -> int | None:
    if max_hits is None:
        return None
    if isinstance(max_hits, bool) or not isinstance(max_hits, (int, np.integer)) or max_hits < 1:
        raise ValueError(f"max_hits must be a positive int or None (no limit), got {max_hits!r}")
    return int(max_hits)


def trace_all(
    bvh: Bvh,
    origins: np.ndarray,
    directions: np.ndarray,
    max_hits: int | None = 100,
    *,
    tmin: float | np.ndarray | None = None,
    tmax: float | np.ndarray | None = None,
    threads: int | None = 1,
    device: str = "cpu",
) -> AllHits:
    """All hits along each ray with ``tmin < t <= tmax`` (``t = 0`` too when tmin is 0), up to the nearest ``max_hits``.

    A ray through a shared edge or vertex reports one hit per surface crossing
    (see ``wtrace.kernels.multihit``); a ray that touches a ridge from outside
    reports both faces.  ``max_hits=None`` keeps every hit.  Rays that miss, or
    have a non-finite component or zero direction, have no hits.

    Parameters
    ----------
    bvh : Bvh
        The tree (from :func:`build_bvh`).
    origins, directions : (N, 3) float32
        Ray origins and directions (any float dtype is converted); directions need not be unit length.
    max_hits : int or None
        Hits kept per ray, nearest first (None: every hit).
    tmin, tmax : float or (N,) float32, optional
        The ray interval (defaults 0 and infinity).
    threads : int or None
        CPU threads (default 1; None: all cores); the result does not depend on it.
    device : str
        Warp device (default "cpu"); the kernels run unchanged on "cuda" where one exists.

    Returns
    -------
    AllHits
        ``M`` hits in all: ``ray``, ``triangle`` and ``t`` of shape (M,), ``counts`` and ``truncated`` of shape (N,).

    Warns
    -----
    RuntimeWarning
        Origins outside the traceable range, as :func:`wtrace.trace`.
    """
    check_bvh(bvh)
    check_device(device)
    limit = _check_max_hits(max_hits)
    workers = resolve_threads(threads)
    o, d, t0, t1, scale = ray_batch(origins, directions, tmin, tmax, bvh)
    n = len(o)
    counts = np.zeros(n, np.int64)
    truncated = np.zeros(n, bool)
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # rows, counts, id and t buffers
    if n:
        inputs = [
            bvh_arrays(bvh, device),
            wide_arrays(bvh, device),
            face_indices(bvh, device),
            wp.array(o, dtype=wp.vec3, device=device),
            wp.array(d, dtype=wp.vec3, device=device),
            wp.array(t0, dtype=float, device=device),
            wp.array(t1, dtype=float, device=device),
        ]
        rows = np.arange(n, dtype=np.int32)
        room = None if limit is None else limit + 1  # the largest buffer ever needed
        cap = FIRST_PASS_HITS if room is None else min(FIRST_PASS_HITS, room)
        while len(rows):
            c, ids, t = _pass(inputs, rows, cap, workers, device)
            final = (c < cap) | (cap == room)  # a ray that filled a buffer smaller than needed runs again
            if limit is not None and cap == room:  # (room is None exactly when limit is)
                truncated[rows[c > limit]] = True
                c = np.minimum(c, limit)
            parts.append((rows[final], c[final], ids[final], t[final]))
            rows = rows[~final]
            cap = 2 * cap if room is None else room
    ray, tri, t = _gather(parts, counts)
    if scale is not None:
        t = (t.astype(np.float64) * scale[ray]).astype(np.float32)
    return AllHits(ray=ray, triangle=tri, t=t, counts=counts, truncated=truncated)


def _pass(inputs: list, rows: np.ndarray, cap: int, workers: int, device: str):
    """One launch (per thread) of the kernel over ``rows`` with ``cap`` buffer entries each."""
    m = len(rows)
    rows_wp: wp.array = wp.array(rows, dtype=wp.int32, device=device)
    t_buf = wp.empty((m, cap), dtype=float, device=device)
    id_buf = wp.empty((m, cap), dtype=wp.int32, device=device)
    flag_buf = wp.empty((m, cap), dtype=wp.int32, device=device)
    count = wp.empty(m, dtype=wp.int32, device=device)

    def run(a: int, b: int) -> None:
        if b > a:
            wp.launch(
                multi_hit_kernel, dim=b - a,
                inputs=inputs + [rows_wp[a:b], float(SAME_CROSSING_REL)],
                outputs=[t_buf[a:b], id_buf[a:b], flag_buf[a:b], count[a:b]],
                device=device,
            )

    wp.load_module(multi_hit_kernel.module, device=device)  # compile before threads start
    map_slices(run, m, workers, device)
    return count.numpy().astype(np.int64), id_buf.numpy(), t_buf.numpy()


def _gather(parts, counts: np.ndarray):
    """Hits of every pass, regrouped by ray in input order (each ray's own hits stay nearest first)."""
    if not parts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32)
    rows = np.concatenate([p[0] for p in parts]).astype(np.int64)
    c = np.concatenate([p[1] for p in parts])
    ids = np.concatenate([p[2][np.arange(p[2].shape[1]) < p[1][:, None]] for p in parts]).astype(np.int64)
    t = np.concatenate([p[3][np.arange(p[3].shape[1]) < p[1][:, None]] for p in parts])
    counts[rows] = c
    ray = np.repeat(rows, c)
    order = np.argsort(ray, kind="stable")
    return ray[order], ids[order], t[order]
