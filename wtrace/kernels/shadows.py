"""The shadow strand kernel: shadow rays in order, one strand per thread, with OCC and SET.

It runs the render kernel's shadow query (``strands.occluded``) on a batch
of shadow rays alone, so its throughput compares with peers on the very
same rays; the occluder cache is carried along each strand.  One variant
per occluder-cache granularity (``strands.OCC_CACHES``), compiled with
``wp.static``.
"""

import functools

import warp as wp

from ..base import limits
from .intersect import make_ray
from .occ_keep import keep_func
from .strands import occlusion_query, strand_range
from .types import MISS, BvhArrays, Switches


@functools.lru_cache(maxsize=None)
def shadow_kernel(occ_cache: str = "triangle", occ_keep: str = "first"):
    """The shadow strand kernel whose OCC re-tests the last occluder's ``occ_cache`` ("triangle" or "leaf").

    ``occ_keep`` other than "first" picks the blocker the cache keeps after a traversal (``occ_keep.py``).
    """
    query = occlusion_query(occ_cache)
    keep = None if occ_keep == "first" else keep_func(occ_keep)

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
            if wp.static(keep is not None):
                ans = wp.static(keep)(bvh, origins[k], directions[k], t_max[k], ans, sw)
            occluder = ans.occluder
            blocked_out[k] = wp.where(ans.blocked != 0, ans.occluder, MISS)
            counters_out[k] = wp.vec4i(ans.nodes, ans.leaves, ans.tests, ans.cached)

    kernel.__name__ = f"shadow_strands_{occ_cache}" + ("" if keep is None else f"_{occ_keep}")
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")


#: Side of the octahedral grid of the light-space key (2^15: Hilbert indices fit an int32).
LIGHT_GRID = wp.constant(limits.LIGHT_GRID)


@wp.kernel
def light_key_kernel(
    # In: shadow ray directions (toward the light)
    directions: wp.array(dtype=wp.vec3),
    # Out: Hilbert index of the direction from the light on the octahedral grid
    key_out: wp.array(dtype=wp.int32),
):
    """The light-space sort key of ``wtrace.tracing.shadows.light_space_order`` (float64, as its numpy reference)."""
    i = wp.tid()
    d = directions[i]
    x = -wp.float64(d[0])
    y = -wp.float64(d[1])
    z = -wp.float64(d[2])
    l1 = wp.max(wp.abs(x) + wp.abs(y) + wp.abs(z), wp.float64(1.0e-300))
    px = x / l1
    py = y / l1
    pz = z / l1
    if pz < wp.float64(0.0):
        sx = wp.float64(1.0)
        if px < wp.float64(0.0):
            sx = wp.float64(-1.0)
        sy = wp.float64(1.0)
        if py < wp.float64(0.0):
            sy = wp.float64(-1.0)
        qx = (wp.float64(1.0) - wp.abs(py)) * sx
        py = (wp.float64(1.0) - wp.abs(px)) * sy
        px = qx
    half = wp.float64(0.5)
    u = wp.clamp(px * half + half, wp.float64(0.0), wp.float64(1.0))
    v = wp.clamp(py * half + half, wp.float64(0.0), wp.float64(1.0))
    n = int(LIGHT_GRID)
    gx = wp.min(int(u * wp.float64(n)), n - 1)
    gy = wp.min(int(v * wp.float64(n)), n - 1)
    # Hilbert xy -> d (as wtrace.geometry.orders.hilbert_xy2d).
    h = int(0)
    s = n // 2
    while s > 0:
        rx = wp.where((gx & s) > 0, 1, 0)
        ry = wp.where((gy & s) > 0, 1, 0)
        h += s * s * ((3 * rx) ^ ry)
        if ry == 0:
            if rx == 1:
                gx = n - 1 - gx
                gy = n - 1 - gy
            tmp = gx
            gx = gy
            gy = tmp
        s = s // 2
    key_out[i] = h
