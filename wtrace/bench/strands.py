"""wtrace's coherence optimisations on standalone ray batches, for the peer comparisons.

* :func:`primary` -- closest hits of rays in traversal order with PET and seed
  (``wtrace.coherence.trace_strands``, the coherence kernel).
* :func:`shadow` -- occlusion of shadow rays toward one light, in traversal
  order, with OCC (re-test the last occluder first) and SET (any-hit
  traversal).  The kernel below runs the render kernel's shadow query
  (``wtrace.kernels.strands.occluded``) on its own.

Both return the answers and the (nodes, leaves, tests) counters, so their
throughput compares directly with Warp's and Embree's on the very same rays.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..coherence import trace_strands
from ..device import bvh_arrays
from ..kernels.intersect import make_ray
from ..kernels.strands import occluded, strand_range
from ..kernels.types import MISS, BvhArrays
from ..parallel import launch_strands

wp.config.enable_backward = False


# TODO(lead): use wtrace.shadows -- this kernel belongs in wtrace/kernels/.
@wp.kernel
def shadow_strand_kernel(
    bvh: BvhArrays,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    t_max: wp.array(dtype=float),
    strand: int,
    pet: int,
    occ: int,
    any_hit: int,
    strand_offset: int,  # this launch runs strands offset, offset + stride, ...
    strand_stride: int,
    blocked_out: wp.array(dtype=wp.int32),
    counters_out: wp.array(dtype=wp.vec4i),  # nodes, leaves, tests, answered by OCC
):
    rays = strand_range(wp.tid(), strand, strand_offset, strand_stride, origins.shape[0])
    occluder = int(MISS)
    for k in range(rays[0], rays[1]):
        ans = occluded(bvh, make_ray(origins[k], directions[k]), t_max[k], occluder, pet, occ, any_hit)
        occluder = ans.occluder
        blocked_out[k] = ans.blocked
        counters_out[k] = wp.vec4i(ans.nodes, ans.leaves, ans.tests, ans.cached)


def primary(bvh, origins, directions, *, pet=True, seed=True, threads=1):
    """Closest hits of ``origins``/``directions`` (already in traversal order), one strand per thread.

    Returns (triangle (N,) int32, steps (N,) int32).
    """
    n = len(origins)
    strand = max(1, -(-n // threads))
    tri, _same, nodes, leaves, tests = trace_strands(
        bvh, np.ascontiguousarray(origins, np.float32), np.ascontiguousarray(directions, np.float32),
        strand, pet=pet, seed=seed, threads=threads,
    )
    return tri, nodes + leaves + tests


def shadow(bvh, origins, directions, tmax, *, pet=True, occ=True, set_=True, threads=1):
    """Occlusion of shadow rays (in traversal order) with the OCC / SET switches.

    Returns (blocked (N,) bool, steps (N,) int32, occ_hits int).
    """
    n = len(origins)
    blocked = wp.zeros(n, dtype=wp.int32, device="cpu")
    counters = wp.zeros(n, dtype=wp.vec4i, device="cpu")
    if n == 0:
        return np.zeros(0, bool), np.zeros(0, np.int32), 0
    strand = max(1, -(-n // threads))
    inputs = [
        bvh_arrays(bvh, "cpu"),
        wp.array(np.ascontiguousarray(origins, np.float32), dtype=wp.vec3, device="cpu"),
        wp.array(np.ascontiguousarray(directions, np.float32), dtype=wp.vec3, device="cpu"),
        wp.array(np.ascontiguousarray(tmax, np.float32), dtype=float, device="cpu"),
        int(strand),
        int(pet),
        int(occ),
        int(set_),
    ]
    launch_strands(shadow_strand_kernel, -(-n // strand), inputs, [blocked, counters], threads, "cpu")
    c = counters.numpy()
    return blocked.numpy() != 0, c[:, :3].sum(axis=1).astype(np.int32), int(c[:, 3].sum())


def warm_up(bvh) -> None:
    """Load this module's kernel and the coherence kernel (excluded from timings)."""
    o = np.zeros((2, 3), np.float32)
    d = np.tile(np.array([[0.0, 0.0, 1.0]], np.float32), (2, 1))
    primary(bvh, o, d)
    shadow(bvh, o, d, np.ones(2, np.float32))
