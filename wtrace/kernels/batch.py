"""The batch kernel behind ``trace()``: one thread per ray, binary or wide tree."""

import functools

import warp as wp

from .intersect import make_ray
from .traverse import hit_triangle, traverse
from .types import MISS, T_FAR, BvhArrays
from ..base.limits import WIDE_STACK_SIZE, WIDE_WIDTH
from .wide import traverse_wide_func, wide_arrays_type


@functools.lru_cache(maxsize=None)
def trace_kernel(wide: bool, width: int = WIDE_WIDTH, stack: int = WIDE_STACK_SIZE, counters: bool = True):
    """Closest- or any-hit of independent rays; ``wide`` walks the ``width``-wide tree with a ``stack``-entry stack.

    Without ``counters`` the kernel leaves the counter outputs alone and counts nothing (compiled out).
    """
    wide_arrays = wide_arrays_type(width)
    traverse_wide = traverse_wide_func(width, stack, counters)

    def kernel(
        # In:
        bvh: BvhArrays,
        wbvh: wide_arrays,
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        t_min: wp.array(dtype=float),
        t_max: wp.array(dtype=float),
        pet: int,
        any_hit: int,
        # Out:
        t_out: wp.array(dtype=float),
        prim_out: wp.array(dtype=wp.int32),
        u_out: wp.array(dtype=float),
        v_out: wp.array(dtype=float),
        nodes_out: wp.array(dtype=wp.int32),
        leaves_out: wp.array(dtype=wp.int32),
        tests_out: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        ray = make_ray(origins[i], directions[i])
        if wp.static(wide):
            h = traverse_wide(bvh, wbvh, ray, t_min[i], t_max[i], MISS, pet, any_hit)
        else:
            h = traverse(bvh, ray, t_min[i], t_max[i], MISS, pet, any_hit)
        prim = hit_triangle(bvh, h.slot)
        t = wp.where(h.slot >= 0, h.t, T_FAR)
        t_out[i] = t
        prim_out[i] = prim
        u_out[i] = h.u
        v_out[i] = h.v
        if wp.static(counters):
            nodes_out[i] = h.nodes
            leaves_out[i] = h.leaves
            tests_out[i] = h.tests

    kernel.__name__ = (f"trace_wide{width}_s{stack}" if wide else "trace_binary") + ("" if counters else "_quiet")
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")
