"""The wide BVH (every width the walk is compiled for): the collapse keeps every leaf once inside its wide
parent, the walk gives the binary walk's ids, t, u and v bit for bit, and no tree overflows the wide stack."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import wtrace
from wtrace.accel.bvh import Bvh
from wtrace.accel.device import scene_bvh
from wtrace.accel.wide import collapse, leaf_of_ref
from wtrace.base.limits import NO_CHILD, WIDE_STACK_SIZE, WIDE_WIDTH, WIDE_WIDTHS
from wtrace.kernels.wide import lane_mask8
from wtrace.tracing.closest import ray_batch, trace_batch

import oracles as O


def _walks(bvh, o, d, any_hit: bool, widths=WIDE_WIDTHS):
    """The binary walk's (t, id, u, v, nodes, leaves, tests) and each width's."""
    o, d, t0, t1, _ = ray_batch(o, d, None, None, bvh)
    ref = trace_batch(bvh, o, d, t0, t1, True, any_hit, False)
    return ref, {w: trace_batch(bvh, o, d, t0, t1, True, any_hit, True, w) for w in widths}


def _assert_same_bits(got, ref) -> None:
    for name, g, r in zip(("t", "triangle", "u", "v"), got[:4], ref[:4]):
        np.testing.assert_array_equal(np.asarray(g).view(np.uint32), np.asarray(r).view(np.uint32), err_msg=name)


def _assert_real_blockers(bvh, o, d, got, ref) -> None:
    """Any-hit: the same rays blocked, each by a triangle the ray really meets at the t reported."""
    hit = got[1] >= 0
    np.testing.assert_array_equal(hit, ref[1] >= 0)
    t, _ = O.ray_triangle_t(bvh.vertices, bvh.faces, o[hit], d[hit], got[1][hit])
    np.testing.assert_allclose(got[0][hit], t, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("name", O.SCENE_NAMES)
def test_wide_walks_give_the_binary_walks_hits_bit_for_bit(name: str) -> None:
    sc = wtrace.load_scene(name)
    bvh = scene_bvh(sc)
    o, d = O.random_rays(sc.vertices, sc.faces, 4000, np.random.default_rng(7))  # half aimed at vertices and edges
    ref, wide = _walks(bvh, o, d, any_hit=False)
    assert (ref[1] >= 0).mean() > 0.4
    for width, got in wide.items():
        _assert_same_bits(got, ref)
        # ``width`` children per step: fewer interior steps than the binary walk.
        assert got[4].mean() < (0.75 if width == 4 else 0.55) * ref[4].mean()
    assert wide[8][4].mean() < wide[4][4].mean()
    ref, wide = _walks(bvh, o, d, any_hit=True)
    for got in wide.values():
        _assert_real_blockers(bvh, o, d, got, ref)


def test_camera_rays_and_pet_off_give_the_same_hits() -> None:
    v, f, o, d = O.scene_with_camera("sponza", 48, 32)
    bvh = wtrace.build_bvh(v, f)
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    ref = wtrace.trace(bvh, o, d)
    got = wtrace.trace(bvh, o, d, optimizations="pet,wide")
    naive = wtrace.trace(bvh, o, d, optimizations="wide")  # no PET: the same hits, more work
    for h in (got, naive):
        _assert_same_bits((h.t, h.triangle, h.u, h.v), (ref.t, ref.triangle, ref.u, ref.v))
    assert naive.steps.sum() > got.steps.sum()


@pytest.mark.parametrize("width", WIDE_WIDTHS)
def test_collapse_keeps_every_leaf_once_inside_its_parent(width: int) -> None:
    bvh = scene_bvh(wtrace.load_scene("sibenik"))
    w = collapse(bvh, width)
    assert w.width == width and w.child.shape == (w.node_count, width) and w.boxes.shape == (w.node_count, 6, width)
    refs = w.child[w.child != NO_CHILD]
    first, count = leaf_of_ref(refs[refs <= -2])
    inner = refs[refs >= 0]
    # Each binary leaf once (same slot ranges); each wide node except the root once.
    leaves = np.flatnonzero(bvh.leaf_mask)
    np.testing.assert_array_equal(np.sort(first), np.sort(bvh.node_first[leaves]))
    np.testing.assert_array_equal(count[np.argsort(first)], bvh.node_count[leaves][np.argsort(bvh.node_first[leaves])])
    np.testing.assert_array_equal(np.sort(inner), np.arange(1, w.node_count))
    # Most nodes are full, and a wide node's children fit inside the boxes its parent stores for it.
    full = (w.child != NO_CHILD).sum(axis=1)
    assert full.mean() > width / 2 and full.min() >= 2
    parent, lane = np.nonzero(w.child >= 0)
    kid = w.child[parent, lane]
    used = w.child[kid] != NO_CHILD
    assert (np.where(used[:, None, :], w.boxes[kid, 0:3], np.inf) >= w.boxes[parent, 0:3, lane][:, :, None]).all()
    assert (np.where(used[:, None, :], w.boxes[kid, 3:6], -np.inf) <= w.boxes[parent, 3:6, lane][:, :, None]).all()
    # Each octant's order is a permutation of the lanes, empty lanes last.
    bits = width.bit_length() - 1
    order = (w.order[:, :, None] >> (bits * np.arange(width))) & (width - 1)  # (M, 8, width), nearest first
    np.testing.assert_array_equal(np.sort(order, axis=2), np.broadcast_to(np.arange(width), order.shape))
    empty = np.take_along_axis(np.repeat((w.child == NO_CHILD)[:, None, :], 8, 1), order, axis=2)
    assert (np.diff(empty.astype(int), axis=2) >= 0).all()
    assert not w.rebuilt and w.stack_need <= WIDE_STACK_SIZE


def test_octant_order_puts_the_nearer_child_first() -> None:
    """Two unit boxes along x: a ray going +x meets the one at lower x first, and the order says so."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 0, 0], [6, 0, 0], [5, 1, 0]], np.float32)
    bvh = wtrace.build_bvh(v, np.array([[0, 1, 2], [3, 4, 5]], np.int32), leaf_size=1)
    for width in WIDE_WIDTHS:
        w = collapse(bvh, width)
        lo_x = w.boxes[0, 0, :2]
        near = int(np.argmin(lo_x))
        assert w.order[0, 0] & (width - 1) == near  # octant 0: +x, +y, +z
        assert w.order[0, 1] & (width - 1) == 1 - near  # octant 1: -x


def test_single_leaf_tree() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    bvh = wtrace.build_bvh(v, np.array([[0, 1, 2]], np.int32))
    assert collapse(bvh).node_count == 0
    o = np.array([[0.2, 0.2, -1.0], [2.0, 2.0, -1.0]], np.float32)
    d = np.array([[0, 0, 1], [0, 0, 1]], np.float32)
    ref, wide = _walks(bvh, o, d, any_hit=False)
    np.testing.assert_array_equal(ref[1], [0, -1])
    for got in wide.values():
        _assert_same_bits(got, ref)


def test_degenerate_triangles_and_one_leaf_per_triangle() -> None:
    """Zero-area, repeated and coplanar triangles in leaves of one: the same answers as the binary walk."""
    rng = np.random.default_rng(5)
    v = rng.random((60, 3)).astype(np.float32)
    f = rng.integers(0, 60, (200, 3)).astype(np.int32)
    f[:20, 2] = f[:20, 1]  # zero area
    f[20:40] = f[40:60]  # each listed twice
    bvh = wtrace.build_bvh(v, f, leaf_size=1)
    o, d = O.random_rays(v, f, 3000, np.random.default_rng(6))
    for any_hit in (False, True):
        ref, wide = _walks(bvh, o, d, any_hit)
        for got in wide.values():
            if any_hit:
                _assert_real_blockers(bvh, o, d, got, ref)
            else:
                _assert_same_bits(got, ref)


def deep_tree(levels: int) -> Bvh:
    """A hand-made tree whose plain 8-wide collapse needs more stack than the walk holds.

    Each level is a complete binary subtree three deep: seven of its eight bottom slots are leaves,
    the eighth is the next level (smaller, so the collapse opens the level's own nodes first).  An
    8-wide node then holds a whole level and leaves seven entries per level on the stack.
    """
    verts: list[tuple[float, float, float]] = []
    lo: list = []
    hi: list = []
    first: list[int] = []
    count: list[int] = []

    def leaf(level: int, j: int) -> int:
        s = 2.0 ** -level
        z = s * (0.1 + 0.1 * j)
        verts.extend([(0.0, 0.0, z), (s, 0.0, z), (0.0, s, z)])
        tri = np.array(verts[-3:], np.float32)
        lo.append(tri.min(0))
        hi.append(tri.max(0))
        first.append(len(verts) // 3 - 1)
        count.append(1)
        return len(count) - 1

    def subtree(level: int, depth: int, slot: int) -> int:
        if depth == 0:
            return subtree(level + 1, 3, 0) if slot == 7 and level < levels - 1 else leaf(level, slot)
        i = len(count)
        lo.append(None)
        hi.append(None)
        first.append(0)
        count.append(0)
        left = subtree(level, depth - 1, slot)
        right = subtree(level, depth - 1, slot + 2 ** (depth - 1))
        first[i] = right
        lo[i] = np.minimum(lo[left], lo[right])
        hi[i] = np.maximum(hi[left], hi[right])
        return i

    subtree(0, 3, 0)
    v = np.array(verts, np.float32)
    f = np.arange(len(v), dtype=np.int32).reshape(-1, 3)
    return Bvh(np.array(lo, np.float32), np.array(hi, np.float32), np.array(first, np.int32),
               np.array(count, np.int32), np.arange(len(f), dtype=np.int32), v, f, wtrace.BuildConfig(leaf_size=1))


def test_a_tree_too_deep_for_the_wide_stack_is_collapsed_again_or_refused() -> None:
    bvh = deep_tree(15)  # binary depth 45: the binary walk takes it
    assert bvh.depth < 64
    plain = collapse(bvh, WIDE_WIDTH, stack_size=10_000)
    assert not plain.rebuilt and plain.stack_need > WIDE_STACK_SIZE  # the plain collapse would overflow
    w = collapse(bvh)
    assert w.rebuilt and w.stack_need <= WIDE_STACK_SIZE and w.node_count > plain.node_count
    # Walked within its stack, to the binary walk's answers (rays from all around, into the nested levels).
    rng = np.random.default_rng(2)
    target = rng.random((3000, 3)).astype(np.float32) * 2.0 ** -rng.integers(0, 15, (3000, 1))
    target[:, 2] *= 0.8
    o = (target + rng.normal(size=(3000, 3)) * 2.0).astype(np.float32)
    d = (target - o).astype(np.float32)
    for any_hit in (False, True):
        ref, wide = _walks(bvh, o, d, any_hit)
        assert (ref[1] >= 0).mean() > 0.5
        for got in wide.values():
            if any_hit:
                _assert_real_blockers(bvh, o, d, got, ref)
            else:
                _assert_same_bits(got, ref)
    with pytest.raises(ValueError, match="stack entries"):
        collapse(bvh, WIDE_WIDTH, stack_size=16)  # shallower than the binary tree: no collapse fits
    with pytest.raises(ValueError, match="width"):
        collapse(bvh, 16)


def test_trace_threads_give_the_same_hits() -> None:
    sc = wtrace.load_scene("bunny")
    bvh = scene_bvh(sc)
    o, d = O.random_rays(sc.vertices, sc.faces, 40000, np.random.default_rng(9))
    one = wtrace.trace(bvh, o, d, optimizations="pet,wide")
    two = wtrace.trace(bvh, o, d, optimizations="pet,wide", threads=2)
    for a, b in ((one.t, two.t), (one.triangle, two.triangle), (one.u, two.u), (one.nodes, two.nodes)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="threads"):
        wtrace.trace(bvh, o, d, threads=0)


def test_counters_compiled_out_give_the_same_hits_and_zero_counts() -> None:
    sc = wtrace.load_scene("office")
    bvh = scene_bvh(sc)
    o, d = O.random_rays(sc.vertices, sc.faces, 3000, np.random.default_rng(4))
    for opts in ("pet", "pet,wide"):
        for any_hit in (False, True):
            ref = wtrace.trace(bvh, o, d, any_hit=any_hit, optimizations=opts)
            quiet = wtrace.trace(bvh, o, d, any_hit=any_hit, optimizations=opts, counters=False)
            _assert_same_bits((quiet.t, quiet.triangle, quiet.u, quiet.v), (ref.t, ref.triangle, ref.u, ref.v))
            assert ref.nodes.sum() > 0 and not quiet.nodes.any() and not quiet.leaves.any() and not quiet.tests.any()
    with pytest.raises(TypeError, match="counters"):
        wtrace.trace(bvh, o, d, counters=1)


_Lanes8 = wp.types.vector(length=8, dtype=wp.int32)


@wp.kernel(enable_backward=False)
def _masks_kernel(out: wp.array2d(dtype=wp.int32)):
    i = wp.tid()
    v = _Lanes8()
    plain = int(0)
    for j in range(8):
        v[j] = ((i >> j) & 1) * (j + 1)  # any non-zero value is a hit
        plain = plain | (wp.where(v[j] != 0, 1, 0) << j)
    out[i, 0] = lane_mask8(v)
    out[i, 1] = plain


def test_the_native_lane_mask_equals_the_plain_one() -> None:
    out = wp.zeros((256, 2), dtype=wp.int32)
    wp.launch(_masks_kernel, dim=256, outputs=[out])
    m = out.numpy()
    np.testing.assert_array_equal(m[:, 0], np.arange(256))
    np.testing.assert_array_equal(m[:, 1], np.arange(256))
