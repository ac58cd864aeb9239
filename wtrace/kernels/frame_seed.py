"""The frame-seed kernel: each pixel's primary ray tests first the triangle its pixel hit in the previous frame.

The seed is the thesis's "test the remembered triangle first" (``seed`` in the
strand kernels) with the memory taken across frames instead of along a strand:
``seed_slots[k]`` is the leaf slot pixel ``k``'s ray hit last frame (-1: none),
handed to the one binary walk, :func:`~wtrace.kernels.traverse.traverse`, so
the hit is the walk's own (the minimum of (t, id)) and only the counters
change.  No ray depends on another's result, so strands are only a way to
deal the rays to threads.
"""

import warp as wp

from .intersect import make_ray
from .strands import strand_range
from .traverse import hit_triangle, traverse
from .types import T_FAR, BvhArrays


@wp.kernel(enable_backward=False)
def frame_seed_kernel(
    # In:
    bvh: BvhArrays,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    seed_slots: wp.array(dtype=wp.int32),  # per ray: the slot to test first, -1 for none
    strand: int,
    pet: int,
    strand_offset: int,
    strand_stride: int,
    # Out (per ray):
    slot_out: wp.array(dtype=wp.int32),
    prim_out: wp.array(dtype=wp.int32),
    nodes_out: wp.array(dtype=wp.int32),
    leaves_out: wp.array(dtype=wp.int32),
    tests_out: wp.array(dtype=wp.int32),
    t_out: wp.array(dtype=float),
):
    rays = strand_range(wp.tid(), strand, strand_offset, strand_stride, origins.shape[0])
    for k in range(rays[0], rays[1]):
        h = traverse(bvh, make_ray(origins[k], directions[k]), 0.0, T_FAR, seed_slots[k], pet, 0)
        slot_out[k] = h.slot
        prim_out[k] = hit_triangle(bvh, h.slot)
        nodes_out[k] = h.nodes
        leaves_out[k] = h.leaves
        tests_out[k] = h.tests
        t_out[k] = wp.where(h.slot >= 0, h.t, T_FAR)
