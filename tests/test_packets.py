"""Tile packets (``trace_camera``, ``trace_shadows``) against single-ray ``trace()`` and Embree.

Packets change how the rays are walked, never what they hit: every id, t, u
and v must equal ``trace()``'s bit for bit, whatever the tile size, image
size, thread count or occlusion cache.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wtrace
from wtrace.accel.bvh import Bvh, BuildConfig
from wtrace.geometry.camera import Camera
from wtrace.accel.device import scene_bvh
from wtrace.tracing.packets import SHADOW_TMAX, TILE_SIZES, trace_camera, trace_shadows

from oracles import SCENE_NAMES, Embree


@functools.lru_cache(maxsize=None)
def scene(name: str):
    return wtrace.load_scene(name)


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, np.float32).view(np.uint32)


def assert_same_closest(p: wtrace.Hits, r: wtrace.Hits, what: str) -> None:
    np.testing.assert_array_equal(p.triangle, r.triangle, err_msg=f"{what}: ids differ")
    np.testing.assert_array_equal(bits(p.t), bits(r.t), err_msg=f"{what}: t differs")
    hit = r.triangle >= 0
    np.testing.assert_array_equal(bits(p.u)[hit], bits(r.u)[hit], err_msg=f"{what}: u differs")
    np.testing.assert_array_equal(bits(p.v)[hit], bits(r.v)[hit], err_msg=f"{what}: v differs")


# --------------------------------------------------------------------------- #
# Camera packets
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("name", SCENE_NAMES)
@pytest.mark.parametrize("tile", TILE_SIZES)
def test_trace_camera_equals_trace_on_every_scene(name: str, tile: int) -> None:
    sc = scene(name)
    bvh = scene_bvh(sc)
    for w, h in ((513, 257), (7, 13), (1, 1)):
        ref = wtrace.trace(bvh, *sc.camera.rays(w, h), optimizations="pet")  # one ray at a time, binary tree
        got = trace_camera(bvh, sc.camera, w, h, tile=tile)
        assert_same_closest(got, ref, f"{name} {w}x{h} tile {tile}")
        assert_same_closest(trace_camera(bvh, sc.camera, w, h, tile=tile, counters=False), ref,
                            f"{name} {w}x{h} tile {tile}, no counters")
        if w * h > 1000:
            assert ref.hit.mean() > 0.05  # the frame is not empty
            # 8x8 packets share work: fewer steps per ray than one ray at a time, except
            # on the bunny, where nearly every hitting pixel has a triangle of its own
            # (16x16 tiles spend more per ray than they share).
            if name != "bunny" and tile == 8:
                assert got.steps.mean() < ref.steps.mean(), (name, tile)


def test_trace_camera_agrees_with_embree() -> None:
    sc = scene("sibenik")
    o, d = sc.camera.rays(96, 64)
    got = trace_camera(scene_bvh(sc), sc.camera, 96, 64)
    t, ids, _, _ = Embree(sc.vertices, sc.faces).closest(o, d)
    np.testing.assert_array_equal(got.triangle >= 0, ids >= 0)
    same = got.triangle == ids
    assert same.mean() > 0.995  # the rest: ties between coincident or edge-sharing triangles
    np.testing.assert_allclose(got.t[~same & (ids >= 0)], t[~same & (ids >= 0)], rtol=1e-4)


@pytest.mark.parametrize("threads", [2, 3])
def test_trace_camera_threads_change_nothing(threads: int) -> None:
    sc = scene("conference")
    bvh = scene_bvh(sc)
    one = trace_camera(bvh, sc.camera, 200, 150, threads=1)
    many = trace_camera(bvh, sc.camera, 200, 150, threads=threads)
    for f in ("t", "triangle", "u", "v", "nodes", "leaves", "tests"):
        np.testing.assert_array_equal(getattr(one, f), getattr(many, f), err_msg=f)


def test_camera_inside_geometry_and_looking_at_nothing() -> None:
    sc = scene("bunny")
    bvh = scene_bvh(sc)
    lo, hi = sc.bounds
    centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
    inside = Camera(eye=tuple(centre), target=tuple(centre + [0.0, 0.0, 1.0]), fov=90.0)
    away = Camera(eye=tuple(centre + [0.0, 0.0, 100.0 * float(np.ptp([lo, hi]))]),
                  target=tuple(centre + [0.0, 0.0, 200.0 * float(np.ptp([lo, hi]))]))
    for cam, expect_hits in ((inside, True), (away, False)):
        ref = wtrace.trace(bvh, *cam.rays(33, 17))
        got = trace_camera(bvh, cam, 33, 17, tile=4)
        assert_same_closest(got, ref, "inside" if expect_hits else "away")
        assert ref.hit.any() == expect_hits


def test_counters_are_the_work_per_ray() -> None:
    sc = scene("sponza")
    got = trace_camera(scene_bvh(sc), sc.camera, 64, 64, tile=8)
    # Every ray that hits was tested against its triangle and its leaf.
    assert (got.tests[got.hit] >= 1).all() and (got.leaves[got.hit] >= 1).all()
    assert (got.nodes >= 0).all() and got.nodes.sum() > 0


# --------------------------------------------------------------------------- #
# Shadow packets
# --------------------------------------------------------------------------- #
def surface_points(name: str, w: int, h: int) -> np.ndarray:
    """Primary hit points of the scene's camera, lifted off the surface toward the eye; NaN on a miss."""
    sc = scene(name)
    o, d = sc.camera.rays(w, h)
    hits = wtrace.trace(scene_bvh(sc), o, d)
    t = np.where(hits.hit, hits.t * (1.0 - 1e-4), np.nan)
    return (o + d * t[:, None]).astype(np.float32)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_trace_shadows_equals_any_hit_trace_and_embree(name: str) -> None:
    sc = scene(name)
    bvh = scene_bvh(sc)
    w, h = 97, 61
    pts = surface_points(name, w, h)
    valid = ~np.isnan(pts).any(axis=1)
    emb = Embree(sc.vertices, sc.faces)
    for light in sc.lights:
        lp = np.asarray(light.position, np.float32)
        dirs = lp[None, :] - pts
        ref = wtrace.trace(bvh, pts, dirs, SHADOW_TMAX, any_hit=True)
        assert 0.0 < ref.hit[valid].mean() < 1.0 or name == "bunny"
        e = emb.occluded(pts[valid], dirs[valid], SHADOW_TMAX)
        np.testing.assert_array_equal(ref.hit[valid], e, err_msg=f"{name}: trace() vs Embree")
        for tile in TILE_SIZES:
            for occ in (False, True):
                s = trace_shadows(bvh, pts, lp, w, h, tile=tile, occ=occ)
                np.testing.assert_array_equal(s.blocked, ref.hit, err_msg=f"{name} tile {tile} occ {occ}")
                assert not s.blocked[~valid].any()
                assert (s.triangle >= 0).tolist() == s.blocked.tolist()
                if not occ:
                    assert not s.cached.any()
                assert (s.cached <= s.blocked).all()


def test_occ_answers_blocked_rays_and_threads_change_nothing() -> None:
    sc = scene("conference")
    bvh = scene_bvh(sc)
    pts = surface_points("conference", 160, 120)
    lp = sc.lights[0].position
    off = trace_shadows(bvh, pts, lp, 160, 120, occ=False)
    on = trace_shadows(bvh, pts, lp, 160, 120, occ=True)
    on2 = trace_shadows(bvh, pts, lp, 160, 120, occ=True, threads=2)
    np.testing.assert_array_equal(on.blocked, off.blocked)
    assert on.cached.sum() > 0.05 * on.blocked.sum()
    for f in ("blocked", "triangle", "cached", "nodes", "leaves", "tests", "tile_visits", "tile_active"):
        np.testing.assert_array_equal(getattr(on, f), getattr(on2, f), err_msg=f)


def test_blocker_is_a_real_blocker() -> None:
    """The reported triangle itself blocks the ray (checked in float64 by the brute-force oracle)."""
    from oracles import brute_force_occluded

    sc = scene("office")
    pts = surface_points("office", 40, 30)
    lp = np.asarray(sc.lights[0].position, np.float32)
    s = trace_shadows(scene_bvh(sc), pts, lp, 40, 30)
    idx = np.flatnonzero(s.blocked)
    tri = s.triangle[idx]
    ok = brute_force_occluded(sc.vertices, sc.faces[tri], pts[idx], lp[None] - pts[idx], 0.0, 1.0)
    assert ok.mean() > 0.99


def test_nan_points_and_points_on_the_light() -> None:
    sc = scene("sponza")
    bvh = scene_bvh(sc)
    pts = surface_points("sponza", 16, 16)
    lp = np.asarray(sc.lights[0].position, np.float32)
    pts[::3] = np.nan
    pts[1::7] = lp  # zero-length shadow ray: nothing in between
    dirs = lp[None] - pts
    ref = wtrace.trace(bvh, pts, dirs, SHADOW_TMAX, any_hit=True)
    s = trace_shadows(bvh, pts, lp, 16, 16, tile=4)
    np.testing.assert_array_equal(s.blocked, ref.hit)
    assert not s.blocked[::3].any() and not s.blocked[1::7].any()


# --------------------------------------------------------------------------- #
# Bad input
# --------------------------------------------------------------------------- #
def deep_bvh(levels: int) -> Bvh:
    """A hand-made caterpillar tree ``levels`` deep: triangle k lies in z = 0 at x in [k, k + 0.9]."""
    n_tri = levels + 1
    v = np.concatenate([np.array([[i, 0, 0], [i + 0.9, 0, 0], [i, 0.9, 0]], np.float32) for i in range(n_tri)])
    f = np.arange(3 * n_tri, dtype=np.int32).reshape(-1, 3)
    n_nodes = 2 * levels + 1
    first = np.zeros(n_nodes, np.int32)
    count = np.zeros(n_nodes, np.int32)
    lo = np.zeros((n_nodes, 3), np.float32)
    hi = np.ones((n_nodes, 3), np.float32)
    hi[:, 0] = n_tri
    # Interior k at index 2k: left child 2k + 1 is a leaf, right child 2k + 2 the next interior.
    for k in range(levels):
        first[2 * k] = 2 * k + 2
        first[2 * k + 1], count[2 * k + 1] = k, 1
    first[-1], count[-1] = levels, 1
    return Bvh(lo, hi, first, count, np.arange(n_tri, dtype=np.int32), v, f, BuildConfig())


def test_bad_input_is_refused_clearly() -> None:
    sc = scene("bunny")
    bvh = scene_bvh(sc)
    pts = surface_points("bunny", 8, 8)
    for tile in (0, 3, 32, 8.0, True, "8"):
        with pytest.raises(ValueError, match="tile"):
            trace_camera(bvh, sc.camera, 8, 8, tile=tile)
        with pytest.raises(ValueError, match="tile"):
            trace_shadows(bvh, pts, (0, 0, 0), 8, 8, tile=tile)
    with pytest.raises(ValueError, match="points"):
        trace_shadows(bvh, pts[:-1], (0, 0, 0), 8, 8)
    with pytest.raises(ValueError, match="points"):
        trace_shadows(bvh, pts.reshape(8, 8, 3), (0, 0, 0), 8, 8)
    for light in ((0, 0, np.nan), (0, 0, np.inf), (1, 2), "x"):
        with pytest.raises(ValueError, match="light"):
            trace_shadows(bvh, pts, light, 8, 8)
    for w, h in ((0, 8), (8, -1), (16385, 1)):
        with pytest.raises(ValueError):
            trace_camera(bvh, sc.camera, w, h)
    with pytest.raises(TypeError, match="camera"):
        trace_camera(bvh, None, 8, 8)
    with pytest.raises(TypeError, match="bvh"):
        trace_camera("bunny", sc.camera, 8, 8)
    deep = deep_bvh(70)
    for call in (lambda: trace_camera(deep, sc.camera, 4, 4),
                 lambda: trace_shadows(deep, pts[:16], (0, 0, 0), 4, 4),
                 lambda: wtrace.trace(deep, pts[:1], pts[:1])):
        with pytest.raises(ValueError, match="stack"):
            call()
    shallow = deep_bvh(20)  # the same hand-made layout, shallow enough: traced correctly
    o = np.array([[k + 0.0, 0.2, -1.0] for k in range(21)], np.float32)
    d = np.tile(np.array([[0, 0, 1]], np.float32), (21, 1))
    np.testing.assert_array_equal(wtrace.trace(shallow, o, d).triangle, np.arange(21))


# --------------------------------------------------------------------------- #
# Counters against their definition, on hand-made two-triangle scenes
# --------------------------------------------------------------------------- #
def two_leaf_bvh(a: np.ndarray, b: np.ndarray) -> Bvh:
    """A root and two one-triangle leaves."""
    v = np.concatenate([a, b]).astype(np.float32)
    bvh = wtrace.build_bvh(v, np.array([[0, 1, 2], [3, 4, 5]], np.int32), leaf_size=1)
    assert bvh.node_count_total == 3 and bvh.node_count[0] == 0
    return bvh


def test_camera_counters_equal_hand_counted_work() -> None:
    """Two rays in one tile, A in front on the left (ray 0's), B behind on the right (ray 1's).

    Root: ray 0 (the first active ray) enters it: nodes = 1 for ray 0, none for ray 1.
    Leaf A (popped first, nearer along the tile's direction): ray 0's leaf test enters;
    the leaf's ray mask tests ray 1 too (it misses); A is tested by ray 0 only.
    Leaf B: ray 0's test is culled by its hit on A; the hull (ray 1 has no hit yet) does
    not cull, so the search tests ray 1, which enters; B is tested by ray 1 only.
    """
    tri_a = np.array([[-3, -1, 0], [-0.5, -1, 0], [-1.75, 2, 0]])
    tri_b = np.array([[0.5, -1, -1], [4, -1, -1], [2.25, 2, -1]])
    bvh = two_leaf_bvh(tri_a, tri_b)
    cam = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov=60.0)
    ref = wtrace.trace(bvh, *cam.rays(2, 1))
    np.testing.assert_array_equal(ref.triangle, [0, 1])
    for tile in TILE_SIZES:
        got = trace_camera(bvh, cam, 2, 1, tile=tile)
        assert_same_closest(got, ref, f"tile {tile}")
        np.testing.assert_array_equal(got.nodes, [1, 0], err_msg=f"tile {tile}")
        np.testing.assert_array_equal(got.leaves, [2, 2], err_msg=f"tile {tile}")
        np.testing.assert_array_equal(got.tests, [1, 1], err_msg=f"tile {tile}")
        lean = trace_camera(bvh, cam, 2, 1, tile=tile, counters=False)
        assert_same_closest(lean, ref, f"tile {tile} without counters")
        assert not (lean.nodes.any() or lean.leaves.any() or lean.tests.any())


def test_shadow_counters_equal_hand_counted_work() -> None:
    """One shadow ray from the origin to a light at z = 10; C blocks it at z = 5, D (z = 8) lies off to the side.

    Root: nodes = 1.  D's leaf is popped first (nearer the light along light -> point):
    the ray's leaf test misses and the hull (the one ray) culls it, so no search.  C's leaf:
    the test enters and C blocks: leaves = 2, tests = 1, with or without the cache (empty
    for the first tile).
    """
    tri_c = np.array([[-1, -1, 5], [1, -1, 5], [0, 1, 5]])
    tri_d = np.array([[3, -1, 8], [6, -1, 8], [4.5, 1, 8]])
    bvh = two_leaf_bvh(tri_c, tri_d)
    pts = np.zeros((1, 3), np.float32)
    light = (0.0, 0.0, 10.0)
    for tile in TILE_SIZES:
        for occ in (False, True):
            s = trace_shadows(bvh, pts, light, 1, 1, tile=tile, occ=occ)
            assert s.blocked.tolist() == [True] and s.triangle.tolist() == [0] and not s.cached.any()
            assert (s.nodes.tolist(), s.leaves.tolist(), s.tests.tolist()) == ([1], [2], [1]), (tile, occ)
            assert s.tile_visits.tolist() == [1] and s.tile_active.tolist() == [tile * tile]
            lean = trace_shadows(bvh, pts, light, 1, 1, tile=tile, occ=occ, counters=False)
            assert lean.blocked.tolist() == [True] and lean.tile_visits is None and not lean.tests.any()
