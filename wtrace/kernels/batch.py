"""The batch kernel behind ``trace()``: one thread per ray, binary or 4-wide tree."""

import functools

import warp as wp

from .intersect import make_ray
from .traverse import hit_triangle, traverse
from .types import MISS, T_FAR, BvhArrays
from .wide import WideArrays, traverse_wide


@functools.lru_cache(maxsize=None)
def trace_kernel(wide: bool):
    """Closest- or any-hit of independent rays; ``wide`` walks the 4-wide tree."""

    def kernel(
        # In:
        bvh: BvhArrays,
        wbvh: WideArrays,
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
        nodes_out[i] = h.nodes
        leaves_out[i] = h.leaves
        tests_out[i] = h.tests

    kernel.__name__ = f"trace_{'wide' if wide else 'binary'}"
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")
