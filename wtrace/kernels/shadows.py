"""The shadow strand kernel: shadow rays in order, one strand per thread, with OCC and SET.

It runs the render kernel's shadow query (``strands.occluded``) on a batch
of shadow rays alone, so its throughput compares with peers on the very
same rays; the occluder cache is carried along each strand.
"""

import warp as wp

from .intersect import make_ray
from .strands import occluded, strand_range
from .types import MISS, BvhArrays, Switches

wp.config.enable_backward = False


@wp.kernel
def shadow_strand_kernel(
    # In:
    bvh: BvhArrays,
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
        ans = occluded(bvh, make_ray(origins[k], directions[k]), t_max[k], occluder, sw)
        occluder = ans.occluder
        blocked_out[k] = wp.where(ans.blocked != 0, ans.occluder, MISS)
        counters_out[k] = wp.vec4i(ans.nodes, ans.leaves, ans.tests, ans.cached)
