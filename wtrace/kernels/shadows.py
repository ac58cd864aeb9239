"""The shadow strand kernel: shadow rays in order, one strand per thread, with OCC and SET.

It runs the render kernel's shadow query (``strands.occluded``) on a batch
of shadow rays alone, so its throughput compares with peers on the very
same rays; the occluder cache is carried along each strand.  One variant
per occluder-cache granularity (``strands.OCC_CACHES``), compiled with
``wp.static``.
"""

import functools

import warp as wp

from .intersect import make_ray
from .strands import occlusion_query, strand_range
from .types import MISS, BvhArrays, Switches

wp.config.enable_backward = False


@functools.lru_cache(maxsize=None)
def shadow_kernel(occ_cache: str = "triangle"):
    """The shadow strand kernel whose OCC re-tests the last occluder's ``occ_cache`` ("triangle" or "leaf")."""
    query = occlusion_query(occ_cache)

    def kernel(
        # In:
        bvh: BvhArrays,
        leaf_range: wp.array(dtype=wp.vec2i),  # (first slot, count) of each slot's leaf ("leaf" variant)
        origins: wp.array(dtype=wp.vec3),  # shadow rays in tracing order
        directions: wp.array(dtype=wp.vec3),
        t_max: wp.array(dtype=float),
        sw: Switches,
        strand: int,
        strand_offset: int,  # this launch runs strands offset, offset + stride, ...
        strand_stride: int,
        # Out:
        blocked_out: wp.array(dtype=wp.int32),  # leaf slot of the blocker found, -1 when free
        counters_out: wp.array(dtype=wp.vec4i),  # nodes, leaves, tests, answered by OCC
    ):
        rays = strand_range(wp.tid(), strand, strand_offset, strand_stride, origins.shape[0])
        occluder = int(MISS)
        for k in range(rays[0], rays[1]):
            ans = wp.static(query)(bvh, leaf_range, make_ray(origins[k], directions[k]), t_max[k], occluder, sw)
            occluder = ans.occluder
            blocked_out[k] = wp.where(ans.blocked != 0, ans.occluder, MISS)
            counters_out[k] = wp.vec4i(ans.nodes, ans.leaves, ans.tests, ans.cached)

    kernel.__name__ = f"shadow_strands_{occ_cache}"
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")


#: The thesis's variant (triangle cache).
shadow_strand_kernel = shadow_kernel("triangle")
