"""wtrace's coherence optimisations on standalone ray batches, for the peer comparisons.

* :func:`primary` -- closest hits of rays in traversal order with PET and seed
  (``wtrace.study.coherence.trace_strands``, the coherence kernel).
* :func:`shadow` -- occlusion of shadow rays toward one light, in traversal
  order, with OCC (re-test the last occluder first) and SET (any-hit
  traversal): :func:`wtrace.tracing.shadows.trace_shadow_strands`, the render
  kernel's shadow query on its own.

Both return the answers and the (nodes, leaves, tests) counters, so their
throughput compares directly with Warp's and Embree's on the very same rays.
"""

from __future__ import annotations

import numpy as np

from ..study.coherence import trace_strands
from ..base.optimizations import Optimizations
from ..tracing.shadows import trace_shadow_strands


def primary(bvh, origins, directions, opts=Optimizations.parse("pet,seed"), threads=1):
    """Closest hits of ``origins``/``directions`` (already in traversal order), one strand per thread.

    Returns (triangle (N,) int32, steps (N,) int32).
    """
    n = len(origins)
    strand = max(1, -(-n // threads))
    tri, _same, nodes, leaves, tests, _t = trace_strands(
        bvh, np.ascontiguousarray(origins, np.float32), np.ascontiguousarray(directions, np.float32),
        strand, pet=opts.pet, seed=opts.seed, threads=threads,
    )
    return tri, nodes + leaves + tests


def shadow(bvh, origins, directions, tmax, opts=Optimizations.parse("pet,occ,set"), threads=1):
    """Occlusion of shadow rays (in traversal order) with the OCC / SET switches (:func:`wtrace.tracing.shadows.trace_shadow_strands`).

    Returns (blocked (N,) bool, steps (N,) int32, occ_hits int).
    """
    r = trace_shadow_strands(bvh, origins, directions, tmax, optimizations=opts, threads=threads)
    return r.blocked, r.steps.astype(np.int32), int(r.cached.sum())


def warm_up(bvh) -> None:
    """Load this module's kernel and the coherence kernel (excluded from timings)."""
    o = np.zeros((2, 3), np.float32)
    d = np.tile(np.array([[0.0, 0.0, 1.0]], np.float32), (2, 1))
    primary(bvh, o, d)
    shadow(bvh, o, d, np.ones(2, np.float32))
