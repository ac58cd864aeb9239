"""Pieces shared by the strand kernels: a strand's ray range and the OCC / SET shadow query."""

import warp as wp

from .intersect import triangle_hit
from .traverse import traverse
from .types import MISS, T_FAR, BvhArrays, Hit, Ray, Switches
from .wide import WideArrays, traverse_wide


@wp.func
def strand_range(tid: int, strand: int, strand_offset: int, strand_stride: int, n_rays: int) -> wp.vec2i:
    """[begin, end) of the rays owned by Warp thread ``tid`` (launch slices deal strands round-robin)."""
    s = strand_offset + tid * strand_stride
    begin = s * strand
    return wp.vec2i(begin, wp.min(begin + strand, n_rays))


@wp.struct
class ShadowAnswer:
    blocked: int
    occluder: int  # the light's occluder for the next shadow ray (-1: last ray was unblocked)
    cached: int  # 1 when the occluder cache answered without traversal
    nodes: int
    leaves: int
    tests: int


@wp.func
def cached_answer(
    bvh: BvhArrays, ray: Ray, t_max: float, occluder: int, first: int, count: int, sw: Switches
) -> ShadowAnswer:
    """OCC's part of the shadow query: ``cached`` = 1 when a re-tested slot blocks the ray.

    With OCC (``sw.occ``), re-test the light's last occluder (none when the
    last shadow ray to it was unblocked), then the other given slots, in
    order, stopping at the first blocker.
    """
    a = ShadowAnswer()
    a.blocked = 0
    a.occluder = occluder
    a.cached = 0
    a.nodes = 0
    a.leaves = 0
    a.tests = 0
    if sw.occ != 0 and occluder >= 0 and ray.valid != 0:  # an invalid ray (NaN, zero) is never blocked
        k = int(-1)  # -1: the occluder itself, then the other given slots
        while k < count:
            i = occluder
            if k >= 0:
                i = first + k
            k += 1
            if k > 0 and i == occluder:
                continue
            a.tests += 1
            r = triangle_hit(ray, bvh.tri_a[i], bvh.tri_b[i], bvh.tri_c[i], 0.0, t_max)
            if r[0] < T_FAR:
                a.blocked = 1
                a.cached = 1
                a.occluder = i
                return a
    return a


@wp.func
def traversed_answer(a: ShadowAnswer, h: Hit) -> ShadowAnswer:
    """The answer of a traversal (after OCC missed): its blocker becomes the light's occluder."""
    a.nodes = h.nodes
    a.leaves = h.leaves
    a.tests += h.tests
    a.occluder = h.slot
    if h.slot >= 0:
        a.blocked = 1
    return a


@wp.func
def occluded_among(
    bvh: BvhArrays, ray: Ray, t_max: float, occluder: int, first: int, count: int, sw: Switches
) -> ShadowAnswer:
    """Is anything in (0, t_max] along ``ray``?  OCC re-tests ``occluder``, then slots ``[first, first + count)``.

    OCC (``sw.occ``): :func:`cached_answer`.  Otherwise traverse the binary
    tree: any-hit with SET (``sw.set``), closest-hit without, culled by PET
    (``sw.pet``); the blocker found becomes the light's occluder.
    """
    a = cached_answer(bvh, ray, t_max, occluder, first, count, sw)
    if a.cached != 0:
        return a
    return traversed_answer(a, traverse(bvh, ray, 0.0, t_max, MISS, sw.pet, sw.set))


@wp.func
def occluded_among_wide(
    bvh: BvhArrays, wide: WideArrays, ray: Ray, t_max: float, occluder: int, first: int, count: int, sw: Switches
) -> ShadowAnswer:
    """:func:`occluded_among` whose traversal walks the 8-wide tree when ``sw.wide`` is on (the renderer's
    single shadow rays; the shadow strands, the thesis's instrument, keep the binary walk)."""
    a = cached_answer(bvh, ray, t_max, occluder, first, count, sw)
    if a.cached != 0:
        return a
    if sw.wide != 0:
        return traversed_answer(a, traverse_wide(bvh, wide, ray, 0.0, t_max, MISS, sw.pet, sw.set))
    return traversed_answer(a, traverse(bvh, ray, 0.0, t_max, MISS, sw.pet, sw.set))


@wp.func
def occluded(bvh: BvhArrays, ray: Ray, t_max: float, occluder: int, sw: Switches) -> ShadowAnswer:
    """The thesis's OCC / SET shadow query: the cache holds the last occluder's triangle only."""
    return occluded_among(bvh, ray, t_max, occluder, 0, 0, sw)


#: Granularities of the occluder cache: the last occluder's triangle (the thesis) or its whole BVH leaf.
OCC_CACHES = ("triangle", "leaf")


@wp.func
def occluded_by_triangle(bvh: BvhArrays, leaf_range: wp.array(dtype=wp.vec2i), ray: Ray, t_max: float,
                         occluder: int, sw: Switches) -> ShadowAnswer:
    """:func:`occluded` with the signature of :func:`occluded_by_leaf` (``leaf_range`` unused)."""
    return occluded(bvh, ray, t_max, occluder, sw)


@wp.func
def occluded_by_leaf(bvh: BvhArrays, leaf_range: wp.array(dtype=wp.vec2i), ray: Ray, t_max: float,
                     occluder: int, sw: Switches) -> ShadowAnswer:
    """:func:`occluded` whose OCC re-tests the whole leaf of the last occluder.

    ``leaf_range[slot]`` is (first slot, count) of the leaf holding
    ``slot``.  The answer (blocked or not) is the same as with the triangle
    cache; only the work and the occluder kept differ.
    """
    rng = wp.vec2i(0, 0)
    if occluder >= 0:
        rng = leaf_range[occluder]
    return occluded_among(bvh, ray, t_max, occluder, rng[0], rng[1], sw)


@wp.func
def occluded_by_triangle_wide(bvh: BvhArrays, wide: WideArrays, leaf_range: wp.array(dtype=wp.vec2i), ray: Ray,
                              t_max: float, occluder: int, sw: Switches) -> ShadowAnswer:
    """:func:`occluded_by_triangle`, traversing the wide tree with ``sw.wide``."""
    return occluded_among_wide(bvh, wide, ray, t_max, occluder, 0, 0, sw)


@wp.func
def occluded_by_leaf_wide(bvh: BvhArrays, wide: WideArrays, leaf_range: wp.array(dtype=wp.vec2i), ray: Ray,
                          t_max: float, occluder: int, sw: Switches) -> ShadowAnswer:
    """:func:`occluded_by_leaf`, traversing the wide tree with ``sw.wide``."""
    rng = wp.vec2i(0, 0)
    if occluder >= 0:
        rng = leaf_range[occluder]
    return occluded_among_wide(bvh, wide, ray, t_max, occluder, rng[0], rng[1], sw)


def occlusion_query(occ_cache: str, wide: bool = False):
    """The shadow query of one occluder-cache granularity (:data:`OCC_CACHES`), for ``wp.static``.

    Both take ``(bvh, leaf_range, ray, t_max, occluder, sw)``; with ``wide``
    ``(bvh, wide, leaf_range, ray, t_max, occluder, sw)``, and ``sw.wide``
    sends the traversal through the wide tree.
    """
    if occ_cache == "triangle":
        return occluded_by_triangle_wide if wide else occluded_by_triangle
    if occ_cache == "leaf":
        return occluded_by_leaf_wide if wide else occluded_by_leaf
    raise ValueError(f"unknown occ_cache {occ_cache!r}; valid: {', '.join(OCC_CACHES)}")
