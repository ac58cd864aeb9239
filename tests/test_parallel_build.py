"""The parallel builder: the same tree, node for node, whatever the thread count; its hits equal Embree's.

The oracle for the tree is the one-thread build (one launch of the sequential
kernel, no top phase); the oracle for the hits is Embree.  A small
``PARALLEL_BUILD_MIN`` makes even the bundled scenes go through several
levels of split-with-all-threads nodes and many concurrent subtrees.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import wtrace.accel.bvh
from wtrace import build_bvh, trace

import oracles as O

TREE = ("node_lo", "node_hi", "node_first", "node_count", "prim_idx")


def assert_same_tree(a, b, what: str = "") -> None:
    for field in TREE:
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{what} {field}")


@pytest.mark.parametrize("name", O.SCENE_NAMES)
def test_one_two_three_threads_build_the_same_tree_with_embree_hits(name, monkeypatch):
    v, f, o, d = O.scene_with_camera(name, 40, 30)
    one = build_bvh(v, f, threads=1)
    monkeypatch.setattr(wtrace.accel.bvh, "PARALLEL_BUILD_MIN", 3000)
    for threads in (2, 3):
        many = build_bvh(v, f, threads=threads)
        assert_same_tree(one, many, f"{name} threads={threads}")
    many.validate()
    h = trace(many, o, d)
    et, eid = O.embree_closest(v, f, o, d)
    O.assert_hits_match(h.t, h.triangle, et, eid, v, f, o, d, t_rtol=2e-5, what=name)
    assert h.hit.sum() > 100  # enough hits to compare


def test_the_threshold_does_not_change_the_tree(monkeypatch):
    v, f, _, _ = O.scene_with_camera("bunny", 4, 4)
    ref = build_bvh(v, f, threads=2)
    for cut in (500, 4000, 30_000):
        monkeypatch.setattr(wtrace.accel.bvh, "PARALLEL_BUILD_MIN", cut)
        assert_same_tree(ref, build_bvh(v, f, threads=3), f"cut={cut}")


@settings(max_examples=25)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 400), threads=st.integers(2, 4), cut=st.integers(1, 300),
       degenerate=st.floats(0, 0.5), leaf_size=st.integers(1, 8), bins=st.sampled_from([2, 5, 32]))
def test_any_soup_any_threads_same_tree(seed, n, threads, cut, degenerate, leaf_size, bins):
    """Random soups with clusters, duplicates and zero-area triangles (never indexed) mixed in."""
    rng = np.random.default_rng(seed)
    centres = rng.integers(0, 4, (n, 1, 3)).astype(np.float64)  # many coincident centroids
    tri = centres + rng.normal(scale=0.2, size=(n, 3, 3))
    flat = rng.random(n) < degenerate
    tri[flat, 2] = tri[flat, 1]  # zero area
    v = tri.reshape(-1, 3).astype(np.float32)
    f = np.arange(3 * n).reshape(n, 3)
    one = build_bvh(v, f, leaf_size=leaf_size, bins=bins, threads=1)
    old = wtrace.accel.bvh.PARALLEL_BUILD_MIN
    wtrace.accel.bvh.PARALLEL_BUILD_MIN = cut
    try:
        many = build_bvh(v, f, leaf_size=leaf_size, bins=bins, threads=threads)
    finally:
        wtrace.accel.bvh.PARALLEL_BUILD_MIN = old
    assert_same_tree(one, many)
    many.validate()
