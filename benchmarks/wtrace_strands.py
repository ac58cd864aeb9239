"""wtrace's coherence optimisations on standalone ray batches, for the peer comparisons.

* :func:`primary` -- closest hits of rays in traversal order with PET and seed
  (``wtrace.coherence.trace_strands``, the coherence kernel).
* :func:`shadow` -- occlusion of shadow rays toward one light, in traversal
  order, with OCC (re-test the last occluder first) and SET (any-hit
  traversal).  The kernel below is the render kernel's shadow step on its
  own, built from wtrace's own ``traverse`` / ``triangle_hit``.

Both return the answers and the (nodes, leaves, tests) counters, so their
throughput compares directly with Warp's and Embree's on the very same rays.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from wtrace.coherence import trace_strands
from wtrace.device import bvh_arrays
from wtrace.kernels.intersect import make_ray, triangle_hit
from wtrace.kernels.traverse import traverse
from wtrace.kernels.types import MISS, T_FAR, BvhArrays
from wtrace.parallel import launch_strands

wp.config.enable_backward = False
wp.config.quiet = True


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
    s = strand_offset + wp.tid() * strand_stride
    n = origins.shape[0]
    begin = s * strand
    end = wp.min(begin + strand, n)
    occluder = int(MISS)
    for k in range(begin, end):
        ray = make_ray(origins[k], directions[k])
        blocked = int(0)
        tests = int(0)
        cached = int(0)
        if occ != 0 and occluder >= 0:
            tests = 1
            r = triangle_hit(ray, bvh.tri_a[occluder], bvh.tri_b[occluder], bvh.tri_c[occluder], 0.0, t_max[k])
            if r[0] < T_FAR:
                blocked = 1
                cached = 1
        nodes = int(0)
        leaves = int(0)
        if blocked == 0:
            h = traverse(bvh, ray, 0.0, t_max[k], -1, pet, any_hit)
            nodes = h.nodes
            leaves = h.leaves
            tests += h.tests
            if h.slot >= 0:
                blocked = 1
            occluder = h.slot
        blocked_out[k] = blocked
        counters_out[k] = wp.vec4i(nodes, leaves, tests, cached)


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
