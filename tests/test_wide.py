"""The 4-wide BVH: the collapse keeps every leaf once inside its wide parent, and walks to the same hits."""

from __future__ import annotations

import numpy as np
import pytest

import wtrace
from wtrace.accel.device import scene_bvh
from wtrace.accel.wide import collapse

import oracles as O


@pytest.mark.parametrize("name", O.SCENE_NAMES)
def test_wide_tree_gives_the_binary_trees_hits(name: str) -> None:
    sc = wtrace.load_scene(name)
    bvh = scene_bvh(sc)
    o, d = O.random_rays(sc.vertices, sc.faces, 20000, np.random.default_rng(7))
    for any_hit in (False, True):
        ref = wtrace.trace(bvh, o, d, any_hit=any_hit)
        got = wtrace.trace(bvh, o, d, any_hit=any_hit, optimizations="pet,wide")
        np.testing.assert_array_equal(got.hit, ref.hit)
        if not any_hit:
            np.testing.assert_array_equal(got.triangle, ref.triangle)
            np.testing.assert_array_equal(got.t.view(np.uint32), ref.t.view(np.uint32))
            np.testing.assert_array_equal(got.u[got.hit], ref.u[ref.hit])
            # Four children per step: fewer interior steps than the binary walk.
            assert got.nodes.mean() < 0.75 * ref.nodes.mean()
    closest = wtrace.trace(bvh, o, d)
    wide_pet = wtrace.trace(bvh, o, d, optimizations="pet,wide")
    naive = wtrace.trace(bvh, o, d, optimizations="wide")  # no PET: the same hits, more work
    np.testing.assert_array_equal(naive.triangle, closest.triangle)
    assert naive.steps.sum() > wide_pet.steps.sum()


def test_collapse_keeps_every_leaf_once_inside_its_parent() -> None:
    sc = wtrace.load_scene("sibenik")
    bvh = scene_bvh(sc)
    w = collapse(bvh)
    refs = w.child[w.child != -1]
    leaves = -(refs[refs <= -2] + 2)
    inner = refs[refs >= 0]
    # Each leaf once; each wide node except the root once.
    np.testing.assert_array_equal(np.sort(leaves), np.arange(len(w.leaf)))
    np.testing.assert_array_equal(np.sort(inner), np.arange(1, w.node_count))
    assert np.array_equal(np.sort(w.leaf[:, 0]), np.sort(bvh.node_first[bvh.leaf_mask]))
    # Most nodes are full, and a wide node's children fit inside the boxes its parent stores for it.
    full = (w.child != -1).sum(axis=1)
    assert full.mean() > 3.0 and full.min() >= 2
    for node in range(w.node_count):
        for j in range(4):
            c = w.child[node, j]
            if c >= 0:
                lo, hi = w.boxes[node, 0:3, j], w.boxes[node, 3:6, j]
                used = w.child[c] != -1
                assert (w.boxes[c, 0:3][:, used] >= lo[:, None]).all()
                assert (w.boxes[c, 3:6][:, used] <= hi[:, None]).all()


def test_single_leaf_tree() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    bvh = wtrace.build_bvh(v, np.array([[0, 1, 2]], np.int32))
    assert collapse(bvh).node_count == 0
    o = np.array([[0.2, 0.2, -1.0], [2.0, 2.0, -1.0]], np.float32)
    d = np.array([[0, 0, 1], [0, 0, 1]], np.float32)
    np.testing.assert_array_equal(wtrace.trace(bvh, o, d, optimizations="pet,wide").triangle, [0, -1])
