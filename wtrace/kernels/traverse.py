"""BVH traversal: one walk per tree shape, whose leaf step is a compile-time visitor.

:func:`binary_walk` (here) and :func:`wtrace.kernels.wide.wide_walk` are the
single-ray tree loops, as madmann91/bvh's ``Bvh::intersect<IsAnyHit, ...,
LeafFn>``: near child first, the farther ones pushed, and one culling rule,
written once per loop: a box whose entry lies beyond ``widen(reach)`` is
skipped, when tested and when popped.  A :class:`Visitor` says what a leaf
does, when the walk is done and how far hits still matter (``reach``); its
functions are compiled into the walk with ``wp.static``.

``NEAREST`` is the closest- and any-hit visitor behind :func:`traverse`,
whose switches are plain arguments: ``pet`` bounds box tests by the current
closest hit (otherwise by the ray's ``t_max``: the naive "find every
intersected triangle, keep the closest"), ``any_hit`` stops at the first
blocker, and ``seed_slot`` is a triangle tested before traversal starts (-1
for none).  The multi-hit visitor lives in ``multihit.py``.

Ties in t are broken by the lower triangle id (:func:`precedes`), so the
closest hit is the minimum of (t, id) over all hits: the same triangle
whatever tree was built and whatever order it is walked in, seeded or not,
culled or not.  Culling agrees with the reported t: a triangle's t is never
below its (padded) box's entry by more than the culling slack (``widen``:
``intersect.watertight`` refines a t whose rounding could be larger), and a
box entered exactly at the bound is still visited (``<=``), so a smaller id
at the same t is never culled.
"""

import functools
from typing import Any, NamedTuple

import warp as wp

from .intersect import slab_entry, triangle_hit
from .types import MISS, T_FAR, BvhArrays, DistStack, Hit, NodeStack, Ray


class Visitor(NamedTuple):
    """What a walk does at its leaves, each rule a ``wp.func`` compiled into the walk.

    ``leaf(bvh, ray, first, count, t_min, t_eps, ctx, state) -> state`` visits
    slots ``[first, first + count)``; ``node(state) -> state`` records an
    interior node; ``done(ctx, state) -> bool`` ends the walk (any hit);
    ``reach(ctx, state) -> float``: no hit beyond it matters, so a box
    entered beyond it (widened by rounding slack) is culled.
    """

    name: str  # names the generated walks
    context: Any  # wp.struct type of the read-only inputs
    state: Any  # type the walk carries from leaf to leaf and returns
    leaf: Any
    node: Any
    done: Any
    reach: Any


@wp.func
def hit_triangle(bvh: BvhArrays, slot: int) -> int:
    """The original id of the triangle in leaf ``slot``, or MISS for slot -1 (no hit): a hit's answer."""
    if slot < 0:
        return MISS
    return bvh.prim_id[slot]


@wp.func
def empty_hit(t_max: float) -> Hit:
    h = Hit()
    h.t = t_max
    h.u = 0.0
    h.v = 0.0
    h.slot = MISS
    h.nodes = 0
    h.leaves = 0
    h.tests = 0
    return h


@wp.func
def precedes(t: float, prim: int, best_t: float, best_prim: int) -> bool:
    """The one closest-hit rule: (t, prim) < (best_t, best_prim) exactly, a tie in t to the lower triangle id.

    ``best_prim`` < 0: nothing kept yet, so a hit at ``best_t`` (the ray's
    ``t_max``) is kept.  Every kernel that keeps a closest hit (or orders
    hits) asks this, so the answer never depends on the order of the tests.
    """
    if t != best_t:
        return t < best_t
    return best_prim < 0 or prim < best_prim


@wp.func
def test_triangle(bvh: BvhArrays, ray: Ray, slot: int, t_min: float, h: Hit) -> Hit:
    """Test one leaf slot and keep it if it :func:`precedes` the hit so far."""
    h.tests += 1
    i = slot & 0x7FFFFFFF  # never negative: spares the arrays' negative-index wrap
    r = triangle_hit(ray, bvh.tri_a[i], bvh.tri_b[i], bvh.tri_c[i], t_min, h.t)
    if r[0] < T_FAR:
        keep = r[0] < h.t  # precedes' first case, so the ids are loaded only for a tie in t
        if r[0] == h.t:
            keep = precedes(r[0], bvh.prim_id[i], h.t, hit_triangle(bvh, h.slot))
        if keep:
            h.t = r[0]
            h.u = r[1]
            h.v = r[2]
            h.slot = slot
    return h


@wp.func
def test_leaf(bvh: BvhArrays, ray: Ray, first: int, count: int, t_min: float, h: Hit) -> Hit:
    """Visit a leaf: test its slots ``[first, first + count)`` in order."""
    h.leaves += 1
    for i in range(first, first + count):
        h = test_triangle(bvh, ray, i, t_min, h)
    return h


#: Relative slack of a culling bound: far above float32 rounding of t and box entries.
CULL_REL = wp.constant(1.00001)


@wp.func
def rounding_slack(ray: Ray, root_lo: wp.vec3, root_hi: wp.vec3) -> float:
    """Absolute slack in t for rounding of coordinates as large as the scene's or the origin's."""
    scale = wp.max(wp.max(wp.abs(root_lo[0]), wp.abs(root_lo[1])), wp.abs(root_lo[2]))
    scale = wp.max(scale, wp.max(wp.max(wp.abs(root_hi[0]), wp.abs(root_hi[1])), wp.abs(root_hi[2])))
    scale = wp.max(scale, wp.max(wp.max(wp.abs(ray.org[0]), wp.abs(ray.org[1])), wp.abs(ray.org[2])))
    return 1.0e-6 * scale / wp.length(ray.dir)


@wp.func
def widen(t: float, t_eps: float) -> float:
    """A box whose entry lies beyond this cannot hold a hit at distance <= t."""
    return wp.min(t * CULL_REL + t_eps, T_FAR)


@wp.struct
class HitQuery:
    """The switches of a closest- or any-hit walk (1 = on)."""

    t_max: float
    pet: int  # cull by the closest hit so far, not by t_max
    any_hit: int  # stop at the first blocker


@wp.func
def nearest_leaf(bvh: BvhArrays, ray: Ray, first: int, count: int, t_min: float, t_eps: float,
                 q: HitQuery, h: Hit) -> Hit:
    """Keep the closest of the leaf's hits (``t_eps`` unused: ties are exact)."""
    return test_leaf(bvh, ray, first, count, t_min, h)


@wp.func
def nearest_node(h: Hit) -> Hit:
    """Count the interior node."""
    h.nodes += 1
    return h


@wp.func
def nearest_done(q: HitQuery, h: Hit) -> bool:
    """An any-hit walk ends at its first blocker."""
    return q.any_hit != 0 and h.slot >= 0


@wp.func
def nearest_reach(q: HitQuery, h: Hit) -> float:
    """With PET the closest hit so far bounds the walk, without it the ray's ``t_max``."""
    if q.pet != 0:
        return h.t
    return q.t_max


@wp.func
def quiet_node(h: Hit) -> Hit:
    """Count nothing (the speed paths: their callers read no counters)."""
    return h


#: The closest-hit (and, with ``any_hit``, any-hit) visitor.
NEAREST = Visitor("nearest", HitQuery, Hit, nearest_leaf, nearest_node, nearest_done, nearest_reach)
#: ``NEAREST`` without the interior-node counter (the leaves' counters die unread in kernels that drop them).
NEAREST_QUIET = NEAREST._replace(name="nearest_quiet", node=quiet_node)


@wp.struct
class Start:
    """Where a closest- or any-hit walk starts: the hit so far (the seed's), and whether to walk."""

    h: Hit
    walk: int


@wp.func
def start_walk(bvh: BvhArrays, ray: Ray, t_min: float, seed_slot: int, q: HitQuery) -> Start:
    """What every closest- or any-hit walk does first: invalid rays and empty trees miss, the seed is tested."""
    s = Start()
    s.h = empty_hit(q.t_max)
    s.walk = 0
    if ray.valid == 0 or bvh.tri_a.shape[0] == 0:
        return s
    if seed_slot >= 0:
        s.h = test_triangle(bvh, ray, seed_slot, t_min, s.h)
    if not nearest_done(q, s.h):
        s.walk = 1
    return s


@wp.func
def hit_query(t_max: float, pet: int, any_hit: int) -> HitQuery:
    """The :class:`HitQuery` of :func:`traverse`'s arguments."""
    q = HitQuery()
    q.t_max = t_max
    q.pet = pet
    q.any_hit = any_hit
    return q


_WALKS: dict = {}


def walk_name(shape: str, v: Visitor) -> str:
    """The Warp key of a generated walk; two different visitors may not share a name (the key is the name)."""
    name = f"{shape}_walk_{v.name}"
    if _WALKS.setdefault(name, v) != v:
        raise ValueError(f"two different visitors are named {v.name!r}: give each its own name")
    return name


@functools.lru_cache(maxsize=None)
def binary_walk(v: Visitor):
    """The binary tree's walk with visitor ``v``: ``walk(bvh, ray, t_min, ctx, state) -> state``.

    For a valid ray over a non-empty tree (the caller checks); the root box is tested here.
    """

    def walk(bvh: BvhArrays, ray: Ray, t_min: float, ctx: v.context, s: v.state) -> v.state:
        t_eps = rounding_slack(ray, bvh.root_lo, bvh.root_hi)
        bound = widen(wp.static(v.reach)(ctx, s), t_eps)
        if slab_entry(ray, bvh.root_lo, bvh.root_hi, t_min, bound) >= T_FAR:
            return s
        node_stack = NodeStack()
        dist_stack = DistStack()
        sp = int(0)
        node = int(0)
        while node >= 0:
            link = bvh.node_link[node]
            first = link[0]
            count = link[1]
            if count > 0:
                s = wp.static(v.leaf)(bvh, ray, first, count, t_min, t_eps, ctx, s)
                if wp.static(v.done)(ctx, s):
                    return s
                bound = widen(wp.static(v.reach)(ctx, s), t_eps)
                node = -1
            else:
                # Interior: test both children, go to the nearer, push the farther.
                s = wp.static(v.node)(s)
                left = node + 1
                right = first
                boxes = bvh.child_box[node]
                t_left = slab_entry(ray, boxes[0], boxes[1], t_min, bound)
                t_right = slab_entry(ray, boxes[2], boxes[3], t_min, bound)
                if t_left < T_FAR and t_right < T_FAR:
                    if t_right < t_left:
                        node_stack[sp] = left
                        dist_stack[sp] = t_left
                        node = right
                    else:
                        node_stack[sp] = right
                        dist_stack[sp] = t_right
                        node = left
                    sp += 1
                elif t_left < T_FAR:
                    node = left
                elif t_right < T_FAR:
                    node = right
                else:
                    node = -1
            # Pop; drop entries whose box starts beyond the bound (with PET, the current hit).
            while node < 0 and sp > 0:
                sp -= 1
                if dist_stack[sp] <= bound:
                    node = node_stack[sp]
        return s

    walk.__name__ = walk.__qualname__ = walk_name("binary", v)
    return wp.func(walk)


@wp.func
def traverse(
    bvh: BvhArrays, ray: Ray, t_min: float, t_max: float, seed_slot: int, pet: int, any_hit: int
) -> Hit:
    """Closest (or any) hit on the binary tree; see the module docstring for the switches."""
    q = hit_query(t_max, pet, any_hit)
    s = start_walk(bvh, ray, t_min, seed_slot, q)
    if s.walk == 0:
        return s.h
    return wp.static(binary_walk(NEAREST))(bvh, ray, t_min, q, s.h)
