"""Tests for wtrace.study.coherence: the coherence engine (coherence_map; its files via wtrace.output.io.write_coherence).

Checked against wtrace.trace (same rays, no strands) and Embree (tests/oracles.py
tie rule), and against an independent numpy recomputation of ``same``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wtrace
from wtrace.study.coherence import CoherenceResult, coherence_map
from wtrace.output.io import write_coherence as save_maps
from wtrace.accel.device import scene_bvh
from wtrace.geometry.orders import ORDERS, pixel_order
from wtrace.scene import load_scene

from oracles import SCENE_NAMES, Embree, assert_hits_match


@functools.lru_cache(maxsize=None)
def scene(name: str):
    return load_scene(name)


@functools.lru_cache(maxsize=None)
def embree(name: str) -> Embree:
    sc = scene(name)
    return Embree(sc.vertices, sc.faces)


@functools.lru_cache(maxsize=None)
def opts(seed: bool, pet: bool) -> str:
    return ",".join(n for n, on in (("seed", seed), ("pet", pet)) if on) or "none"


def cmap(name: str, size: int, order: str = "hilbert", strand=None, seed=True, pet=True, threads=1):
    return coherence_map(scene(name), size, size, order, strand, threads=threads, optimizations=opts(seed, pet))


def expected_same(tri: np.ndarray, order_xy: np.ndarray, strand: int) -> np.ndarray:
    """Independent recomputation of ``same`` (H, W) from the triangle map and the order."""
    seq = tri[order_xy[:, 1], order_xy[:, 0]]
    k = np.arange(len(seq))
    s = np.zeros(len(seq), bool)
    s[1:] = seq[1:] == seq[:-1]
    s &= k % strand != 0
    out = np.zeros(tri.shape, bool)
    out[order_xy[:, 1], order_xy[:, 0]] = s
    return out


def assert_result_consistent(r: CoherenceResult) -> None:
    h, w = r.height, r.width
    for a in (r.same, r.triangle, r.nodes, r.leaves, r.tests):
        assert a.shape == (h, w)
    assert r.same.dtype == bool and r.triangle.dtype == np.int32
    assert r.pixels == w * h
    assert r.count == int(r.same.sum())
    assert r.hit_count == int((r.same & (r.triangle >= 0)).sum())
    assert r.hit_count <= r.count
    assert r.fraction == pytest.approx(r.count / r.pixels)
    assert r.hit_fraction == pytest.approx(r.hit_count / r.pixels)
    np.testing.assert_array_equal(r.steps, r.nodes + r.leaves + r.tests)
    np.testing.assert_array_equal(r.order_xy, pixel_order(r.order, w, h))
    # Every pixel visited once: each hit costs at least a leaf, each ray at least one root test.
    assert (r.tests[r.triangle >= 0] >= 1).all()
    assert r.triangle.min() >= -1 and r.triangle.max() < scene(r.scene).triangle_count


# --------------------------------------------------------------------------- #
# Triangle ids: wtrace.trace and Embree
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("name,size", [(n, 64) for n in SCENE_NAMES] + [("bunny", 256)])
def test_triangles_match_trace_and_embree(name: str, size: int) -> None:
    sc = scene(name)
    r = cmap(name, size)
    assert_result_consistent(r)
    o, d = sc.camera.rays(size, size)
    hits = wtrace.trace(scene_bvh(sc), o, d)
    ids = r.triangle.reshape(-1)
    np.testing.assert_array_equal(ids, hits.triangle, err_msg=f"{name}: coherence_map vs trace")
    assert (ids >= 0).any() and (ids >= 0).sum() > 0.05 * ids.size, f"{name}: camera sees too little"
    et, eid, _, _ = embree(name).closest(o, d)
    stats = assert_hits_match(
        hits.t, ids, et, eid, sc.vertices, sc.faces, o, d, tie_rtol=1e-6, what=f"{name} {size}x{size}"
    )
    assert stats["hits"] == int((ids >= 0).sum())


# --------------------------------------------------------------------------- #
# ``same`` and the counters
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("order", ORDERS)
def test_same_matches_numpy_recomputation(order: str) -> None:
    r = cmap("sponza", 64, order)
    assert_result_consistent(r)
    assert r.strand == 64 * 64
    np.testing.assert_array_equal(r.same, expected_same(r.triangle, r.order_xy, r.strand))
    # The first pixel of the order is never coherent; misses after misses are.
    x0, y0 = r.order_xy[0]
    assert not r.same[y0, x0]


def test_miss_after_miss_counts() -> None:
    # bunny at 64x64 has plenty of background; coherent misses make count > hit_count.
    r = cmap("bunny", 64, "scanline")
    miss = r.triangle < 0
    assert miss.any()
    seq = r.triangle[r.order_xy[:, 1], r.order_xy[:, 0]]
    miss_pairs = int(((seq[1:] == -1) & (seq[:-1] == -1)).sum())
    assert miss_pairs > 0
    assert r.count - r.hit_count == miss_pairs
    assert r.hit_count == int(((seq[1:] == seq[:-1]) & (seq[1:] >= 0)).sum())


def test_orders_change_only_same() -> None:
    base = cmap("office", 64, "scanline")
    counts = {}
    for order in ORDERS:
        r = cmap("office", 64, order)
        np.testing.assert_array_equal(r.triangle, base.triangle, err_msg=order)
        np.testing.assert_array_equal(r.same, expected_same(r.triangle, r.order_xy, r.strand), err_msg=order)
        assert r.order == order
        counts[order] = r.count
    # Not every order gives the same count (otherwise the order would not matter).
    assert len(set(counts.values())) > 1, counts


@pytest.mark.parametrize("strand", [1, 2, 7, 64, 100, 1000, 4095, 4096, 10_000])
def test_strand_changes_count_only_at_strand_starts(strand: int) -> None:
    whole = cmap("sibenik", 64, "hilbert")
    r = cmap("sibenik", 64, "hilbert", strand)
    n = 64 * 64
    assert r.strand == min(strand, n)
    np.testing.assert_array_equal(r.triangle, whole.triangle)
    seq_whole = whole.same[whole.order_xy[:, 1], whole.order_xy[:, 0]]
    k = np.arange(n)
    starts = (k > 0) & (k % strand == 0)
    assert r.count == whole.count - int(seq_whole[starts].sum())
    np.testing.assert_array_equal(r.same, expected_same(r.triangle, r.order_xy, r.strand))
    if strand == 1:
        assert r.count == 0 and r.hit_count == 0
    if strand >= n:
        np.testing.assert_array_equal(r.same, whole.same)


def test_default_strand_is_whole_image() -> None:
    r = coherence_map(scene("bunny"), 40, 24, "morton")
    assert r.strand == 40 * 24 and r.width == 40 and r.height == 24
    assert r.same.shape == (24, 40)
    np.testing.assert_array_equal(r.same, expected_same(r.triangle, r.order_xy, r.strand))


@pytest.mark.parametrize("name", ["conference", "sibenik", "office"])
def test_seed_and_pet_change_only_counters(name: str) -> None:
    ref = cmap(name, 64, "hilbert", 97, seed=False, pet=False)
    for seed in (False, True):
        for pet in (False, True):
            r = cmap(name, 64, "hilbert", 97, seed=seed, pet=pet)
            np.testing.assert_array_equal(r.triangle, ref.triangle, err_msg=f"seed={seed} pet={pet}")
            np.testing.assert_array_equal(r.same, ref.same, err_msg=f"seed={seed} pet={pet}")
    # PET only culls: without a seed it never visits more than the naive walk, and saves work overall.
    p = cmap(name, 64, "hilbert", 97, seed=False, pet=True)
    assert (p.steps <= ref.steps).all()
    assert p.steps.sum() < ref.steps.sum()
    # A seed costs at most one extra triangle test per ray (whether it pays off depends on coherence).
    ps = cmap(name, 64, "hilbert", 97, seed=True, pet=True)
    assert (ps.steps <= p.steps + 1).all()


@pytest.mark.parametrize("order,strand", [("hilbert", 37), ("scanline", 1), ("tiled", 512)])
def test_threads_bit_identical(order: str, strand: int) -> None:
    one = cmap("sponza", 64, order, strand, threads=1)
    two = cmap("sponza", 64, order, strand, threads=2)
    for field in ("same", "triangle", "nodes", "leaves", "tests"):
        a, b = getattr(one, field), getattr(two, field)
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b, err_msg=field)
    # threads=None (all cores) too.
    allc = coherence_map(scene("sponza"), 64, 64, order, strand, threads=None)
    np.testing.assert_array_equal(allc.tests, one.tests)
    np.testing.assert_array_equal(allc.same, one.same)


@pytest.mark.parametrize("strand,chunk", [(None, None), (None, 700), (900, 400), (5000, None)])
def test_threads_used_without_enough_strands(monkeypatch, strand, chunk) -> None:
    """Fewer strands than threads (the default single strand included): a chunk of rays with one
    strand is cut into one run per thread, and every output and counter equals the one-thread trace's."""
    import warp as wp

    from wtrace.kernels.coherence import coherence_chunk_kernel

    launch, runs = wp.launch, []

    def spy(kernel, *a, **k):
        if kernel is coherence_chunk_kernel and k["inputs"][1].shape[0] > 1:  # not a piece's one-ray lead-in
            runs.append(k["inputs"][1].shape[0])
        return launch(kernel, *a, **k)

    monkeypatch.setattr(wp, "launch", spy)
    one = coherence_map(scene("sponza"), 64, 48, "hilbert", strand, threads=1, chunk=chunk)
    single, runs[:] = list(runs), []
    two = coherence_map(scene("sponza"), 64, 48, "hilbert", strand, threads=2, chunk=chunk)
    assert len(runs) == 2 * len(single) and two.strand == one.strand  # two launches a chunk: two strand slices or pieces
    for field in ("same", "triangle", "nodes", "leaves", "tests", "t"):
        np.testing.assert_array_equal(getattr(two, field), getattr(one, field), err_msg=field)


@pytest.mark.parametrize("switches,recorded", [(None, "pet+seed"), ("pet", "pet"), ("seed", "seed"), ("none", "none"),
                                               ("all", "pet+seed")])
def test_npz_records_the_switches_traced_with(tmp_path, switches, recorded) -> None:
    """The result and its ``.npz`` name the pet/seed switches the map was traced with (the others do not apply)."""
    kw = {} if switches is None else {"optimizations": switches}
    r = coherence_map(scene("bunny"), 8, 8, **kw)
    assert r.switches == recorded
    with np.load(save_maps(r, tmp_path, png=False)[0]) as z:
        assert str(z["optimizations"]) == recorded


def test_custom_camera_and_path_argument() -> None:
    sc = scene("bunny")
    cam = wtrace.Camera(eye=(0.0, 0.1, -0.6), target=(0.0, 0.1, 0.0))
    r = coherence_map(sc, 32, 32, camera=cam)
    o, d = cam.rays(32, 32)
    np.testing.assert_array_equal(r.triangle.reshape(-1), wtrace.trace(scene_bvh(sc), o, d).triangle)
    assert not np.array_equal(r.triangle, cmap("bunny", 32).triangle)
    # A scene name or a descriptor path work like the loaded scene.
    by_name = coherence_map("bunny", 32, 32)
    by_path = coherence_map(sc.path, 32, 32)
    np.testing.assert_array_equal(by_name.triangle, cmap("bunny", 32).triangle)
    np.testing.assert_array_equal(by_path.same, cmap("bunny", 32).same)


def test_non_square_and_tiny_images() -> None:
    sc = scene("office")
    for w, h in [(1, 1), (1, 17), (23, 5)]:
        r = coherence_map(sc, w, h, "hilbert")
        assert r.same.shape == (h, w)
        o, d = sc.camera.rays(w, h)
        np.testing.assert_array_equal(r.triangle.reshape(-1), wtrace.trace(scene_bvh(sc), o, d).triangle)
        np.testing.assert_array_equal(r.same, expected_same(r.triangle, r.order_xy, r.strand))
    assert coherence_map(sc, 1, 1).count == 0


# --------------------------------------------------------------------------- #
# Bad input
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("w,h", [(0, 8), (8, 0), (-1, 8), (16385, 1), (1, 16385)])
def test_bad_size(w: int, h: int) -> None:
    with pytest.raises(ValueError):
        coherence_map(scene("bunny"), w, h)


def test_unknown_order_lists_valid_names() -> None:
    with pytest.raises(ValueError) as e:
        coherence_map(scene("bunny"), 8, 8, "zigzag")
    msg = str(e.value)
    assert "zigzag" in msg
    for name in ORDERS:
        assert name in msg


@pytest.mark.parametrize("strand", [0, -1, -100, 2.5, True])
def test_bad_strand(strand) -> None:
    with pytest.raises(ValueError, match="strand"):
        coherence_map(scene("bunny"), 8, 8, strand=strand)


@pytest.mark.parametrize("threads", [0, -1])
def test_bad_threads(threads) -> None:
    with pytest.raises(ValueError, match="threads"):
        coherence_map(scene("bunny"), 8, 8, threads=threads)


# --------------------------------------------------------------------------- #
# save_maps
# --------------------------------------------------------------------------- #
def test_save_maps_npz_and_png(tmp_path) -> None:
    import wtrace.output.gl as gl

    r = cmap("bunny", 32, "hilbert")
    out = tmp_path / "maps" / "sub"
    written = save_maps(r, out)
    npz = out / "bunny_hilbert.npz"
    assert npz in written and npz.is_file()
    with np.load(npz) as z:
        for field in ("same", "triangle", "nodes", "leaves", "tests", "order_xy"):
            np.testing.assert_array_equal(z[field], getattr(r, field), err_msg=field)
    png = out / "bunny_hilbert.png"
    if gl.rendering_available():
        assert png in written and png.is_file()
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # png=False: only the arrays.
    only = save_maps(r, tmp_path / "npz_only", png=False)
    assert [p.name for p in only] == ["bunny_hilbert.npz"]
    assert not (tmp_path / "npz_only" / "bunny_hilbert.png").exists()


# --------------------------------------------------------------------------- #
# Ties on a shared edge (a real bug with seed + PET)
# --------------------------------------------------------------------------- #
def _quad_scene():
    from wtrace.scene import Light, Material, Scene

    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)  # shared diagonal y = x
    cam = wtrace.Camera(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), fov=15.0)
    return Scene(
        "quad", v, f, cam, [Light(np.float32([0, 0, 5]), np.float32([1, 1, 1]))],
        [Material("m", "diffuse", np.float32([0.8, 0.8, 0.8]))], np.zeros(2, np.int32), 2,
    )  # fmt: skip


@pytest.mark.parametrize("seed,pet", [(False, False), (False, True), (True, False)])
def test_shared_edge_ties_follow_trace(seed: bool, pet: bool) -> None:
    sc = _quad_scene()
    o, d = sc.camera.rays(12, 12)
    ref = wtrace.trace(scene_bvh(sc), o, d).triangle.reshape(12, 12)
    r = coherence_map(sc, 12, 12, "scanline", optimizations=opts(seed, pet))
    np.testing.assert_array_equal(r.triangle, ref)


def test_shared_edge_ties_seed_and_pet() -> None:
    sc = _quad_scene()
    o, d = sc.camera.rays(12, 12)
    ref = wtrace.trace(scene_bvh(sc), o, d).triangle.reshape(12, 12)
    r = coherence_map(sc, 12, 12, "scanline", optimizations="pet,seed")
    np.testing.assert_array_equal(r.triangle, ref)
