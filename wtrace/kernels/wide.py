"""Single-ray traversal of the 4-wide BVH (``wtrace/wide.py`` collapses the binary tree into it).

A wide node stores its four children's boxes structure-of-arrays (rows
lo x, lo y, lo z, hi x, hi y, hi z; one column per child), so one load
serves four straight-line slab tests.  The children hit are sorted by entry
distance with a five-swap network; the nearest is visited next and the
others pushed farthest first.  :func:`wide_walk` takes the visitors of
``traverse.py`` (and ``multihit.py``); leaves, PET bounds, the seed and the
tie rule are theirs: the same hit, in fewer, wider steps.
"""

import functools

import warp as wp

from .intersect import slab_entry
from .traverse import NEAREST, Visitor, hit_query, rounding_slack, start_walk, walk_name, widen
from .types import T_FAR, BvhArrays, DistStack, Hit, NodeStack, Ray


#: Children's boxes of a wide node: rows lo x, lo y, lo z, hi x, hi y, hi z; a column per child.
WideBoxes = wp.types.matrix(shape=(6, 4), dtype=wp.float32)
#: A child reference: >= 0 a wide node, -1 no child, <= -2 leaf ``-(ref + 2)``.
NO_CHILD = wp.constant(-1)


@wp.struct
class WideArrays:
    """Device arrays of a 4-wide BVH over the same leaf slots as the binary tree."""

    root: int  # reference of the root (a wide node, or a leaf when the tree is one leaf)
    boxes: wp.array(dtype=WideBoxes)
    child: wp.array(dtype=wp.vec4i)
    leaf: wp.array(dtype=wp.vec2i)  # (first slot, count)


@wp.func
def child_entry(ray: Ray, b: WideBoxes, j: int, ref: int, t_min: float, bound: float) -> float:
    if ref == NO_CHILD:
        return T_FAR
    return slab_entry(ray, wp.vec3(b[0, j], b[1, j], b[2, j]), wp.vec3(b[3, j], b[4, j], b[5, j]), t_min, bound)


@wp.struct
class ChildOrder:
    """A wide node's children hit by the ray, nearest first (entry T_FAR where missed)."""

    t: wp.vec4
    ref: wp.vec4i


@wp.func
def children_by_entry(ray: Ray, b: WideBoxes, c: wp.vec4i, t_min: float, bound: float) -> ChildOrder:
    """Four slab tests, then a five-swap sorting network on the entry distances."""
    r0 = c[0]
    r1 = c[1]
    r2 = c[2]
    r3 = c[3]
    t0 = child_entry(ray, b, 0, r0, t_min, bound)
    t1 = child_entry(ray, b, 1, r1, t_min, bound)
    t2 = child_entry(ray, b, 2, r2, t_min, bound)
    t3 = child_entry(ray, b, 3, r3, t_min, bound)
    if t1 < t0:
        tt = t0
        t0 = t1
        t1 = tt
        rr = r0
        r0 = r1
        r1 = rr
    if t3 < t2:
        tt = t2
        t2 = t3
        t3 = tt
        rr = r2
        r2 = r3
        r3 = rr
    if t2 < t0:
        tt = t0
        t0 = t2
        t2 = tt
        rr = r0
        r0 = r2
        r2 = rr
    if t3 < t1:
        tt = t1
        t1 = t3
        t3 = tt
        rr = r1
        r1 = r3
        r3 = rr
    if t2 < t1:
        tt = t1
        t1 = t2
        t2 = tt
        rr = r1
        r1 = r2
        r2 = rr
    o = ChildOrder()
    o.t = wp.vec4(t0, t1, t2, t3)
    o.ref = wp.vec4i(r0, r1, r2, r3)
    return o


@functools.lru_cache(maxsize=None)
def wide_walk(v: Visitor):
    """The 4-wide tree's walk with visitor ``v``: ``walk(bvh, wide, ray, t_min, ctx, state) -> state``.

    For a valid ray over a non-empty tree (the caller checks); the root box is tested here.
    """

    def walk(bvh: BvhArrays, wide: WideArrays, ray: Ray, t_min: float, ctx: v.context, s: v.state) -> v.state:
        t_eps = rounding_slack(ray, bvh.root_lo, bvh.root_hi)
        bound = widen(wp.static(v.reach)(ctx, s), t_eps)
        if slab_entry(ray, bvh.root_lo, bvh.root_hi, t_min, bound) >= T_FAR:
            return s
        node_stack = NodeStack()
        dist_stack = DistStack()
        sp = int(0)
        node = wide.root
        while node != NO_CHILD:
            if node < NO_CHILD:
                link = wide.leaf[-node - 2]
                s = wp.static(v.leaf)(bvh, ray, link[0], link[1], t_min, t_eps, ctx, s)
                if wp.static(v.done)(ctx, s):
                    return s
                bound = widen(wp.static(v.reach)(ctx, s), t_eps)
                node = NO_CHILD
            else:
                # Wide node: go to the nearest child hit, push the others farthest first.
                s = wp.static(v.node)(s)
                o = children_by_entry(ray, wide.boxes[node], wide.child[node], t_min, bound)
                node = NO_CHILD
                if o.t[0] < T_FAR:
                    node = o.ref[0]
                    for j in range(3, 0, -1):
                        if o.t[j] < T_FAR:
                            node_stack[sp] = o.ref[j]
                            dist_stack[sp] = o.t[j]
                            sp += 1
            # Pop; drop entries whose box starts beyond the bound (with PET, the current hit).
            while node == NO_CHILD and sp > 0:
                sp -= 1
                if dist_stack[sp] <= bound:
                    node = node_stack[sp]
        return s

    walk.__name__ = walk.__qualname__ = walk_name("wide", v)
    return wp.func(walk)


@wp.func
def traverse_wide(
    bvh: BvhArrays, wide: WideArrays, ray: Ray, t_min: float, t_max: float, seed_slot: int, pet: int, any_hit: int
) -> Hit:
    """``traverse`` on the wide tree; ``nodes`` counts wide nodes, ``leaves`` leaves."""
    q = hit_query(t_max, pet, any_hit)
    s = start_walk(bvh, ray, t_min, seed_slot, q)
    if s.walk == 0:
        return s.h
    return wp.static(wide_walk(NEAREST))(bvh, wide, ray, t_min, q, s.h)
