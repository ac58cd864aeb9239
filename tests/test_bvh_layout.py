"""The tree's one stored copy (``node_link``, ``child_box``, ``root_box``) and the per-node views made from it.

Oracles: every node's exact box worked out in float64 from the triangles of
its subtree (a leaf's slots; a subtree's leaves are one contiguous slot
range), ``np.nextafter`` for the padding, and the tree laid out again from
its own per-node views.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import oracles as O
import wtrace.accel.bvh
import wtrace
from wtrace import Bvh, build_bvh
from wtrace.accel.device import bvh_arrays, padded_boxes
from wtrace.kernels.build import pad_down, pad_up

DOWN, UP = np.float32(-np.inf), np.float32(np.inf)


def exact_boxes(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) float64 min and max over the vertices of each node's triangles, children before parents."""
    n = bvh.node_count_total
    first, count = bvh.node_first.astype(np.int64), bvh.node_count.astype(np.int64)
    start, end = np.zeros(n, np.int64), np.zeros(n, np.int64)
    for i in range(n - 1, -1, -1):  # children come after their parent
        if count[i] > 0 or n == 1:
            start[i], end[i] = first[i], first[i] + count[i]
        else:
            start[i], end[i] = start[i + 1], end[first[i]]
    tri = bvh.vertices.astype(np.float64)[bvh.faces[bvh.prim_idx]]  # (P, 3, 3) in leaf-slot order
    pad = np.zeros((1, 3))
    lo = np.concatenate([tri.min(axis=1), pad])  # one spare row: reduceat's ranges may end at P
    hi = np.concatenate([tri.max(axis=1), pad])
    cuts = np.column_stack([start, end]).reshape(-1)
    return np.minimum.reduceat(lo, cuts)[::2], np.maximum.reduceat(hi, cuts)[::2]


def assert_layout_is_exact(bvh: Bvh, what: str) -> None:
    lo, hi = exact_boxes(bvh)
    np.testing.assert_array_equal(bvh.node_lo, lo, err_msg=f"{what}: node_lo")
    np.testing.assert_array_equal(bvh.node_hi, hi, err_msg=f"{what}: node_hi")
    np.testing.assert_array_equal(bvh.root_box, np.stack([lo[0], hi[0]]), err_msg=f"{what}: root_box")
    # The stored children's boxes, bit for bit: each child's exact box, one float out; zeros for leaves.
    expect = np.zeros((bvh.node_count_total, 4, 3), np.float32)
    interior = np.flatnonzero(bvh.node_count == 0) if bvh.node_count_total > 1 else np.zeros(0, int)
    for row, child in enumerate((interior + 1, bvh.node_first[interior])):
        expect[interior, 2 * row] = np.nextafter(lo[child].astype(np.float32), DOWN)
        expect[interior, 2 * row + 1] = np.nextafter(hi[child].astype(np.float32), UP)
    assert bvh.child_box.tobytes() == expect.tobytes(), f"{what}: child_box"
    plo, phi = padded_boxes(bvh)
    assert plo.tobytes() == np.nextafter(lo.astype(np.float32), DOWN).tobytes(), f"{what}: padded lo"
    assert phi.tobytes() == np.nextafter(hi.astype(np.float32), UP).tobytes(), f"{what}: padded hi"


@pytest.mark.parametrize("name", O.SCENE_NAMES)
def test_stored_layout_and_views_match_the_triangles_on_every_scene(name, monkeypatch):
    v, f, _, _ = O.scene_with_camera(name, 4, 4)
    monkeypatch.setattr(wtrace.accel.bvh, "PARALLEL_BUILD_MIN", 5000)
    for threads in (1, 3):
        bvh = build_bvh(v, f, threads=threads)
        assert_layout_is_exact(bvh, f"{name} threads={threads}")
        assert bvh.depth == int(bvh.depths().max())  # the builder's depth is the tree's


def special_soup(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Triangles whose corners sit on zeros (both signs), subnormals, powers of two and their neighbours."""
    tiny = np.float32(1.4e-45)
    values = np.array([0.0, -0.0, tiny, -tiny, 3 * tiny, 1.1754944e-38, -1.1754944e-38, 1.0, -1.0, 2.0, 0.5,
                       np.nextafter(np.float32(1), DOWN), np.nextafter(np.float32(2), UP), 1024.0, -3.0], np.float32)
    v = rng.choice(values, size=(3 * n, 3)) + rng.integers(0, 3, (3 * n, 1)).astype(np.float32)
    return v.astype(np.float32), np.arange(3 * n).reshape(n, 3)


@pytest.mark.parametrize("seed", range(6))
def test_layout_is_exact_at_zeros_subnormals_and_powers_of_two(seed, monkeypatch):
    v, f = special_soup(np.random.default_rng(seed), 300)
    monkeypatch.setattr(wtrace.accel.bvh, "PARALLEL_BUILD_MIN", 40)
    for threads in (1, 2):
        bvh = build_bvh(v, f, leaf_size=2, threads=threads)
        bvh.validate()
        assert_layout_is_exact(bvh, f"seed {seed} threads={threads}")


@wp.kernel
def _pad_kernel(x: wp.array(dtype=float), lo_out: wp.array(dtype=float), hi_out: wp.array(dtype=float)):
    i = wp.tid()
    lo_out[i] = pad_down(x[i])
    hi_out[i] = pad_up(x[i])


def test_kernel_padding_is_nextafter_bit_for_bit():
    rng = np.random.default_rng(0)
    bits = rng.integers(-(2**31), 2**31, 2_000_000, dtype=np.int64).astype(np.int32)
    edges = np.ldexp(np.float32(1), np.arange(-149, 128)).astype(np.float32)
    near = np.concatenate([edges, -edges, [0.0, -0.0, np.finfo(np.float32).max, -np.finfo(np.float32).max]])
    near = np.concatenate([near] + [np.nextafter(near, to) for to in (DOWN, UP)]).astype(np.float32)
    x = np.concatenate([bits.view(np.float32), near, np.arange(1, 10_000, dtype=np.int32).view(np.float32)])
    x = x[np.isfinite(x)]
    lo, hi = wp.empty(len(x), dtype=float, device="cpu"), wp.empty(len(x), dtype=float, device="cpu")
    wp.launch(_pad_kernel, dim=len(x), inputs=[wp.array(x, dtype=float, device="cpu")], outputs=[lo, hi], device="cpu")
    with np.errstate(over="ignore"):  # nextafter(+-max) is +-inf, as the kernel's
        assert lo.numpy().view(np.int32).tolist() == np.nextafter(x, DOWN).view(np.int32).tolist()
        assert hi.numpy().view(np.int32).tolist() == np.nextafter(x, UP).view(np.int32).tolist()


def test_per_node_arrays_lay_out_the_same_tree_and_views_are_read_only():
    v, f, o, d = O.scene_with_camera("bunny", 24, 24)
    built = build_bvh(v, f)
    again = Bvh(built.node_lo, built.node_hi, built.node_first, built.node_count, built.prim_idx, v, f, built.config)
    for name in ("node_link", "child_box", "root_box"):
        assert getattr(again, name).tobytes() == getattr(built, name).tobytes(), name
    assert np.shares_memory(built.node_first, built.node_link) and np.shares_memory(built.node_count, built.node_link)
    for view in (built.node_lo, built.node_hi, built.node_first, built.node_count):
        with pytest.raises(ValueError, match="read-only"):
            view[0] = 0
    h1, h2 = wtrace.trace(built, o, d), wtrace.trace(again, o, d)
    for field in ("t", "triangle", "nodes", "leaves", "tests"):
        np.testing.assert_array_equal(getattr(h1, field), getattr(h2, field))


def test_changed_per_node_arrays_lay_a_new_tree_out():
    v, f, _, _ = O.scene_with_camera("office", 4, 4)
    old = build_bvh(v, f)
    bvh_arrays(old)
    hi = old.node_hi.copy()
    hi[0] += 1  # a bigger root box
    leaf = np.flatnonzero(old.node_count > 0)[0]
    hi[leaf] += 2
    bvh = Bvh(old.node_lo, hi, old.node_first, old.node_count, old.prim_idx, v, f, old.config)
    assert bvh._device_cache == {}  # nothing of the old tree's copies
    np.testing.assert_array_equal(bvh.node_hi, hi)
    np.testing.assert_array_equal(bvh.root_box[1], hi[0])
    with pytest.raises(wtrace.accel.bvh.BvhError, match="box"):
        bvh.validate()


def test_broken_hand_made_trees_give_views_and_a_named_refusal():
    v, f = np.eye(3, dtype=np.float32), np.array([[0, 1, 2], [0, 1, 2]])
    lo, hi = np.zeros((3, 3)), np.ones((3, 3))
    # The root's right child points outside the tree: the views leave it out, validate() names it.
    bad = Bvh(lo, hi, np.array([7, 0, 1]), np.array([0, 1, 1]), np.arange(2), v, f, wtrace.BuildConfig())
    assert np.isnan(bad.node_lo[2]).all() and bad.node_lo[1].tolist() == [0, 0, 0]
    with pytest.raises(wtrace.accel.bvh.BvhError, match="right child"):
        bad.validate()
    with pytest.raises(ValueError, match="node_hi"):
        Bvh(lo, hi[:2], np.array([2, 0, 1]), np.array([0, 1, 1]), np.arange(2), v, f, wtrace.BuildConfig())
