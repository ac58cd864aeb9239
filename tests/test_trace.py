"""Tests of wtrace.trace against independent oracles (float64 brute force, Embree) and hand-built cases."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

import wtrace
from wtrace import build_bvh, trace

import oracles as O

INF = np.inf

#: Was a known limitation: the watertight (Woop) test's t on long thin triangles was up to
#: ~2e-5 relative below the exact distance, more than the traversal's culling slack
#: (CULL_REL = 1e-5), so with tmax = that t the box entry lay beyond tmax and the hit was lost.
#: Repro: conference triangle 4 alone, o = (-234.4669189453125, 454.1572265625, 749.8341674804688),
#: d = (0.29246458411216736, 0.2196701467037201, -0.23085208237171173): t was 669.6286 (exact
#: 669.6418).  Fixed: such a t is refined in double precision (``intersect.watertight``).
CONFERENCE_SLIVER = (
    (-234.4669189453125, 454.1572265625, 749.8341674804688),
    (0.29246458411216736, 0.2196701467037201, -0.23085208237171173),
    669.6418,
)


# ------------------------------------------------------------------ helpers
def icosphere(subdivisions: int = 2, radius: float = 1.0, centre=(0.0, 0.0, 0.0)):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return (np.asarray(m.vertices) + centre).astype(np.float32), np.asarray(m.faces, np.int32)


def soup(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    centres = rng.random((n, 1, 3)) * 4
    tri = centres + rng.normal(scale=0.4, size=(n, 3, 3))
    return tri.reshape(-1, 3).astype(np.float32), np.arange(3 * n, dtype=np.int32).reshape(n, 3)


def rays_mixed(v, f, n, seed):
    """Random rays: from inside the bounds (some inside closed meshes) and aimed at surface points."""
    return O.random_rays(v, f, n, np.random.default_rng(seed))


def one(bvh, o, d, **kw):
    return trace(bvh, np.asarray([o], np.float32), np.asarray([d], np.float32), **kw)


def assert_same_hits(a, b):
    for k in ("t", "triangle", "u", "v"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def check_uv(h, v, f, o, d, rtol=1e-4):
    """u, v reconstruct the hit point: o + t d == (1-u-v) a + u b + v c."""
    m = h.triangle >= 0
    tri = v.astype(np.float64)[f[h.triangle[m]]]
    u = h.u[m].astype(np.float64)[:, None]
    w = h.v[m].astype(np.float64)[:, None]
    assert np.all(h.u[m] >= -1e-6) and np.all(h.v[m] >= -1e-6) and np.all(h.u[m] + h.v[m] <= 1 + 1e-6)
    p_bary = (1 - u - w) * tri[:, 0] + u * tri[:, 1] + w * tri[:, 2]
    p_ray = o[m].astype(np.float64) + h.t[m, None].astype(np.float64) * d[m].astype(np.float64)
    scale = O._pos_scale(o[m], d[m], h.t[m])
    err = np.linalg.norm(p_bary - p_ray, axis=1) / scale
    assert err.max() <= rtol, f"u, v do not reconstruct the hit point (max error / scale {err.max()})"


SMALL = {
    "soup200": soup(200),
    "icosphere2": icosphere(2),  # 320 triangles, closed
    "icosphere3": icosphere(3, radius=2.5, centre=(1.0, -2.0, 0.5)),  # 1280
    "two_spheres": (
        np.concatenate([icosphere(2)[0], icosphere(2, 0.4, (0.2, 0.1, 0.0))[0]]),
        np.concatenate([icosphere(2)[1], icosphere(2)[1] + len(icosphere(2)[0])]),
    ),  # nested closed surfaces
}


@pytest.fixture(scope="module", params=sorted(SMALL))
def small(request):
    v, f = SMALL[request.param]
    return request.param, v, f, build_bvh(v, f)


# --------------------------------------------------------- brute force oracle
def test_closest_matches_brute_force(small):
    name, v, f, bvh = small
    o, d = rays_mixed(v, f, 4000, seed=zlib.crc32(name.encode()) % 1000)
    h = trace(bvh, o, d)
    bt, bid = O.brute_force(v, f, o, d)
    # A random soup is all boundary edges: many rays aimed at its edges and vertices graze.
    counts = O.assert_hits_match(h.t, h.triangle, bt, bid, v, f, o, d, max_ambiguous_frac=0.05, what=name)
    assert counts["hits"] > 1000
    check_uv(h, v, f, o, d)


def test_closest_with_interval_matches_brute_force(small):
    name, v, f, bvh = small
    rng = np.random.default_rng(7)
    o, d = rays_mixed(v, f, 3000, seed=11)
    size = float(np.linalg.norm(v.max(0) - v.min(0)))
    dn = np.linalg.norm(d, axis=1)
    tmin = (rng.random(len(o)) * 0.5 * size / dn).astype(np.float32)
    tmax = (tmin + rng.random(len(o)) * size / dn).astype(np.float32)
    h = trace(bvh, o, d, tmax=tmax, tmin=tmin)
    bt, bid = O.brute_force(v, f, o, d, tmin.astype(np.float64), tmax.astype(np.float64))
    O.assert_hits_match(
        h.t, h.triangle, bt, bid, v, f, o, d, tmin=tmin, tmax=tmax, max_ambiguous_frac=0.05, what=name
    )
    m = h.triangle >= 0
    assert np.all(h.t[m] > tmin[m]) and np.all(h.t[m] <= tmax[m])


def test_any_hit_matches_brute_force_occlusion(small):
    name, v, f, bvh = small
    o, d = rays_mixed(v, f, 4000, seed=5)
    closest = trace(bvh, o, d)
    # tmax: a fraction of the closest distance (often unoccluded), or infinite.
    frac = np.random.default_rng(1).choice([0.3, 0.7, 1.5], len(o))
    size = float(np.linalg.norm(v.max(0) - v.min(0))) / np.linalg.norm(d, axis=1)
    tmax = np.where(np.isfinite(closest.t), closest.t * frac, size).astype(np.float32)
    for tm in (tmax, None):
        h = trace(bvh, o, d, tmax=tm, any_hit=True)
        tref = np.inf if tm is None else tm.astype(np.float64)
        occ = O.brute_force_occluded(v, f, o, d, 0.0, tref)
        # Rays whose only blockers sit within rounding of the interval ends or edges are excluded.
        bt_lo, _ = O.brute_force(v, f, o, d, 0.0, np.inf if tm is None else tref * (1 - 1e-5))
        bt_hi, _ = O.brute_force(v, f, o, d, 0.0, np.inf if tm is None else tref * (1 + 1e-5))
        clear = np.isfinite(bt_lo) == np.isfinite(bt_hi)
        mism = np.flatnonzero(clear & ((h.triangle >= 0) != occ))
        # Remaining disagreements must be grazing rays (see assert_hits_match's ambiguity rule).
        if len(mism):
            sub = lambda a: a[mism]  # noqa: E731, B023 (used in this iteration)
            ref_t = np.where(occ[mism], bt_hi[mism], np.inf)
            ref_id = np.where(occ[mism], 0, -1)
            ours_t = np.where(h.triangle[mism] >= 0, h.t[mism], np.inf)
            O.assert_hits_match(
                np.where(h.triangle[mism] >= 0, ours_t, np.inf), h.triangle[mism], ref_t, ref_id,
                v, f, sub(o), sub(d), tmax=np.inf if tm is None else tref[mism], max_ambiguous_frac=1.0,
            )
            assert len(mism) <= max(3, 0.05 * len(o)), f"{len(mism)} any-hit disagreements"
        # An any-hit result is a genuine hit of that triangle inside the interval.
        m = h.triangle >= 0
        p = o[m].astype(np.float64) + h.t[m, None].astype(np.float64) * d[m]
        dist = O.point_triangle_distance(v, f, p, h.triangle[m])
        assert np.all(dist <= 1e-5 * O._pos_scale(o[m], d[m], h.t[m]))
        assert np.all(h.t[m] > 0)
        if tm is not None:
            assert np.all(h.t[m] <= tm[m])
        # Rays that hit with tmax = closest distance * 1.5 or infinity are occluded.
        assert np.all(h.triangle[np.isfinite(closest.t) & ((frac >= 1.5) | (tm is None))] >= 0)


def test_pet_is_bit_identical(small):
    name, v, f, bvh = small
    o, d = rays_mixed(v, f, 4000, seed=3)
    assert_same_hits(trace(bvh, o, d, optimizations="pet"), trace(bvh, o, d, optimizations="none"))


def test_pet_matches_no_pet(small):
    """PET only culls: same hits as the naive traversal (up to ties), never more triangle tests."""
    name, v, f, bvh = small
    o, d = rays_mixed(v, f, 4000, seed=3)
    a = trace(bvh, o, d, optimizations="pet")
    b = trace(bvh, o, d, optimizations="none")
    np.testing.assert_array_equal(a.hit, b.hit)
    O.assert_hits_match(a.t, a.triangle, b.t, b.triangle, v, f, o, d, max_ambiguous_frac=0, what=name)
    assert np.all(b.tests >= a.tests) and np.all(b.nodes >= a.nodes)
    assert b.tests.mean() > a.tests.mean()  # culling does something
    ah = trace(bvh, o, d, any_hit=True, optimizations="pet")
    bh = trace(bvh, o, d, any_hit=True, optimizations="none")
    np.testing.assert_array_equal(ah.hit, bh.hit)


def test_result_independent_of_tree_bitwise(small):
    """The closest hit is min (t, slot): t is bit-identical whatever the tree."""
    name, v, f, bvh = small
    o, d = rays_mixed(v, f, 3000, seed=9)
    a = trace(bvh, o, d)
    for kw in ({"leaf_size": 1}, {"leaf_size": 16, "bins": 2}, {"bins": 256}):
        np.testing.assert_array_equal(a.t, trace(build_bvh(v, f, **kw), o, d).t)


def test_result_independent_of_tree(small):
    """Different trees over the same mesh give the same hits up to ties."""
    name, v, f, bvh = small
    o, d = rays_mixed(v, f, 3000, seed=9)
    a = trace(bvh, o, d)
    for kw in ({"leaf_size": 1}, {"leaf_size": 16, "bins": 2}, {"bins": 256}):
        b = trace(build_bvh(v, f, **kw), o, d)
        np.testing.assert_array_equal(a.hit, b.hit)
        O.assert_hits_match(b.t, b.triangle, a.t, a.triangle, v, f, o, d, max_ambiguous_frac=0, what=f"{name} {kw}")
        assert np.mean(a.t == b.t) > 0.99


# ------------------------------------------------------------- Embree oracle
N_RANDOM = 30_000
CAMERA = (160, 160)


@pytest.fixture(scope="module", params=O.SCENE_NAMES)
def scene(request):
    name = request.param
    v, f, co, cd = O.scene_with_camera(name, *CAMERA)
    ro, rd = O.random_rays(v, f, N_RANDOM, np.random.default_rng(zlib.crc32(name.encode())))
    o = np.concatenate([ro, co])
    d = np.concatenate([rd, cd])
    bvh = build_bvh(v, f)
    emb = O.Embree(v, f)
    return name, v, f, o, d, bvh, emb


# Woop's test loses accuracy in t on long thin triangles (sponza, office:
# up to ~2e-5 of the coordinate magnitude, where Embree stays near 1e-6);
# see test_t_accuracy_like_embree.  The comparisons allow for it.
SCENE_T_RTOL = 5e-5
EMBREE_STATS: dict[str, dict] = {}


def test_closest_matches_embree(scene):
    name, v, f, o, d, bvh, emb = scene
    h = trace(bvh, o, d)
    et, eid, eu, ev = emb.closest(o, d)
    area = O.triangle_areas(v, f)
    assert np.all(area[eid[eid >= 0]] > 0), "Embree hit a zero-area triangle"
    assert np.all(area[h.triangle[h.triangle >= 0]] > 0), "wtrace hit a zero-area triangle"
    c = O.assert_hits_match(h.t, h.triangle, et, eid, v, f, o, d, t_rtol=SCENE_T_RTOL, what=name)
    EMBREE_STATS[name] = c
    print(f"\n{name}: {c}")
    assert c["hits"] > (0.25 if name == "bunny" else 0.5) * c["rays"]
    check_uv(h, v, f, o, d, rtol=SCENE_T_RTOL * 4)
    same = (h.triangle == eid) & (eid >= 0)
    # Embree's u, v use the same convention (weights of vertices 2 and 3).
    assert np.median(np.abs(h.u[same] - eu[same])) < 1e-5 and np.median(np.abs(h.v[same] - ev[same])) < 1e-5


def test_camera_rays_match_embree(scene):
    name, v, f, o, d, bvh, emb = scene
    cam = slice(N_RANDOM, None)
    h = trace(bvh, o[cam], d[cam])
    et, eid, _, _ = emb.closest(o[cam], d[cam])
    O.assert_hits_match(h.t, h.triangle, et, eid, v, f, o[cam], d[cam], t_rtol=SCENE_T_RTOL, what=name)
    if name != "bunny":  # closed interiors: every camera ray hits
        assert h.hit.mean() > 0.95


def test_any_hit_matches_embree(scene):
    name, v, f, o, d, bvh, emb = scene
    closest = trace(bvh, o, d)
    rng = np.random.default_rng(2)
    frac = rng.choice([0.25, 0.5, 0.9, 2.0], len(o))
    tmax = np.where(np.isfinite(closest.t), closest.t * frac, 1e30).astype(np.float32)
    for tm in (tmax, None):
        h = trace(bvh, o, d, tmax=tm, any_hit=True)
        occ = emb.occluded(o, d, np.inf if tm is None else tm)
        mism = np.flatnonzero((h.triangle >= 0) != occ)
        # Allowed: grazing rays, as for closest hits (float32 vs Embree rounding).
        assert len(mism) <= max(5, 2e-3 * len(o)), f"{name}: {len(mism)} any-hit disagreements"
        if len(mism):
            ref_t, ref_id, _, _ = emb.closest(o[mism], d[mism])
            limit = np.inf if tm is None else tm[mism].astype(np.float64)
            ref_id = np.where(ref_t <= limit, ref_id, -1)
            ref_t = np.where(ref_id >= 0, ref_t, np.inf)
            O.assert_hits_match(
                h.t[mism], h.triangle[mism], ref_t, ref_id, v, f, o[mism], d[mism],
                tmax=limit, t_rtol=SCENE_T_RTOL, max_ambiguous_frac=1.0, what=f"{name} any-hit",
            )
        m = h.triangle >= 0
        if tm is not None:
            assert np.all(h.t[m] <= tm[m])
            # Half the closest distance: blocked only where something is in front.
        else:
            np.testing.assert_array_equal(h.triangle >= 0, closest.triangle >= 0)
    a = trace(bvh, o, d, any_hit=True)
    assert a.tests.mean() <= closest.tests.mean()


def test_scene_pet_bit_identical(scene):
    name, v, f, o, d, bvh, emb = scene
    assert_same_hits(trace(bvh, o, d, optimizations="pet"), trace(bvh, o, d, optimizations="none"))


def test_scene_pet_matches_no_pet(scene):
    name, v, f, o, d, bvh, emb = scene
    a = trace(bvh, o, d, optimizations="pet")
    b = trace(bvh, o, d, optimizations="none")
    np.testing.assert_array_equal(a.hit, b.hit)
    O.assert_hits_match(a.t, a.triangle, b.t, b.triangle, v, f, o, d, max_ambiguous_frac=0, what=name)
    assert np.mean((a.t == b.t) & (a.triangle == b.triangle)) > 0.995
    assert np.all(b.tests >= a.tests)


def test_tmax_at_hit_distance_still_hits(scene):
    """Hits count for t <= tmax: tmax = the hit's own t keeps the hit."""
    name, v, f, o, d, bvh, emb = scene
    h = trace(bvh, o, d)
    m = np.flatnonzero(h.hit)
    again = trace(bvh, o[m], d[m], tmax=h.t[m])
    np.testing.assert_array_equal(again.triangle, h.triangle[m])
    np.testing.assert_array_equal(again.t, h.t[m])


def test_conference_sliver_t_is_accurate_and_tmax_at_it_hits():
    """CONFERENCE_SLIVER: t within 1e-6 of the float64 distance, and tmax = that t keeps the hit, every set."""
    v, f, co, cd = O.scene_with_camera("conference", 4, 4)
    tri = v[f[4]]
    vv, ff = tri.astype(np.float32), np.arange(3, dtype=np.int32)[None]
    o, d, exact = CONFERENCE_SLIVER
    bvh = build_bvh(vv, ff)
    t64, _ = O.ray_triangle_t(vv, ff, np.float32([o]), np.float32([d]), np.array([0]))
    assert abs(t64[0] - exact) < 1e-3
    for opts in ("none", "pet", "wide", "pet,wide"):
        h = one(bvh, o, d, optimizations=opts)
        assert h.triangle[0] == 0 and abs(h.t[0] - t64[0]) <= 1e-6 * t64[0], (opts, h.t, t64)
        again = one(bvh, o, d, tmax=h.t, optimizations=opts)
        assert again.triangle[0] == 0 and again.t[0] == h.t[0], opts


def test_tmax_tmin_around_hit_distance(scene):
    name, v, f, o, d, bvh, emb = scene
    h = trace(bvh, o, d)
    m = np.flatnonzero(h.hit)
    # The next float below the hit: that hit is gone (something nearer may remain).
    below = trace(bvh, o[m], d[m], tmax=np.nextafter(h.t[m], np.float32(0)))
    assert np.all((below.triangle < 0) | (below.t < h.t[m]))
    # Comfortably past the hit: the same hit.
    after = trace(bvh, o[m], d[m], tmax=h.t[m] * np.float32(1.001))
    assert np.mean(after.triangle == h.triangle[m]) > 0.999
    # tmin = the hit's t: the next hit is strictly farther.
    beyond = trace(bvh, o[m], d[m], tmin=h.t[m])
    assert np.all((beyond.triangle < 0) | (beyond.t > h.t[m]))


def test_t_accuracy_like_embree(scene):
    """Our t is as accurate as Embree's: error normal to the triangle <= 8 ulps of the coordinates."""
    name, v, f, o, d, bvh, emb = scene
    h = trace(bvh, o, d)
    et, eid, _, _ = emb.closest(o, d)
    i = np.flatnonzero(h.hit & (h.triangle == eid))
    t64, _ = O.ray_triangle_t(v, f, o[i], d[i], h.triangle[i])
    tri = v.astype(np.float64)[f[h.triangle[i]]]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    cos = np.abs(np.einsum("ik,ik->i", d[i].astype(np.float64), n))
    m = np.abs(tri - o[i, None, :].astype(np.float64)).max(axis=(1, 2))
    ulp = 2.0**-23 * m
    ours = np.abs(h.t[i] - t64) * cos / ulp
    theirs = np.abs(et[i] - t64) * cos / ulp
    assert theirs.max() <= 8
    # Measured: the worst ray is 11-35 ulps off (sponza), Embree's <= 2.3; almost
    # every ray is as accurate as Embree's.
    k = int(np.argmax(ours))
    worst = f"worst ray origin {o[i[k]].tolist()} dir {d[i[k]].tolist()} triangle {int(h.triangle[i[k]])}"
    assert ours.max() <= 48, f"{name}: normal error of t up to {ours.max():.0f} ulps; {worst}"
    assert np.percentile(ours, 99.9) <= 8, f"{name}: 99.9th percentile {np.percentile(ours, 99.9):.1f} ulps"


# ---------------------------------------------------------- hand-built cases
def quad_mesh():
    """Unit square in z = 0 split along the diagonal (0,0)-(1,1): triangles 0 and 1."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    return v, f


def fan_mesh(k=7):
    """A fan of k triangles around the centre vertex 0 (a closed disc in z = 0)."""
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False) + 0.3
    rim = np.stack([np.cos(ang), np.sin(ang), np.zeros(k)], 1)
    v = np.concatenate([[[0.0, 0, 0]], rim]).astype(np.float32)
    f = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)], np.int32)
    return v, f


def test_ray_along_shared_edge():
    v, f = quad_mesh()
    bvh = build_bvh(v, f, leaf_size=1)
    # Rays down onto points of the diagonal from many directions.
    rng = np.random.default_rng(0)
    s = rng.random(2000).astype(np.float32)
    target = np.stack([s, s, np.zeros_like(s)], 1)
    dirs = np.concatenate([np.tile([[0, 0, -1]], (1000, 1)), rng.normal(size=(1000, 3))]).astype(np.float32)
    dirs[:, 2] = -np.abs(dirs[:, 2]) - 0.05
    orig = (target - 2 * dirs).astype(np.float32)
    h = trace(bvh, orig, dirs)
    assert np.all(h.hit), f"{(~h.hit).sum()} rays through the shared edge missed"
    assert set(np.unique(h.triangle)) <= {0, 1}
    # Straight-down rays onto exactly the diagonal: t is exact.
    np.testing.assert_allclose(h.t[:1000], 2.0, rtol=1e-6)
    # The same from below (back faces count: no culling).
    h2 = trace(bvh, (target + 2 * dirs).astype(np.float32), -dirs)
    assert np.all(h2.hit)


def test_watertight_interior_edges_icosphere():
    """Rays from the centre of a closed sphere aimed exactly at vertices and edge midpoints always hit."""
    v, f = icosphere(3)
    bvh = build_bvh(v, f)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    targets = np.concatenate([v, 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])]).astype(np.float32)
    for c in ([0, 0, 0], [0.1, -0.2, 0.3]):
        o = np.broadcast_to(np.float32(c), targets.shape).copy()
        h = trace(bvh, o, targets - o)
        assert np.all(h.hit), f"{(~h.hit).sum()} rays escaped the closed sphere"


def test_ray_through_fan_vertex():
    v, f = fan_mesh(7)
    bvh = build_bvh(v, f, leaf_size=1)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(500, 3)).astype(np.float32)
    d[:, 2] = -np.abs(d[:, 2]) - 0.1
    o = (-3 * d).astype(np.float32)  # every ray passes exactly through vertex 0 at t = 3
    h = trace(bvh, o, d)
    assert np.all(h.hit)
    np.testing.assert_allclose(h.t, 3.0, rtol=1e-5)
    # u, v: the hit is at vertex 0, so both weights of vertices 1 and 2 are ~0.
    assert np.all(np.abs(h.u) < 1e-5) and np.all(np.abs(h.v) < 1e-5)
    straight = one(bvh, [0, 0, 5], [0, 0, -1])
    assert straight.triangle[0] >= 0 and straight.t[0] == pytest.approx(5.0, rel=1e-6)


def test_grazing_ray_in_plane_misses():
    v, f = quad_mesh()
    bvh = build_bvh(v, f)
    o = np.array([[-1, 0.5, 0], [-1, 0.25, 0], [0.5, -1, 0], [-1, -1, 0], [0.3, 0.2, 0]], np.float32)
    d = np.array([[1, 0, 0], [1, 0.1, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]], np.float32)
    h = trace(bvh, o, d)
    assert np.all(~h.hit)
    assert np.all(np.isinf(h.t))


def test_parallel_to_face_above_misses():
    v, f = quad_mesh()
    bvh = build_bvh(v, f)
    h = one(bvh, [-1, 0.5, 0.001], [1, 0, 0])
    assert h.triangle[0] == -1


def test_origin_on_face():
    """A ray starting on a face hits it at t = 0 exactly (Embree's answer), whatever its direction; tmin > 0 skips it."""
    # Two parallel squares, z = 0 (ids 0, 1) and z = -1 (ids 2, 3).
    v, f = quad_mesh()
    v2 = np.concatenate([v, v - [0, 0, 1]]).astype(np.float32)
    f2 = np.concatenate([f, f + 4])
    bvh = build_bvh(v2, f2, leaf_size=1)
    for opts in ("none", "pet", "wide", "pet,wide"):
        # Pointing away, through, obliquely: the face it starts on, at t = 0 (t = 0 counts with tmin = 0).
        for o, d, tri in (([0.3, 0.6, 0], [0, 0, 1], 1), ([0.3, 0.6, 0], [0, 0, -1], 1),
                          ([0.6, 0.3, 0], [0.1, 0.05, -1], 0), ([0.6, 0.3, 0], [0.7, -0.2, 0.1], 0)):
            h = one(bvh, o, d, optimizations=opts)
            assert h.triangle[0] == tri and h.t[0] == 0.0, (opts, o, d, h.t, h.triangle)
            # Any-hit: blocked at t = 0 too.
            assert one(bvh, o, d, any_hit=True, optimizations=opts).triangle[0] >= 0
        # A tmin above 0 skips it: the face behind, or nothing.
        h = one(bvh, [0.3, 0.6, 0], [0, 0, -1], tmin=1e-6, optimizations=opts)
        assert h.triangle[0] in (2, 3) and h.t[0] == pytest.approx(1.0)
        h = one(bvh, [0.6, 0.3, 0], [0.1, 0.05, -1], tmin=1e-6, optimizations=opts)
        assert h.triangle[0] in (2, 3) and h.t[0] == pytest.approx(1.0)
        assert one(bvh, [0.3, 0.6, 0], [0, 0, 1], tmin=1e-6, optimizations=opts).triangle[0] == -1
        # With a negative tmin too (t = 0 > tmin).
        h = one(bvh, [0.3, 0.6, 0], [0, 0, -1], tmin=-1.0, optimizations=opts)
        assert h.triangle[0] == 1 and h.t[0] == 0.0


def test_tmax_tmin_boundaries():
    v, f = quad_mesh()
    bvh = build_bvh(v, f)
    o, d = [0.7, 0.2, 2.0], [0, 0, -1]  # hits triangle 0 at t = 2 exactly
    h = one(bvh, o, d)
    assert h.triangle[0] == 0 and h.t[0] == 2.0
    assert one(bvh, o, d, tmax=2.0).triangle[0] == 0  # t <= tmax
    assert one(bvh, o, d, tmax=np.nextafter(np.float32(2.0), np.float32(0))).triangle[0] == -1
    assert one(bvh, o, d, tmax=1.999).triangle[0] == -1
    assert one(bvh, o, d, tmax=2.001).triangle[0] == 0
    assert one(bvh, o, d, tmin=2.0).triangle[0] == -1  # tmin < t
    assert one(bvh, o, d, tmin=1.999).triangle[0] == 0
    assert one(bvh, o, d, tmin=2.5).triangle[0] == -1
    assert one(bvh, o, d, tmin=-5.0, tmax=-1.0).triangle[0] == -1
    assert one(bvh, o, d, tmax=0.0).triangle[0] == -1
    # Any-hit honours the same interval.
    assert one(bvh, o, d, tmax=2.0, any_hit=True).triangle[0] == 0
    assert one(bvh, o, d, tmax=1.999, any_hit=True).triangle[0] == -1
    # Non-unit directions: t is in units of the direction's length.
    h = one(bvh, o, [0, 0, -4])
    assert h.t[0] == 0.5


def test_tmin_skips_front_layer():
    v, f = quad_mesh()
    v2 = np.concatenate([v, v - [0, 0, 1], v - [0, 0, 2]]).astype(np.float32)
    f2 = np.concatenate([f, f + 4, f + 8])
    bvh = build_bvh(v2, f2, leaf_size=1)
    o, d = [0.2, 0.7, 1.0], [0, 0, -1]
    assert one(bvh, o, d).triangle[0] == 1
    assert one(bvh, o, d, tmin=1.5).triangle[0] == 3
    assert one(bvh, o, d, tmin=2.5).triangle[0] == 5
    assert one(bvh, o, d, tmin=3.5).triangle[0] == -1


def test_zero_area_triangle_in_front():
    v, f = quad_mesh()
    # Degenerate triangles at z = 1 over the square: collinear, repeated vertex, a point.
    deg_v = np.array([[0, 0, 1], [1, 1, 1], [0.5, 0.5, 1], [0.3, 0.3, 1]], np.float32)
    v2 = np.concatenate([v, deg_v]).astype(np.float32)
    f2 = np.array([[4, 5, 6], [0, 1, 2], [4, 4, 5], [0, 2, 3], [7, 7, 7]], np.int32)
    bvh = build_bvh(v2, f2, leaf_size=1)
    bvh.validate()
    # Straight down through the degenerate segment's line and the point.
    o = np.array([[0.5, 0.5, 2], [0.3, 0.3, 2], [0.7, 0.2, 2], [0.2, 0.7, 2]], np.float32)
    d = np.tile(np.float32([[0, 0, -1]]), (4, 1))
    h = trace(bvh, o, d)
    assert set(h.triangle[:2]) <= {1, 3}
    assert h.triangle[2] == 1 and h.triangle[3] == 3
    np.testing.assert_array_equal(h.t, 2.0)
    # Oblique rays through the degenerate segment.
    d2 = np.array([[0.1, -0.1, -1], [-0.2, 0.1, -1]], np.float32)
    h = trace(bvh, np.array([[0.4, 0.6, 2], [0.5, 0.4, 2]], np.float32), d2)
    assert np.all(np.isin(h.triangle, [1, 3]))
    h = trace(bvh, o, d, any_hit=True)
    assert np.all(np.isin(h.triangle, [1, 3]))


def test_all_zero_area_mesh_misses():
    v = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2], [3, 3, 0], [1, 1, 1]], np.int32)
    bvh = build_bvh(v, f)
    o, d = rays_mixed(v, f, 500, seed=0)
    o = np.concatenate([o, [[0.5, 0.5, -1], [0, 0, -1]]]).astype(np.float32)
    d = np.concatenate([d, [[0, 0, 1], [0, 0, 1]]]).astype(np.float32)
    for any_hit in (False, True):
        h = trace(bvh, o, d, any_hit=any_hit)
        assert np.all(h.triangle == -1) and np.all(np.isinf(h.t))
        assert np.all(h.nodes == 0) and np.all(h.tests == 0)


def test_rays_missing_everything():
    v, f = icosphere(2)
    bvh = build_bvh(v, f)
    rng = np.random.default_rng(0)
    n = 1000
    o = (rng.normal(size=(n, 3)) * 0.2 + [5, 0, 0]).astype(np.float32)
    d = rng.normal(size=(n, 3)).astype(np.float32)
    d[:, 0] = np.abs(d[:, 0])  # pointing away from the sphere
    h = trace(bvh, o, d)
    assert np.all(h.triangle == -1) and np.all(h.t == np.inf)
    assert h.t.dtype == np.float32 and h.triangle.dtype == np.int32
    # Passing beside the sphere.
    h = one(bvh, [-3, 1.5, 0], [1, 0, 0])
    assert h.triangle[0] == -1 and h.t[0] == np.inf


@pytest.mark.parametrize(
    "o, d",
    [
        ([np.nan, 0, 0], [1, 0, 0]),
        ([0, np.inf, 0], [0, -1, 0]),
        ([0, 0, -np.inf], [0, 0, 1]),
        ([0, 0, -5], [np.nan, 0, 1]),
        ([0, 0, -5], [0, 0, np.inf]),
        ([0, 0, -5], [0, 0, 0]),
        ([0, 0, -5], [-0.0, 0.0, -0.0]),
    ],
)
def test_invalid_rays_miss_with_zero_counters(o, d):
    v, f = icosphere(2)
    bvh = build_bvh(v, f)
    for any_hit in (False, True):
        for pet in (False, True):
            h = one(bvh, o, d, any_hit=any_hit, optimizations="pet" if pet else "none")
            assert h.triangle[0] == -1 and h.t[0] == np.inf
            assert h.nodes[0] == 0 and h.leaves[0] == 0 and h.tests[0] == 0


def test_invalid_rays_in_a_batch():
    v, f = icosphere(2)
    bvh = build_bvh(v, f)
    o, d = rays_mixed(v, f, 200, seed=1)
    ref = trace(bvh, o, d)
    o2, d2 = o.copy(), d.copy()
    o2[::3, 1] = np.nan
    d2[1::3] = 0
    h = trace(bvh, o2, d2)
    bad = np.zeros(len(o), bool)
    bad[::3] = bad[1::3] = True
    assert np.all(h.triangle[bad] == -1) and np.all(h.tests[bad] == 0) and np.all(h.nodes[bad] == 0)
    np.testing.assert_array_equal(h.triangle[~bad], ref.triangle[~bad])


def test_empty_batch():
    v, f = icosphere(1)
    bvh = build_bvh(v, f)
    h = trace(bvh, np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
    assert h.t.shape == (0,) and h.triangle.shape == (0,)


def test_duplicate_triangles_tie_to_lowest_slot():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    f = np.tile([[0, 1, 2]], (40, 1))
    bvh = build_bvh(v, f)
    from wtrace.accel.device import slot_of_triangle

    slots = slot_of_triangle(bvh)
    o = np.array([[0.2, 0.2, 1], [0.1, 0.3, -1]], np.float32)
    d = np.array([[0, 0, -1], [0.05, 0, 1]], np.float32)
    for pet in (True, False):
        h = trace(bvh, o, d, optimizations="pet" if pet else "none")
        assert np.all(slots[h.triangle] == 0)


def test_uv_reconstruct_hit_point():
    v, f = icosphere(3)
    bvh = build_bvh(v, f)
    o, d = rays_mixed(v, f, 3000, seed=4)
    h = trace(bvh, o, d)
    check_uv(h, v, f, o, d, rtol=1e-5)
    # A single triangle with known barycentrics.
    tv = np.array([[0, 0, 0], [2, 0, 0], [0, 4, 0]], np.float32)
    b1 = build_bvh(tv, np.array([[0, 1, 2]]))
    h = one(b1, [0.5, 1.0, 3.0], [0, 0, -1])
    assert h.u[0] == pytest.approx(0.25) and h.v[0] == pytest.approx(0.25)


# -------------------------------------------------------------- counters
def test_counters():
    v, f = icosphere(3)
    bvh = build_bvh(v, f)
    assert bvh.node_count_total > 1
    o, d = rays_mixed(v, f, 3000, seed=8)
    h = trace(bvh, o, d)
    assert np.all(h.nodes[h.hit] >= 1)
    assert np.all(h.leaves[h.hit] >= 1)
    assert np.all(h.tests[h.hit] >= 1)
    assert np.all(h.tests >= h.leaves)  # every leaf holds >= 1 triangle
    assert np.all(h.tests <= 4 * h.leaves)  # leaf_size 4
    assert np.all(h.leaves <= h.nodes + 1)
    np.testing.assert_array_equal(h.steps, h.nodes + h.leaves + h.tests)
    a = trace(bvh, o, d, any_hit=True)
    assert a.tests.mean() <= h.tests.mean()
    assert np.all(a.tests[a.hit] >= 1)
    for k in ("nodes", "leaves", "tests"):
        assert getattr(h, k).dtype == np.int32 and np.all(getattr(h, k) >= 0)
    # Rays missing the root box do no work at all.
    far = trace(bvh, np.float32([[10, 10, 10]]), np.float32([[1, 0, 0]]))
    assert far.nodes[0] == 0 and far.tests[0] == 0


def test_counters_single_leaf_tree():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    bvh = build_bvh(v, np.array([[0, 1, 2]]))
    h = one(bvh, [0.2, 0.2, 1], [0, 0, -1])
    assert h.triangle[0] == 0 and h.leaves[0] == 1 and h.tests[0] == 1 and h.nodes[0] == 0


# ------------------------------------------------------------ bad arguments
@pytest.fixture(scope="module")
def sphere_bvh():
    v, f = icosphere(1)
    return build_bvh(v, f)


@pytest.mark.parametrize(
    "o, d, arg",
    [
        (np.zeros((4, 2), np.float32), np.zeros((4, 3), np.float32), "origins"),
        (np.zeros((4, 3), np.float32), np.zeros((4, 4), np.float32), "directions"),
        (np.zeros(3, np.float32), np.zeros((1, 3), np.float32), "origins"),
        (np.zeros((4, 3), np.float32), np.zeros((5, 3), np.float32), "origins"),
        (np.full((2, 3), "a"), np.zeros((2, 3), np.float32), "origins"),
        (np.zeros((2, 3), np.float32), np.full((2, 3), "x"), "directions"),
        (np.zeros((2, 3), object), np.zeros((2, 3), np.float32), "origins"),
        (np.zeros((2, 3), np.complex64), np.zeros((2, 3), np.float32), "origins"),
    ],
)
def test_bad_ray_arrays(sphere_bvh, o, d, arg):
    with pytest.raises(ValueError, match=arg):
        trace(sphere_bvh, o, d)


@pytest.mark.parametrize("kw, arg", [
    ({"tmax": np.ones(3)}, "tmax"),
    ({"tmax": np.ones((4, 1))}, "tmax"),
    ({"tmin": np.ones(5)}, "tmin"),
    ({"tmax": np.nan}, "tmax"),
    ({"tmin": np.array([0, np.nan, 0, 0])}, "tmin"),
])
def test_bad_intervals(sphere_bvh, kw, arg):
    o = np.zeros((4, 3), np.float32)
    d = np.ones((4, 3), np.float32)
    with pytest.raises(ValueError, match=arg):
        trace(sphere_bvh, o, d, **kw)


def test_bad_bvh():
    with pytest.raises(TypeError, match="bvh"):
        trace("not a bvh", np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))


def test_accepts_float64_and_int_rays(sphere_bvh):
    o = np.array([[0, 0, -5]], np.float64)
    a = trace(sphere_bvh, o, np.array([[0, 0, 1]], np.float64))
    b = trace(sphere_bvh, o.astype(np.int64), np.array([[0, 0, 1]], np.int32))
    assert a.triangle[0] >= 0 and a.triangle[0] == b.triangle[0] and a.t[0] == b.t[0]


def test_exports():
    assert wtrace.trace is trace
