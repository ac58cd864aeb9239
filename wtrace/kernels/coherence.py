"""The coherence strand kernel: each thread traces a run of consecutive rays.

Thread ``s`` owns rays ``[s * strand, (s + 1) * strand)`` of the traversal
order and keeps the previous ray's closest triangle in a register: it is the
coherence test (same triangle as the ray before?) and, with ``seed``, the
first triangle tested for the next ray.
"""

import warp as wp

from .intersect import make_ray
from .strands import strand_range
from .traverse import hit_triangle, traverse
from .types import MISS, T_FAR, BvhArrays


@wp.kernel
def coherence_kernel(
    # In:
    bvh: BvhArrays,
    origins: wp.array(dtype=wp.vec3),  # rays in traversal order
    directions: wp.array(dtype=wp.vec3),
    strand: int,
    pet: int,
    seed: int,
    strand_offset: int,  # this launch runs strands offset, offset + stride, ...
    strand_stride: int,
    # Out (indexed by position in the traversal order):
    prim_out: wp.array(dtype=wp.int32),
    same_out: wp.array(dtype=wp.int32),
    nodes_out: wp.array(dtype=wp.int32),
    leaves_out: wp.array(dtype=wp.int32),
    tests_out: wp.array(dtype=wp.int32),
    t_out: wp.array(dtype=float),
):
    rays = strand_range(wp.tid(), strand, strand_offset, strand_stride, origins.shape[0])
    begin = rays[0]
    prev_slot = int(MISS)
    prev_prim = int(MISS)
    for k in range(begin, rays[1]):
        seed_slot = int(MISS)
        if seed != 0:
            seed_slot = prev_slot
        h = traverse(bvh, make_ray(origins[k], directions[k]), 0.0, T_FAR, seed_slot, pet, 0)
        prim = hit_triangle(bvh, h.slot)
        t = wp.where(h.slot >= 0, h.t, T_FAR)
        same = int(0)
        if k > begin and prim == prev_prim:
            same = 1
        prim_out[k] = prim
        same_out[k] = same
        nodes_out[k] = h.nodes
        leaves_out[k] = h.leaves
        tests_out[k] = h.tests
        t_out[k] = t
        prev_slot = h.slot
        prev_prim = prim


@wp.kernel
def coherence_chunk_kernel(
    # In:
    bvh: BvhArrays,
    origins: wp.array(dtype=wp.vec3),  # the chunk's rays: traversal positions base, base + 1, ...
    directions: wp.array(dtype=wp.vec3),
    strand: int,
    pet: int,
    seed: int,
    base: int,  # traversal position of the chunk's first ray
    carry_in: wp.array(dtype=wp.int32),  # (slot, triangle) of the ray before base, in base's strand
    pixel: wp.array(dtype=wp.int32),  # output index (row-major pixel) of each of the chunk's rays
    strand_offset: int,  # this launch runs the chunk's strands offset, offset + stride, ...
    strand_stride: int,
    # Out (indexed by pixel):
    prim_out: wp.array(dtype=wp.int32),
    same_out: wp.array(dtype=wp.uint8),
    nodes_out: wp.array(dtype=wp.int32),
    leaves_out: wp.array(dtype=wp.int32),
    tests_out: wp.array(dtype=wp.int32),
    t_out: wp.array(dtype=float),
    carry_out: wp.array(dtype=wp.int32),  # (slot, triangle) of the chunk's last ray, for the next chunk
):
    """``coherence_kernel`` over one chunk of a streamed frame: a strand cut by a chunk edge carries on."""
    end = base + origins.shape[0]
    s = base / strand + strand_offset + wp.tid() * strand_stride
    first = s * strand  # the strand's first position in the whole frame
    begin = wp.max(first, base)
    prev_slot = int(MISS)
    prev_prim = int(MISS)
    if begin > first:
        prev_slot = carry_in[0]
        prev_prim = carry_in[1]
    for g in range(begin, wp.min(first + strand, end)):
        k = g - base
        seed_slot = int(MISS)
        if seed != 0:
            seed_slot = prev_slot
        h = traverse(bvh, make_ray(origins[k], directions[k]), 0.0, T_FAR, seed_slot, pet, 0)
        prim = hit_triangle(bvh, h.slot)
        t = wp.where(h.slot >= 0, h.t, T_FAR)
        same = wp.uint8(0)
        if g > first and prim == prev_prim:
            same = wp.uint8(1)
        p = pixel[k]
        prim_out[p] = prim
        same_out[p] = same
        nodes_out[p] = h.nodes
        leaves_out[p] = h.leaves
        tests_out[p] = h.tests
        t_out[p] = t
        prev_slot = h.slot
        prev_prim = prim
    if first + strand > end and begin < end:
        carry_out[0] = prev_slot
        carry_out[1] = prev_prim
