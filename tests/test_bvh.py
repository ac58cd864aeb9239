"""Tests of wtrace.build_bvh and the Bvh container (invariants, parameters, bad input)."""

from __future__ import annotations

import numpy as np
import pytest

import wtrace
from wtrace import BuildConfig, Bvh, build_bvh
from wtrace.accel.bvh import BvhError

from oracles import SCENE_NAMES, triangle_areas


def soup(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    centres = rng.random((n, 1, 3)) * 10
    tri = centres + rng.normal(scale=0.3, size=(n, 3, 3))
    return tri.reshape(-1, 3).astype(np.float32), np.arange(3 * n, dtype=np.int32).reshape(n, 3)


def icosphere(subdivisions: int = 3):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.int32)


def _depths_by_walk(bvh: Bvh) -> np.ndarray:
    """Node depths by one pass in depth-first order (parents precede children)."""
    depth = np.zeros(bvh.node_count_total, np.int32)
    if bvh.node_count_total > 1:
        for i in np.flatnonzero(bvh.node_count == 0):
            depth[i + 1] = depth[bvh.node_first[i]] = depth[i] + 1
    return depth


def check_stats(bvh: Bvh):
    st = bvh.stats()
    assert st["triangles"] == len(bvh.faces)
    assert st["indexed_triangles"] == len(bvh.prim_idx)
    assert st["nodes"] == len(bvh.node_count) == len(bvh.node_first) == len(bvh.node_lo) == len(bvh.node_hi)
    if st["indexed_triangles"] > 0:
        assert st["nodes"] == 2 * st["leaves"] - 1
    assert sum(st["leaf_sizes"].values()) == st["leaves"]
    assert sum(k * c for k, c in st["leaf_sizes"].items()) == st["indexed_triangles"]
    assert st["depth"] == bvh.depth >= 0
    assert st["depth"] == int(_depths_by_walk(bvh).max())
    np.testing.assert_array_equal(bvh.depths(), _depths_by_walk(bvh))
    assert np.isfinite(st["sah_cost"]) and st["sah_cost"] > 0 or st["indexed_triangles"] == 0
    assert st["build_seconds"] >= 0
    assert bvh.node_lo.dtype == np.float32 and bvh.node_first.dtype == np.int32
    assert bvh.prim_idx.dtype == np.int32
    return st


# ------------------------------------------------------------- bundled meshes
@pytest.mark.parametrize("name", SCENE_NAMES)
def test_bundled_mesh_validates(ply_meshes, name):
    v, f = ply_meshes[name]
    bvh = build_bvh(v, f)
    bvh.validate()
    st = check_stats(bvh)
    assert st["depth"] < 64
    assert max(st["leaf_sizes"]) <= 4
    keep = np.flatnonzero(triangle_areas(v, f) > 0)
    assert np.array_equal(np.sort(bvh.prim_idx), keep)
    # The root box is the bounds of the non-degenerate triangles.
    used = v[f[keep].reshape(-1)]
    assert np.array_equal(bvh.node_lo[0], used.min(0)) and np.array_equal(bvh.node_hi[0], used.max(0))


def test_bundled_triangle_counts(ply_meshes):
    counts = {n: len(ply_meshes[n][1]) for n in SCENE_NAMES}
    assert counts == {"bunny": 69451, "conference": 331179, "sibenik": 75284, "office": 34000, "sponza": 66450}
    v, f = ply_meshes["conference"]
    zero = int((triangle_areas(v, f) == 0).sum())
    assert zero == 53627
    bvh = build_bvh(v, f)
    assert len(bvh.prim_idx) == len(f) - zero


# ------------------------------------------------------------------ small trees
def test_single_triangle():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    bvh = build_bvh(v, np.array([[0, 1, 2]]))
    bvh.validate()
    assert bvh.node_count_total == 1 and bvh.node_count[0] == 1 and bvh.node_first[0] == 0
    assert bvh.prim_idx.tolist() == [0]
    assert bvh.depth == 0
    np.testing.assert_array_equal(bvh.node_lo[0], [0, 0, 0])
    np.testing.assert_array_equal(bvh.node_hi[0], [1, 1, 0])
    check_stats(bvh)
    assert bvh.sah_cost() == pytest.approx(1.0)


@pytest.mark.parametrize("copies", [2, 5, 100, 1000])
def test_coincident_triangles(copies):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    f = np.tile([[0, 1, 2]], (copies, 1))
    bvh = build_bvh(v, f)
    bvh.validate()
    st = check_stats(bvh)
    assert sorted(bvh.prim_idx.tolist()) == list(range(copies))
    assert max(st["leaf_sizes"]) <= 4
    assert st["depth"] <= int(np.ceil(np.log2(copies))) + 1  # median splits: balanced


def test_coincident_triangles_separate_vertices():
    # Same geometry, separate vertex copies (centroids equal, boxes equal).
    v = np.tile(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), (50, 1))
    f = np.arange(150).reshape(50, 3)
    bvh = build_bvh(v, f, leaf_size=2)
    bvh.validate()
    assert max(bvh.leaf_size_histogram()) <= 2


@pytest.mark.parametrize("leaf_size", [1, 2, 3, 4, 8, 16])
def test_leaf_size_respected(leaf_size):
    v, f = soup(500, seed=leaf_size)
    bvh = build_bvh(v, f, leaf_size=leaf_size)
    bvh.validate()
    st = check_stats(bvh)
    assert max(st["leaf_sizes"]) <= leaf_size
    assert bvh.config.leaf_size == leaf_size
    if leaf_size == 1:
        assert st["leaves"] == 500 and st["nodes"] == 999


def test_leaf_size_respected_on_icosphere():
    v, f = icosphere(4)
    for ls in (1, 2, 7):
        bvh = build_bvh(v, f, leaf_size=ls)
        bvh.validate()
        assert max(bvh.leaf_size_histogram()) <= ls


@pytest.mark.parametrize("bins", [2, 3, 8, 16, 32, 256])
def test_bins_in_range(bins):
    v, f = soup(300)
    bvh = build_bvh(v, f, bins=bins)
    bvh.validate()
    assert bvh.config.bins == bins
    check_stats(bvh)


def test_more_bins_not_much_worse():
    v, f = icosphere(4)
    c2 = build_bvh(v, f, bins=2).sah_cost()
    c32 = build_bvh(v, f, bins=32).sah_cost()
    assert c32 <= c2 * 1.05


@pytest.mark.parametrize("bins", [0, 1, 257, 1000, -4, 2.5, "16", None])
def test_bins_out_of_range(bins):
    v, f = soup(10)
    with pytest.raises(ValueError, match="bins"):
        build_bvh(v, f, bins=bins)


@pytest.mark.parametrize("leaf_size", [0, -1, 65, 3.0, "4"])
def test_leaf_size_out_of_range(leaf_size):
    v, f = soup(10)
    with pytest.raises(ValueError, match="leaf_size"):
        build_bvh(v, f, leaf_size=leaf_size)


def test_config_object_used():
    v, f = soup(200)
    bvh = build_bvh(v, f, leaf_size=4, config=BuildConfig(leaf_size=1, bins=8))
    assert bvh.config == BuildConfig(leaf_size=1, bins=8)
    assert max(bvh.leaf_size_histogram()) == 1
    with pytest.raises(ValueError):
        BuildConfig(traversal_cost=0.0)
    with pytest.raises(ValueError):
        BuildConfig(intersection_cost=-1.0)


def test_high_intersection_cost_gives_bigger_leaves():
    v, f = soup(2000)
    cheap = build_bvh(v, f, config=BuildConfig(leaf_size=8, traversal_cost=100.0, intersection_cost=0.01))
    dear = build_bvh(v, f, config=BuildConfig(leaf_size=8, traversal_cost=0.01, intersection_cost=100.0))
    cheap.validate()
    dear.validate()
    assert cheap.stats()["leaves"] < dear.stats()["leaves"]


# --------------------------------------------------------------- zero-area
def test_zero_area_triangles_not_indexed():
    v, f = soup(200, seed=3)
    rng = np.random.default_rng(3)
    # Degenerate: repeated vertex, collinear vertices, all three equal.
    extra_v = np.array([[1, 1, 1], [2, 2, 2], [3, 3, 3], [5, 5, 5]], np.float32)
    base = len(v)
    v = np.concatenate([v, extra_v])
    bad = np.array([[base, base, base + 1], [base, base + 1, base + 2], [base + 3] * 3, [0, 0, 1]])
    pos = rng.choice(len(f) + len(bad), len(bad), replace=False)
    faces = np.empty((len(f) + len(bad), 3), np.int64)
    mask = np.zeros(len(faces), bool)
    mask[pos] = True
    faces[mask] = bad
    faces[~mask] = f
    bvh = build_bvh(v, faces)
    bvh.validate()
    assert np.array_equal(np.sort(bvh.prim_idx), np.flatnonzero(~mask))
    st = check_stats(bvh)
    assert st["triangles"] == len(faces) and st["indexed_triangles"] == len(f)


def test_all_zero_area():
    v = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2]], np.float32)
    bvh = build_bvh(v, np.array([[0, 1, 2], [0, 0, 0], [1, 2, 1]]))
    bvh.validate()
    assert len(bvh.prim_idx) == 0
    assert bvh.node_count_total == 1
    st = bvh.stats()
    assert st["indexed_triangles"] == 0 and st["triangles"] == 3


# ------------------------------------------------------------ SAH quality
def _median_tree(v, f, order):
    """A deliberately bad BVH: balanced median splits over a random triangle order."""
    tri = v[f[order]]
    tlo, thi = tri.min(1), tri.max(1)
    lo, hi, first, count = [], [], [], []

    def rec(s, e):
        node = len(lo)
        lo.append(tlo[s:e].min(0))
        hi.append(thi[s:e].max(0))
        first.append(s)
        count.append(e - s)
        if e - s > 2:
            m = (s + e) // 2
            count[node] = 0
            rec(s, m)
            first[node] = len(lo)
            rec(m, e)

    rec(0, len(order))
    return Bvh(
        np.array(lo, np.float32), np.array(hi, np.float32), np.array(first, np.int32),
        np.array(count, np.int32), order.astype(np.int32), v, f, BuildConfig(),
    )


def test_sah_beats_random_median_tree():
    v, f = icosphere(3)
    order = np.random.default_rng(0).permutation(len(f))
    bad = _median_tree(v, f, order)
    bad.validate()  # a valid tree, just a bad one
    good = build_bvh(v, f)
    assert good.sah_cost() < 0.5 * bad.sah_cost()


def changed(b: Bvh, **fields) -> Bvh:
    """A new tree with ``b``'s per-node and mesh arrays, some of them replaced (a tree itself cannot change)."""
    names = ("node_lo", "node_hi", "node_first", "node_count", "prim_idx", "vertices", "faces", "config")
    return Bvh(**{name: fields.get(name, getattr(b, name)) for name in names})


def test_validate_detects_corruption():
    v, f = icosphere(2)
    bvh = build_bvh(v, f)
    bvh.validate()

    def corrupt(name, fn, match):
        b = build_bvh(v, f)
        arr = getattr(b, name).copy()  # the tree's own arrays are read-only
        fn(b, arr)
        with pytest.raises(BvhError, match=match):
            changed(b, **{name: arr}).validate()

    def shrink_leaf_box(b, node_hi):
        leaf = np.flatnonzero(b.node_count > 0)[0]
        node_hi[leaf] = b.node_lo[leaf]

    def duplicate_prim(b, prim_idx):
        prim_idx[1] = prim_idx[0]

    def bad_child(b, node_first):
        i = np.flatnonzero(b.node_count == 0)[0]
        node_first[i] = i + 1

    corrupt("node_hi", shrink_leaf_box, "box")
    corrupt("prim_idx", duplicate_prim, "leaf slot|two leaves")
    corrupt("node_first", bad_child, "right child")


def test_validate_raises_under_python_O():
    """Not an assert: ``python -O`` still refuses a corrupted tree."""
    import subprocess
    import sys

    code = (
        "import numpy as np, wtrace\n"
        "from wtrace.accel.bvh import BvhError\n"
        "from wtrace.scene import icosphere\n"
        "v, f = icosphere(2)\n"
        "b = wtrace.build_bvh(v, f)\n"
        "first = b.node_first.copy(); first[0] = 1\n"
        "b = wtrace.Bvh(b.node_lo, b.node_hi, first, b.node_count, b.prim_idx, b.vertices, b.faces, b.config)\n"
        "try:\n    b.validate()\nexcept BvhError as e:\n    print('refused:', e)\n"
    )
    res = subprocess.run([sys.executable, "-O", "-c", code], capture_output=True, text=True, timeout=120)
    assert "refused: invalid BVH: right child index out of range" in res.stdout, res.stdout + res.stderr


def test_arrays_are_read_only_copies():
    v, f = soup(20)
    bvh = build_bvh(v, f)
    for name in ("vertices", "faces", "node_lo", "node_hi", "node_first", "node_count", "prim_idx"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(bvh, name)[0] = 0
    assert v.flags.writeable and bvh.vertices is not v  # the caller's array is neither frozen nor shared


def test_repr_summarises():
    v, f = soup(20)
    r = repr(build_bvh(v, f, leaf_size=2))
    assert r.startswith("Bvh(triangles=20, indexed=20, nodes=") and "leaf_size=2" in r and "array" not in r


def test_stack_size_is_the_shared_limit():
    import wtrace.accel.bvh
    import wtrace.base.limits

    assert wtrace.accel.bvh.STACK_SIZE is wtrace.base.limits.STACK_SIZE


# --------------------------------------------------------------- bad input
def _tri():
    return np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]])


def test_empty_faces():
    v, _ = _tri()
    with pytest.raises(ValueError, match="faces"):
        build_bvh(v, np.zeros((0, 3), np.int32))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_vertices(bad):
    v, f = _tri()
    v[1, 2] = bad
    with pytest.raises(ValueError, match="vertices"):
        build_bvh(v, f)


def test_non_finite_unreferenced_vertex_takes_no_part():
    """A vertex no face uses can never be hit: it is not checked and the tree is the same (issue 20)."""
    v, f = _tri()
    plain = build_bvh(v, f)
    padded = build_bvh(np.concatenate([v, [[np.nan, 0, 0]]]).astype(np.float32), f)
    for name in ("node_lo", "node_hi", "node_first", "node_count", "prim_idx"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(padded, name))


@pytest.mark.parametrize("faces", [[[0, 1, 3]], [[0, 1, -1]], [[0, 1, 2], [0, 1, 100]]])
def test_faces_out_of_range(faces):
    v, _ = _tri()
    with pytest.raises(ValueError, match="faces"):
        build_bvh(v, np.array(faces))


@pytest.mark.parametrize(
    "vertices, faces, arg",
    [
        (np.zeros((3, 2), np.float32), np.array([[0, 1, 2]]), "vertices"),
        (np.zeros(9, np.float32), np.array([[0, 1, 2]]), "vertices"),
        (np.zeros((3, 3, 1), np.float32), np.array([[0, 1, 2]]), "vertices"),
        (np.eye(3, dtype=np.float32), np.array([0, 1, 2]), "faces"),
        (np.eye(3, dtype=np.float32), np.array([[0, 1, 2, 0]]), "faces"),
        (np.eye(3, dtype=np.float32), np.array([[0.0, 1.0, 2.0]]), "faces"),
    ],
)
def test_bad_shapes(vertices, faces, arg):
    with pytest.raises(ValueError, match=arg):
        build_bvh(vertices, faces)


def test_input_dtypes_converted():
    v, f = soup(50)
    a = build_bvh(v.astype(np.float64), f.astype(np.int64))
    b = build_bvh(v, f)
    assert a.vertices.dtype == np.float32 and a.faces.dtype == np.int32
    np.testing.assert_array_equal(a.prim_idx, b.prim_idx)
    np.testing.assert_array_equal(a.node_lo, b.node_lo)


def test_build_is_deterministic():
    v, f = icosphere(3)
    a, b = build_bvh(v, f), build_bvh(v, f)
    for k in ("node_lo", "node_hi", "node_first", "node_count", "prim_idx"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_exports():
    assert wtrace.build_bvh is build_bvh and wtrace.Bvh is Bvh


@pytest.mark.parametrize("name", ["bunny", "sponza"])
def test_parallel_build_gives_the_same_tree(ply_meshes, name, monkeypatch):
    """Splitting the root and building both subtrees on two threads changes nothing."""
    import wtrace.accel.bvh

    v, f = ply_meshes[name]
    monkeypatch.setattr(wtrace.accel.bvh, "PARALLEL_BUILD_MIN", 1000)
    one = build_bvh(v, f, threads=1)
    two = build_bvh(v, f, threads=2)
    two.validate()
    for field in ("node_lo", "node_hi", "node_first", "node_count", "prim_idx"):
        np.testing.assert_array_equal(getattr(one, field), getattr(two, field), err_msg=field)


def test_parallel_build_of_a_tiny_mesh(monkeypatch):
    """A mesh whose root is a leaf takes the parallel path without pending subtrees."""
    import wtrace.accel.bvh

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2]], np.int32)
    monkeypatch.setattr(wtrace.accel.bvh, "PARALLEL_BUILD_MIN", 1)
    b = build_bvh(v, f, threads=2)
    b.validate()
    assert b.node_count_total == 1 and b.node_count[0] == 1


def test_float64_vertices_overflowing_float32_rejected():
    v, f = _tri()
    big = v.astype(np.float64)
    big[1, 0] = 1e39  # finite in float64, inf in float32: the triangle would vanish
    with pytest.raises(ValueError, match="vertices overflow float32"):
        build_bvh(big, f)


@pytest.mark.parametrize("dtype", [np.complex128, bool, object])
def test_non_real_vertices_rejected(dtype):
    v, f = _tri()
    with pytest.raises(ValueError, match="vertices must be real numbers"):
        build_bvh(v.astype(dtype), f)


@pytest.mark.parametrize("faces", [np.array([[True, False, True]]), np.array([["0", "1", "2"]])])
def test_non_integer_faces_rejected(faces):
    v, _ = _tri()
    with pytest.raises(ValueError, match="faces must be integers"):
        build_bvh(v, faces)


@pytest.mark.parametrize(
    "kwargs,arg",
    [({"leaf_size": True}, "leaf_size"), ({"leaf_size": 2.0}, "leaf_size"), ({"bins": True}, "bins"),
     ({"bins": 8.5}, "bins")],
)  # fmt: skip
def test_bool_and_float_build_parameters_rejected(kwargs, arg):
    v, f = _tri()
    with pytest.raises(ValueError, match=arg):
        build_bvh(v, f, **kwargs)


@pytest.mark.parametrize("cost", [True, 0.0, -1.0, float("nan"), float("inf"), "1"])
def test_bad_sah_costs_rejected(cost):
    with pytest.raises(ValueError, match="traversal_cost"):
        BuildConfig(traversal_cost=cost)


def test_numpy_integer_parameters_accepted():
    v, f = soup(30)
    a = build_bvh(v, f, leaf_size=np.int64(2), bins=np.int32(8))
    assert a.config.leaf_size == 2 and type(a.config.leaf_size) is int
    np.testing.assert_array_equal(a.prim_idx, build_bvh(v, f, leaf_size=2, bins=8).prim_idx)


def test_config_must_be_a_build_config():
    v, f = _tri()
    with pytest.raises(TypeError, match="config"):
        build_bvh(v, f, config={"leaf_size": 2})


def test_build_depth_cap_is_derived_from_the_stack():
    from wtrace.kernels.build import MAX_BUILD_DEPTH
    from wtrace.base.limits import STACK_SIZE

    assert int(MAX_BUILD_DEPTH) == STACK_SIZE - 4 < STACK_SIZE
