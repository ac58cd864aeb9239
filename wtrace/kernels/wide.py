"""Single-ray traversal of the wide BVH (``wtrace/accel/wide.py`` collapses the binary tree into it).

The width is one compile-time constant per walk (``WIDE_WIDTH``, 8 by
default; 4 is compiled too).  A wide node stores its children's boxes as six
rows of ``width`` floats (lo x, lo y, lo z, hi x, hi y, hi z; a lane per
child), each one contiguous vector load, so the slab tests of all children
are one straight-line, branch-free vector computation.  Then, by the number
of children hit: none pops; one is visited next without touching the stack;
of two the farther is pushed and the nearer visited; of more, every hit child
is pushed in the node's precomputed order for the ray's direction octant
(farthest first), and the nearest is popped.  No sorting: the order along the
octant's diagonal is nearly as good and costs one load.

:func:`wide_walk` takes the visitors of ``traverse.py`` (and ``multihit.py``);
leaves, PET bounds, the seed and the tie rule are theirs: the same hit as the
binary walk, in fewer, wider steps.  Array and lane indices go through
``& 0x7FFFFFFF`` (they are never negative), which spares Warp's
negative-index wrap.
"""

import functools

import warp as wp

from ..base import limits
from .intersect import SLAB_EPS, fmax, fmin, slab_entry
from .traverse import NEAREST, NEAREST_QUIET, Visitor, hit_query, rounding_slack, start_walk, walk_name, widen
from .types import T_FAR, BvhArrays, Hit, Ray

#: A child reference: >= 0 a wide node, -1 no child, <= -2 leaf ``-2 - (first << LEAF_COUNT_BITS | count - 1)``.
NO_CHILD = wp.constant(limits.NO_CHILD)
LEAF_COUNT_BITS = wp.constant(limits.LEAF_COUNT_BITS)
LEAF_COUNT_MASK = wp.constant((1 << limits.LEAF_COUNT_BITS) - 1)
#: Octants per node in ``order`` (one child order per direction octant).
OCTANTS = wp.constant(8)
#: A negative exit times this moves toward +inf by more than ``/ SLAB_EPS`` does (no division).
SLAB_SHRINK = wp.constant(1.0 - 2.0 * (float(SLAB_EPS) - 1.0))


@wp.func
def ix(i: int) -> int:
    """An index known to be >= 0, so that the compiler drops the negative-index wrap."""
    return i & 0x7FFFFFFF


@functools.lru_cache(maxsize=None)
def wide_arrays_type(width: int):
    """The ``wp.struct`` of a ``width``-wide tree's device arrays."""
    vec_f = wp.types.vector(length=width, dtype=wp.float32)
    vec_i = wp.types.vector(length=width, dtype=wp.int32)

    class WideArrays:
        root: int  # reference of the root (a wide node, or a leaf when the tree is one leaf)
        stack_need: int  # most stack entries its walk holds (the collapse's count)
        boxes: wp.array(dtype=vec_f)  # six rows per node: lo x, lo y, lo z, hi x, hi y, hi z
        child: wp.array(dtype=vec_i)  # children's references, a node per element
        child_ref: wp.array(dtype=wp.int32)  # the same memory, a child per element (lane by runtime index)
        order: wp.array(dtype=wp.int32)  # OCTANTS child orders per node

    WideArrays.__name__ = WideArrays.__qualname__ = f"WideArrays{width}"
    WideArrays.__doc__ = f"Device arrays of a {width}-wide BVH over the same leaf slots as the binary tree."
    return wp.struct(WideArrays)


#: The default width's arrays, the argument of every kernel that walks the wide tree.
WideArrays = wide_arrays_type(limits.WIDE_WIDTH)


@wp.func
def lowest_lane(mask: int) -> int:
    """Index of the lowest set bit of a non-zero mask (a ``tzcnt``)."""
    return wp.bit_count((mask & (-mask)) - 1)


_vec8i = wp.types.vector(length=8, dtype=wp.int32)


@wp.func_native("""
#if defined(__AVX__) && !defined(__CUDA_ARCH__)
typedef int wt_v8i __attribute__((vector_size(32)));
typedef float wt_v8f __attribute__((vector_size(32)));
wt_v8i x;
__builtin_memcpy(&x, &hit.c[0], 32);
wt_v8i zero = {0, 0, 0, 0, 0, 0, 0, 0};
return __builtin_ia32_movmskps256((wt_v8f)(x != zero));
#else
int m = 0;
for (int j = 0; j < 8; ++j) m |= (hit.c[j] != 0) << j;
return m;
#endif
""")
def lane_mask8(hit: _vec8i) -> int:
    """The 8 lanes' hit flags as bits: one ``vmovmskps`` on AVX CPUs (clang assembles it from ~20
    instructions otherwise), a plain loop on CUDA and other CPUs; the same int everywhere."""
    ...


@functools.lru_cache(maxsize=None)
def child_tests(width: int = limits.WIDE_WIDTH):
    """``test_children(wide, node, ray, t_min, bound) -> ChildHits``: the slab tests of a node's ``width`` children."""
    arrays = wide_arrays_type(width)
    vec_f = wp.types.vector(length=width, dtype=wp.float32)
    vec_i = wp.types.vector(length=width, dtype=wp.int32)

    class ChildHits:
        entry: vec_f  # entry distance per lane
        hit: vec_i  # 1 where the child exists and its box is entered within the bound
        mask: int  # the hit lanes as bits

    ChildHits.__name__ = ChildHits.__qualname__ = f"ChildHits{width}"
    hits_type = wp.struct(ChildHits)

    def test_children(wide: arrays, node: int, ray: Ray, t_min: float, bound: float) -> hits_type:
        out = hits_type()
        ox = ray.org[0]
        oy = ray.org[1]
        oz = ray.org[2]
        dx = ray.inv_dir[0]
        dy = ray.inv_dir[1]
        dz = ray.inv_dir[2]
        at = ix(node * 6)
        lo_x = wide.boxes[at]
        lo_y = wide.boxes[ix(at + 1)]
        lo_z = wide.boxes[ix(at + 2)]
        hi_x = wide.boxes[ix(at + 3)]
        hi_y = wide.boxes[ix(at + 4)]
        hi_z = wide.boxes[ix(at + 5)]
        refs = wide.child[node]
        entry = vec_f()
        hit = vec_i()
        for j in range(wp.static(width)):
            # slab_entry's arithmetic, one lane per child (no branch: compiled to vector code),
            # but the exit is widened as max(t * SLAB_EPS, t * SLAB_SHRINK): no division, a
            # negative exit a little wider still.  (A select between the two constants stops
            # clang vectorising the lanes: keep this form.)
            tx0 = (lo_x[j] - ox) * dx
            tx1 = (hi_x[j] - ox) * dx
            ty0 = (lo_y[j] - oy) * dy
            ty1 = (hi_y[j] - oy) * dy
            tz0 = (lo_z[j] - oz) * dz
            tz1 = (hi_z[j] - oz) * dz
            t_near = fmax(fmax(fmin(tx0, tx1), fmin(ty0, ty1)), fmax(fmin(tz0, tz1), t_min))
            t_far = fmin(fmin(fmax(tx0, tx1), fmax(ty0, ty1)), fmax(tz0, tz1))
            t_far = fmax(t_far * SLAB_EPS, t_far * SLAB_SHRINK)
            t_far = fmin(t_far, bound)
            entry[j] = t_near
            hit[j] = wp.where(t_near <= t_far, 1, 0) * wp.where(refs[j] != NO_CHILD, 1, 0)
        mask = int(0)
        if wp.static(width == 8):
            mask = lane_mask8(hit)
        else:
            for j in range(wp.static(width)):
                mask = mask | (hit[j] << j)
        out.entry = entry
        out.hit = hit
        out.mask = mask
        return out

    test_children.__name__ = test_children.__qualname__ = f"test_children{width}"
    return wp.func(test_children)


@functools.lru_cache(maxsize=None)
def wide_walk(v: Visitor, width: int = limits.WIDE_WIDTH, stack: int = limits.WIDE_STACK_SIZE):
    """The ``width``-wide tree's walk with visitor ``v``: ``walk(bvh, wide, ray, t_min, ctx, state) -> state``.

    For a valid ray over a non-empty tree (the caller checks); the root box is tested here.  Its
    local stack holds ``stack`` entries: only for trees whose ``stack_need`` is at most that.
    """
    arrays = wide_arrays_type(width)
    test_children = child_tests(width)
    node_stack_type = wp.types.vector(length=stack, dtype=wp.int32)
    dist_stack_type = wp.types.vector(length=stack, dtype=wp.float32)
    bits = width.bit_length() - 1

    def walk(bvh: BvhArrays, wide: arrays, ray: Ray, t_min: float, ctx: v.context, s: v.state) -> v.state:
        t_eps = rounding_slack(ray, bvh.root_lo, bvh.root_hi)
        bound = widen(wp.static(v.reach)(ctx, s), t_eps)
        if slab_entry(ray, bvh.root_lo, bvh.root_hi, t_min, bound) >= T_FAR:
            return s
        d = ray.inv_dir
        octant = wp.where(d[0] < 0.0, 1, 0) + wp.where(d[1] < 0.0, 2, 0) + wp.where(d[2] < 0.0, 4, 0)
        node_stack = node_stack_type()
        dist_stack = dist_stack_type()
        sp = int(0)
        node = wide.root
        while node != NO_CHILD:
            if node >= 0:
                s = wp.static(v.node)(s)
                here = ix(node)
                tested = wp.static(test_children)(wide, here, ray, t_min, bound)
                entry = tested.entry
                hit = tested.hit
                mask = tested.mask
                hits = wp.bit_count(mask)
                lanes = ix(here * wp.static(width))
                node = NO_CHILD
                if hits == 1:
                    node = wide.child_ref[ix(lanes + lowest_lane(mask))]
                elif hits == 2:
                    # Go to the nearer, push the farther.
                    j0 = lowest_lane(mask)
                    j1 = lowest_lane(mask & (mask - 1))
                    t0 = entry[ix(j0)]
                    t1 = entry[ix(j1)]
                    c0 = wide.child_ref[ix(lanes + j0)]
                    c1 = wide.child_ref[ix(lanes + j1)]
                    near1 = t1 < t0
                    node_stack[ix(sp)] = wp.where(near1, c0, c1)
                    dist_stack[ix(sp)] = wp.where(near1, t0, t1)
                    sp += 1
                    node = wp.where(near1, c1, c0)
                elif hits > 2:
                    # Push every child hit, farthest first in the octant's order; the nearest is popped next.
                    code = wide.order[ix(here * OCTANTS + octant)]
                    for k in range(wp.static(width)):
                        j = (code >> wp.static(bits * (width - 1 - k))) & wp.static(width - 1)
                        node_stack[ix(sp)] = wide.child_ref[ix(lanes + j)]
                        dist_stack[ix(sp)] = entry[ix(j)]
                        sp += hit[ix(j)]
            else:
                e = ix(-2 - node)
                s = wp.static(v.leaf)(bvh, ray, e >> LEAF_COUNT_BITS, (e & LEAF_COUNT_MASK) + 1, t_min, t_eps, ctx, s)
                if wp.static(v.done)(ctx, s):
                    return s
                bound = widen(wp.static(v.reach)(ctx, s), t_eps)
                node = NO_CHILD
            # Pop; drop entries whose box starts beyond the bound (with PET, the current hit).
            while node == NO_CHILD and sp > 0:
                sp -= 1
                if dist_stack[ix(sp)] <= bound:
                    node = node_stack[ix(sp)]
        return s

    suffix = "" if stack == limits.WIDE_STACK_SIZE else f"_s{stack}"
    walk.__name__ = walk.__qualname__ = walk_name(f"wide{width}{suffix}", v)
    return wp.func(walk)


@functools.lru_cache(maxsize=None)
def traverse_wide_func(width: int = limits.WIDE_WIDTH, stack: int = limits.WIDE_STACK_SIZE, counters: bool = True):
    """``traverse`` on the ``width``-wide tree; ``nodes`` counts wide nodes, ``leaves`` leaves (without
    ``counters``, ``nodes`` stays 0)."""
    arrays = wide_arrays_type(width)
    visitor = NEAREST if counters else NEAREST_QUIET

    def traverse_wide(bvh: BvhArrays, wide: arrays, ray: Ray, t_min: float, t_max: float, seed_slot: int, pet: int,
                      any_hit: int) -> Hit:
        q = hit_query(t_max, pet, any_hit)
        s = start_walk(bvh, ray, t_min, seed_slot, q)
        if s.walk == 0:
            return s.h
        return wp.static(wide_walk(visitor, width, stack))(bvh, wide, ray, t_min, q, s.h)

    traverse_wide.__name__ = traverse_wide.__qualname__ = f"traverse_wide{width}_s{stack}{'' if counters else '_quiet'}"
    return wp.func(traverse_wide)


#: The default width's closest- and any-hit walk.
traverse_wide = traverse_wide_func()
