"""BVH traversal: closest-hit and any-hit, near child first, with per-ray counters.

One readable loop serves every variant; the switches are plain arguments:
``pet`` bounds box tests by the current closest hit (otherwise by the ray's
``t_max``: the naive "find every intersected triangle, keep the closest"),
``any_hit`` stops at the first blocker, and ``seed_slot`` is a triangle
tested before traversal starts (-1 for none).

Ties in t are broken by the lower triangle id, so the closest hit is the
minimum of (t, id) over all hits: the same triangle whatever tree was built
and whatever order it is walked in, seeded or not, culled or not.
"""

import warp as wp

from .intersect import slab_entry, triangle_hit
from .types import MISS, T_FAR, BvhArrays, DistStack, Hit, NodeStack, Ray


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
def test_triangle(bvh: BvhArrays, ray: Ray, slot: int, t_min: float, h: Hit) -> Hit:
    """Test one leaf slot and keep it if it is closer (ties: lower original triangle id)."""
    h.tests += 1
    r = triangle_hit(ray, bvh.tri_a[slot], bvh.tri_b[slot], bvh.tri_c[slot], t_min, h.t)
    closer = r[0] < h.t
    if r[0] == h.t and r[0] < T_FAR:
        closer = h.slot < 0 or bvh.prim_id[slot] < bvh.prim_id[h.slot]
    if closer:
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
class Start:
    """Where a walk starts: the hit so far (the seed's), the culling slack and bound, and whether to walk."""

    h: Hit
    t_eps: float
    bound: float
    walk: int


@wp.func
def start_walk(
    bvh: BvhArrays, ray: Ray, t_min: float, t_max: float, seed_slot: int, pet: int, any_hit: int
) -> Start:
    """The part every tree walk shares: invalid rays, the seed, the bound, the root box."""
    s = Start()
    s.h = empty_hit(t_max)
    s.walk = 0
    if ray.valid == 0 or bvh.tri_a.shape[0] == 0:
        return s
    if seed_slot >= 0:
        s.h = test_triangle(bvh, ray, seed_slot, t_min, s.h)
        if any_hit != 0 and s.h.slot >= 0:
            return s
    # The box bound: the current hit with PET, the ray's own t_max without,
    # widened by rounding slack so no box holding a tied hit is culled.
    s.t_eps = rounding_slack(ray, bvh.root_lo, bvh.root_hi)
    s.bound = widen(t_max, s.t_eps)
    if pet != 0:
        s.bound = widen(s.h.t, s.t_eps)
    if slab_entry(ray, bvh.root_lo, bvh.root_hi, t_min, s.bound) < T_FAR:
        s.walk = 1
    return s


@wp.func
def traverse(
    bvh: BvhArrays, ray: Ray, t_min: float, t_max: float, seed_slot: int, pet: int, any_hit: int
) -> Hit:
    """Walk the tree from the root; see the module docstring for the switches."""
    s = start_walk(bvh, ray, t_min, t_max, seed_slot, pet, any_hit)
    h = s.h
    if s.walk == 0:
        return h
    t_eps = s.t_eps
    bound = s.bound
    node_stack = NodeStack()
    dist_stack = DistStack()
    sp = int(0)
    node = int(0)
    while node >= 0:
        link = bvh.node_link[node]
        first = link[0]
        count = link[1]
        if count > 0:
            h = test_leaf(bvh, ray, first, count, t_min, h)
            if any_hit != 0 and h.slot >= 0:
                return h
            if pet != 0:
                bound = widen(h.t, t_eps)
            node = -1
        else:
            # Interior: test both children, go to the nearer, push the farther.
            h.nodes += 1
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
        # Pop; with PET, drop entries whose box starts beyond the current hit.
        while node < 0 and sp > 0:
            sp -= 1
            if dist_stack[sp] <= bound:
                node = node_stack[sp]
    return h
