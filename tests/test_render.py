"""Tests for wtrace.render: the Whitted renderer and its PET / seed / OCC / SET switches.

The switches must never change an image: every subset renders bit-identical
pixels.  Shadow rays are checked against Embree's occluded test, the optics
against hand-computed reflection / Snell / TIR, and hand-built scenes against
hand-derived pixel colours.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools

import numpy as np
import pytest

import wtrace
from wtrace.geometry.camera import Camera
from wtrace.accel.device import scene_bvh
from wtrace.base.optimizations import OPTIMIZATIONS, THESIS, Optimizations
from wtrace.rendering.renderer import optics, render
from wtrace.scene import Light, Material, Scene, load_scene

from oracles import SCENE_NAMES, Embree


@pytest.fixture(autouse=True)
def packets_everywhere(monkeypatch):
    """The small frames here would trace every ray one at a time (``packets_pay``); the packet passes
    are what these tests check, so ``packet`` runs them on every frame.  The policy has tests of its own."""
    monkeypatch.setattr(wtrace.rendering.renderer, "packets_pay", lambda *args: True)

BG = (0.05, 0.06, 0.08)  # render()'s default background
AMBIENT = 0.08  # render()'s default ambient

ALL_SUBSETS = [
    ",".join(c) if c else "none"
    for k in range(len(THESIS) + 1)
    for c in itertools.combinations(THESIS, k)
]
KEY_COMBOS = ["pet", "seed", "occ", "set", "occ,set", "thesis", "packet", "packet,occ", "wide", "pet,wide", "all"]


@functools.lru_cache(maxsize=None)
def scene(name: str):
    return load_scene(name)


@functools.lru_cache(maxsize=None)
def rendered(name: str, size: int, opt: str, threads: int = 1, strand=None, order: str = "hilbert", max_depth: int = 4):
    return render(scene(name), size, size, order=order, optimizations=opt, threads=threads, strand=strand, max_depth=max_depth)


def bits(image: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(image, np.float32).view(np.uint32)


def assert_same_image(a, b, what: str) -> None:
    np.testing.assert_array_equal(bits(a.image), bits(b.image), err_msg=f"{what}: image bits differ")
    np.testing.assert_array_equal(a.triangle, b.triangle, err_msg=f"{what}: primary triangles differ")
    # The ray tree does not depend on the switches.
    np.testing.assert_array_equal(a.shadow_rays, b.shadow_rays, err_msg=f"{what}: shadow ray counts differ")
    np.testing.assert_array_equal(a.secondary_rays, b.secondary_rays, err_msg=f"{what}: secondary ray counts differ")


def assert_occ_consistent(r) -> None:
    assert (r.occ_hits >= 0).all() and (r.occ_hits <= r.shadow_rays).all()
    if "occ" not in Optimizations.parse(r.optimizations):
        assert r.occ_hits.sum() == 0, f"{r.optimizations}: OCC hits without occ"


# --------------------------------------------------------------------------- #
# parse / format
# --------------------------------------------------------------------------- #
def test_parse_and_format_optimizations() -> None:
    parse = Optimizations.parse
    assert parse("all").names == frozenset(OPTIMIZATIONS)
    assert parse(" ALL ") == Optimizations.all()
    assert parse("none") == Optimizations()
    assert parse("thesis").names == frozenset(THESIS)
    assert parse("pet,occ").names == {"pet", "occ"}
    assert parse("pet+occ").names == {"pet", "occ"}
    assert parse(" Set , seed ").names == {"set", "seed"}
    assert parse(["occ", "set"]).names == {"occ", "set"}
    assert parse(set()) == Optimizations()
    assert len({parse(s) for s in ALL_SUBSETS}) == 16
    for s in ALL_SUBSETS + ["all", "packet", "wide,pet"]:
        opts = parse(s)
        assert parse(str(opts)) == opts
    assert str(Optimizations()) == "none"
    assert str(Optimizations.all()) == "all"
    assert str(parse("set,pet")) == "pet+set"
    for bad in ("", "+", ",,", "pet,", "bogus"):
        with pytest.raises(ValueError):
            parse(bad)
    for bad in (None, 3, ["pet", 1]):
        with pytest.raises(TypeError, match="optimizations"):
            parse(bad)


# --------------------------------------------------------------------------- #
# Switches never change an image
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("threads,strand", [(1, None), (2, 13)])
def test_all_16_switch_subsets_bit_identical(threads: int, strand) -> None:
    name = "conference"  # has mirror, glass, two lights and a real OCC hit rate
    ref = rendered(name, 24, "none", 1, None)
    assert ref.stats["secondary_rays"] > 0 and ref.stats["shadow_rays"] > 0
    total = {}
    for opt in ALL_SUBSETS:
        r = rendered(name, 24, opt, threads, strand)
        assert_same_image(r, ref, f"{name} {opt} threads={threads} strand={strand}")
        assert_occ_consistent(r)
        assert r.optimizations == str(Optimizations.parse(opt))
        total[opt] = int(r.total_steps.sum())
        if "occ" in Optimizations.parse(opt):
            assert r.occ_hits.sum() > 0, f"{opt}: OCC never hit on {name}"
    assert total["pet,seed,occ,set"] <= total["none"]
    # PET alone never costs more than the naive find-all traversal.
    assert total["pet"] <= total["none"]
    assert total["set"] <= total["none"]


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_key_switches_bit_identical_on_every_scene(name: str) -> None:
    ref = rendered(name, 32, "none", 1, None)
    assert np.isfinite(ref.image).all(), f"{name}: non-finite pixels"
    assert (ref.image >= 0).all()
    for opt in KEY_COMBOS:
        for threads, strand in ((1, None), (2, 7)):
            r = rendered(name, 32, opt, threads, strand)
            assert_same_image(r, ref, f"{name} {opt} threads={threads} strand={strand}")
            assert_occ_consistent(r)
    # The thesis switches never do more work than "none" in total, per ray kind where they
    # only cull.  (Packets count their work differently: per ray, what the tile spent on it.)
    none, full = ref.stats, rendered(name, 32, "thesis", 1, None).stats
    assert full["primary_steps"] + full["shadow_steps"] + full["secondary_steps"] <= (
        none["primary_steps"] + none["shadow_steps"] + none["secondary_steps"]
    )
    assert full["shadow_steps"] <= none["shadow_steps"]
    assert full["rays"] == none["rays"]


def test_order_strand_and_threads_do_not_change_the_image() -> None:
    ref = rendered("sponza", 32, "all", 1, None, "scanline")
    for order in ("hilbert", "serpentine", "morton", "tiled"):
        for threads, strand in ((1, None), (2, 1), (2, 50), (1, 1024)):
            r = rendered("sponza", 32, "all", threads, strand, order)
            assert_same_image(r, ref, f"order={order} threads={threads} strand={strand}")
    # threads=None: all cores, default strand.
    r = render(scene("sponza"), 32, 32, order="tiled", optimizations="all", threads=None)
    assert_same_image(r, ref, "threads=None")
    # And counters are bit-identical between thread counts, for a fixed strand and
    # for the default one (which does not depend on the thread count).
    for opt in ("thesis", "all"):
        for strand in (50, None):
            a = render(scene("sponza"), 48, 40, optimizations=opt, threads=1, strand=strand)
            b = render(scene("sponza"), 48, 40, optimizations=opt, threads=2, strand=strand)
            for f in ("primary", "shadow", "secondary", "occ_hits"):
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f"{opt} strand={strand} {f}")


@pytest.mark.parametrize("tile", [4, 8, 16])
def test_packets_render_the_same_image_at_every_tile_and_odd_size(tile: int) -> None:
    ref = render(scene("conference"), 37, 23, optimizations="none", threads=1)
    for opt in ("packet", "all"):
        r = render(scene("conference"), 37, 23, optimizations=opt, threads=2, packet_tile=tile)
        assert_same_image(r, ref, f"{opt} tile {tile}")
        assert_occ_consistent(r)
    with pytest.raises(ValueError, match="tile"):
        render(scene("conference"), 8, 8, optimizations="packet", packet_tile=5)


def test_result_fields_and_stats() -> None:
    r = render(scene("office"), 20, 12, order="morton", optimizations="all", threads=1, stats=True)
    assert r.counted
    h, w = 12, 20
    assert r.image.shape == (h, w, 3) and r.image.dtype == np.float32
    assert r.triangle.shape == (h, w)
    for f in ("primary", "shadow", "secondary"):
        assert getattr(r, f).shape == (h, w, 3)
    for f in ("shadow_rays", "secondary_rays", "occ_hits"):
        assert getattr(r, f).shape == (h, w)
    s = r.stats
    assert s["primary_rays"] == w * h
    assert s["shadow_rays"] == int(r.shadow_rays.sum())
    assert s["secondary_rays"] == int(r.secondary_rays.sum())
    assert s["rays"] == s["primary_rays"] + s["shadow_rays"] + s["secondary_rays"]
    assert s["primary_steps"] == int(r.primary_steps.sum())
    assert s["shadow_steps"] == int(r.shadow_steps.sum())
    assert s["secondary_steps"] == int(r.secondary_steps.sum())
    assert s["occ_hits"] == int(r.occ_hits.sum())
    assert s["occ_hit_rate"] == pytest.approx(s["occ_hits"] / s["shadow_rays"])
    np.testing.assert_array_equal(r.total_steps, r.primary_steps + r.shadow_steps + r.secondary_steps)
    # Primary triangles are the closest hits of the camera rays.
    o, d = scene("office").camera.rays(w, h)
    np.testing.assert_array_equal(r.triangle.reshape(-1), wtrace.trace(scene_bvh(scene("office")), o, d).triangle)
    # Each pixel has at most (lights) shadow rays per diffuse/mirror hit in its tree.
    assert (r.shadow_rays <= len(scene("office").lights) * (1 + r.secondary_rays)).all()


def test_uncounted_packet_render_says_so_and_draws_the_same() -> None:
    """Without stats the packet passes run uncounted: same image and rays, and no counters pretend otherwise."""
    sc = scene("sibenik")
    counted = render(sc, 40, 24, optimizations="all", threads=1, stats=True)
    fast = render(sc, 40, 24, optimizations="all", threads=1)
    assert counted.counted and not fast.counted
    assert_same_image(fast, counted, "stats on/off")
    np.testing.assert_array_equal(fast.secondary, counted.secondary)
    assert fast.stats["primary_steps"] is None and fast.stats["shadow_steps"] is None
    assert fast.stats["secondary_steps"] == counted.stats["secondary_steps"] > 0
    assert fast.stats["rays"] == counted.stats["rays"]
    for kind in ("primary", "shadow", "total"):
        with pytest.raises(ValueError, match="stats=True"):
            fast.step_map(kind)
    np.testing.assert_array_equal(fast.step_map("secondary"), counted.step_map("secondary"))
    # Without packets every ray is traced one at a time, and counted, whatever stats says.
    assert render(sc, 8, 8, optimizations="thesis", threads=1).counted


def test_packets_run_where_they_pay_and_change_no_pixel(monkeypatch) -> None:
    """``packets_pay``: not on small frames, not on a frame whose neighbouring pixels rarely share a triangle."""
    monkeypatch.undo()  # the real policy
    from wtrace.rendering.renderer import PACKET_MIN_PIXELS, packets_pay

    side = int(np.sqrt(PACKET_MIN_PIXELS))
    sponza, bunny = scene("sponza"), scene("bunny")
    assert not packets_pay(scene_bvh(sponza), sponza.camera, side - 1, side)
    assert packets_pay(scene_bvh(sponza), sponza.camera, side, side)
    # The bunny's dense mesh fills few pixels per triangle at this size: single rays.
    assert not packets_pay(scene_bvh(bunny), bunny.camera, 2 * side, 2 * side)
    # A camera looking away from everything: nothing to hit, packets cost one box test a tile.
    away = Camera(eye=(0.0, 0.0, 50.0), target=(0.0, 0.0, 100.0))
    assert packets_pay(scene_bvh(bunny), away, side, side)
    for name, size in (("sponza", side), ("bunny", 2 * side)):
        r = render(scene(name), size, size, optimizations="all", threads=1, stats=True)
        assert r.packets == (name == "sponza")
        assert_same_image(r, render(scene(name), size, size, optimizations="thesis", threads=1), name)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_misses_return_background_and_depth_zero(name: str) -> None:
    r = rendered(name, 32, "all", 1, None)
    miss = r.triangle < 0
    bg = np.asarray(BG, np.float32)
    if miss.any():
        np.testing.assert_array_equal(bits(r.image[miss]), bits(np.broadcast_to(bg, r.image[miss].shape)))
    assert (r.shadow_rays[miss] == 0).all() and (r.secondary_rays[miss] == 0).all()
    # max_depth=0: no secondary rays, same primary triangles, mirror/glass pixels only keep their local term.
    r0 = rendered(name, 32, "all", 1, None, "hilbert", 0)
    assert r0.secondary_rays.sum() == 0 and r0.secondary_steps.sum() == 0
    np.testing.assert_array_equal(r0.triangle, r.triangle)
    assert np.isfinite(r0.image).all()
    r0n = rendered(name, 32, "none", 2, 5, "hilbert", 0)
    assert_same_image(r0n, r0, f"{name} max_depth=0")


# --------------------------------------------------------------------------- #
# Shadow rays against Embree
# --------------------------------------------------------------------------- #
def shadow_rays_of_primary_hits(sc, size: int):
    """Shadow rays as the kernel builds them, from wtrace.trace's primary hits."""
    o, d = sc.camera.rays(size, size)
    hits = wtrace.trace(scene_bvh(sc), o, d)
    hit = hits.triangle >= 0
    o64, d64 = o[hit].astype(np.float64), d[hit].astype(np.float64)
    p = o64 + hits.t[hit, None].astype(np.float64) * d64
    v = sc.vertices.astype(np.float64)
    f = sc.faces[hits.triangle[hit]]
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    ng = np.cross(b - a, c - a)
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    n = np.where((np.einsum("ij,ij->i", d64, ng) < 0)[:, None], ng, -ng)
    lo, hi = sc.bounds
    eps = 1e-4 * max(float(np.linalg.norm(np.asarray(hi, np.float64) - lo)), 1e-6)
    above = p + eps * n
    origins, dirs, tmax = [], [], []
    for light in sc.lights:
        to_light = np.asarray(light.position, np.float64) - above
        dist = np.linalg.norm(to_light, axis=1)
        ldir = to_light / dist[:, None]
        ok = (dist > eps) & (np.einsum("ij,ij->i", ldir, n) > 0)
        origins.append(above[ok])
        dirs.append(ldir[ok])
        tmax.append(dist[ok] * (1 - 1e-4))
    return (
        np.concatenate(origins).astype(np.float32),
        np.concatenate(dirs).astype(np.float32),
        np.concatenate(tmax).astype(np.float32),
    )


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_shadow_rays_match_embree_occluded(name: str) -> None:
    sc = scene(name)
    o, d, tmax = shadow_rays_of_primary_hits(sc, 64)
    assert len(o) > 100
    bvh = scene_bvh(sc)
    any_hit = wtrace.trace(bvh, o, d, tmax=tmax, any_hit=True)
    closest = wtrace.trace(bvh, o, d, tmax=tmax, optimizations="none")
    ours = any_hit.hit
    # Any-hit and closest-hit agree on "blocked?", and an any-hit blocker lies in (0, tmax].
    np.testing.assert_array_equal(ours, closest.hit)
    assert (any_hit.t[ours] > 0).all() and (any_hit.t[ours] <= tmax[ours]).all()
    assert (closest.t[ours] <= any_hit.t[ours]).all()
    ref = Embree(sc.vertices, sc.faces).occluded(o, d, tmax)
    bad = np.flatnonzero(ours != ref)
    # Prefer exact agreement; tolerate only a handful of rays whose blocker grazes an end of the segment.
    assert len(bad) <= max(2, 1e-3 * len(o)), (
        f"{name}: {len(bad)} of {len(o)} shadow rays disagree with Embree; first {bad[:5].tolist()} "
        f"ours {ours[bad[:5]].tolist()} t {closest.t[bad[:5]].tolist()} tmax {tmax[bad[:5]].tolist()}"
    )
    if len(bad):
        t_block = np.where(ours[bad], closest.t[bad], np.nan)
        near_end = ~ours[bad] | (t_block <= 1e-4 * tmax[bad]) | (t_block >= (1 - 1e-4) * tmax[bad])
        assert near_end.all(), f"{name}: disagreement away from the segment ends: rays {bad.tolist()}"
    assert 0 < ours.sum() < len(o)


# --------------------------------------------------------------------------- #
# Optics
# --------------------------------------------------------------------------- #
def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_optics_reflection_and_snell() -> None:
    rng = np.random.default_rng(7)
    m = 200
    n = _unit(rng.normal(size=(m, 3)))
    d = _unit(rng.normal(size=(m, 3)))
    d = np.where((np.einsum("ij,ij->i", d, n) > 0)[:, None], -d, d)  # d against n
    eta = np.where(rng.random(m) < 0.5, 1 / 1.5, 1.5).astype(np.float32)
    refl, refr, tir = optics(d, n, eta)
    assert refl.shape == (m, 3) and refr.shape == (m, 3) and tir.shape == (m,) and tir.dtype == bool
    cos_i = -np.einsum("ij,ij->i", d, n)
    np.testing.assert_allclose(refl, d + 2 * cos_i[:, None] * n, atol=2e-6)
    np.testing.assert_allclose(np.linalg.norm(refl, axis=1), 1.0, atol=2e-6)
    sin_i = np.sqrt(np.maximum(1 - cos_i**2, 0))
    expect_tir = eta.astype(np.float64) * sin_i > 1
    close = np.abs(eta * sin_i - 1) < 1e-4
    np.testing.assert_array_equal(tir[~close], expect_tir[~close])
    assert tir.any() and (~tir).any()
    ok = ~tir
    t = refr[ok].astype(np.float64)
    dn, nn, en = d[ok], n[ok], eta[ok].astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-5)
    # Snell: sin_t = eta sin_i; t goes through the surface (against n).
    sin_t = np.linalg.norm(np.cross(t, nn), axis=1)
    np.testing.assert_allclose(sin_t, en * sin_i[ok], atol=2e-5)
    assert (np.einsum("ij,ij->i", t, nn) < 0).all()
    # t lies in the plane of d and n, on the same side of n as d.
    np.testing.assert_allclose(np.einsum("ij,ij->i", t, np.cross(dn, nn)), 0.0, atol=2e-5)
    tang_d = dn + cos_i[ok, None] * nn
    tang_t = t - np.einsum("ij,ij->i", t, nn)[:, None] * nn
    assert (np.einsum("ij,ij->i", tang_d, tang_t) >= -1e-6).all()


def test_optics_critical_angle_and_normal_incidence() -> None:
    n = np.array([0.0, 0.0, 1.0])
    crit = np.degrees(np.arcsin(1 / 1.5))  # 41.81 deg, going out of glass
    angles = np.array([0.0, 10.0, 30.0, 41.0, 41.7, 41.9, 45.0, 60.0, 89.0])
    th = np.radians(angles)
    d = np.stack([np.sin(th), np.zeros_like(th), -np.cos(th)], axis=1)
    refl, refr, tir = optics(d, np.tile(n, (len(d), 1)), np.full(len(d), 1.5))
    np.testing.assert_array_equal(tir, angles > crit)
    # Entering glass (eta = 1/1.5) never has TIR, even at grazing incidence.
    _, refr_in, tir_in = optics(d, np.tile(n, (len(d), 1)), np.full(len(d), 1 / 1.5))
    assert not tir_in.any()
    sin_t = np.sin(th) / 1.5
    np.testing.assert_allclose(refr_in[:, 0], sin_t, atol=1e-6)
    np.testing.assert_allclose(refr_in[:, 2], -np.sqrt(1 - sin_t**2), atol=1e-6)
    # Normal incidence passes straight through, both ways; reflection reverses it.
    for eta in (1 / 1.5, 1.5, 1.0):
        rl, rr, t = optics(np.array([[0.0, 0.0, -1.0]]), n[None], np.array([eta]))
        assert not t[0]
        np.testing.assert_allclose(rr[0], [0.0, 0.0, -1.0], atol=1e-7)
        np.testing.assert_allclose(rl[0], [0.0, 0.0, 1.0], atol=1e-7)
    # eta = 1 (no interface) passes any direction unchanged.
    _, rr, t = optics(d, np.tile(n, (len(d), 1)), np.ones(len(d)))
    assert not t.any()
    np.testing.assert_allclose(rr, d, atol=1e-6)
    # Reflection of an oblique ray flips the normal component only.
    np.testing.assert_allclose(refl, d * [1, 1, -1], atol=1e-6)


# --------------------------------------------------------------------------- #
# Hand-built scenes with pixel colours worked out by hand
# --------------------------------------------------------------------------- #
def quad(z: float, half: float):
    """Two triangles covering [-half, half]^2 in the plane z."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]], np.float32)
    return v, np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def make_scene(parts, materials, lights, camera, name="hand") -> Scene:
    verts, faces, mids, nv = [], [], [], 0
    for (v, f), mid in parts:
        verts.append(v)
        faces.append(f + nv)
        mids.append(np.full(len(f), mid, np.int32))
        nv += len(v)
    faces = np.concatenate(faces).astype(np.int32)
    return Scene(
        name=name,
        vertices=np.ascontiguousarray(np.concatenate(verts), np.float32),
        faces=np.ascontiguousarray(faces),
        camera=camera,
        lights=lights,
        materials=materials,
        material_ids=np.concatenate(mids),
        mesh_triangles=len(faces),
    )


def mat(name, kind, color, **kw) -> Material:
    return Material(name=name, kind=kind, color=np.asarray(color, np.float32), **kw)


def light(pos, inten) -> Light:
    return Light(np.asarray(pos, np.float32), np.asarray(inten, np.float32))


EYE = (0.0, 0.0, 5.0)
CAM = Camera(eye=EYE, target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=15.0)  # every pixel sees |x|,|y| < 0.94 at z = 0
RED = (0.9, 0.1, 0.05)


def mirror_scene(inten, with_red=True, reflectivity=1.0) -> Scene:
    mats = [
        mat("mirror", "mirror", (1.0, 1.0, 1.0), reflectivity=reflectivity, specular=0.8, shininess=100.0),
        mat("red", "diffuse", RED, specular=0.0, shininess=8.0),
    ]
    parts = [(quad(0.0, 1.0), 0)]
    if with_red:
        parts.append((quad(10.0, 50.0), 1))  # behind the camera, facing it (-z)
    return make_scene(parts, mats, [light((0.0, 0.0, 8.0), inten)], CAM)


@pytest.mark.parametrize("opt", ["none", "all"])
def test_mirror_reflecting_unlit_red_quad(opt: str) -> None:
    sc = mirror_scene((0.0, 0.0, 0.0))
    r = render(sc, 16, 16, optimizations=opt, threads=1)
    assert set(np.unique(r.triangle)) <= {0, 1} and (r.triangle >= 0).all()
    # Reflectivity 1: no local term at the mirror; the reflected ray sees only the red quad's ambient term.
    expect = np.float32(AMBIENT) * np.asarray(RED, np.float32)
    np.testing.assert_array_equal(bits(r.image), bits(np.broadcast_to(expect, r.image.shape)))
    assert (r.secondary_rays == 1).all()
    assert (r.shadow_rays == 1).all()  # one from the red quad; none from a perfect mirror


def test_mirror_reflecting_lit_red_quad() -> None:
    pos, inten = np.array([0.0, 0.0, 8.0]), np.array([4.0, 3.0, 2.0])
    sc = mirror_scene(inten)
    size = 16
    r = render(sc, size, size, optimizations="all", threads=1)
    # Reflected ray: the camera ray mirrored in z = 0, continued up to the red quad at z = 10.
    o, d = CAM.rays(size, size)
    d = d.astype(np.float64)
    lo, hi = sc.bounds
    eps = 1e-4 * np.linalg.norm(np.asarray(hi, np.float64) - lo)  # the kernel's surface offset
    pm = o + (-o[:, 2:] / d[:, 2:]) * d  # mirror point, z = 0
    pm[:, 2] += eps  # the reflected ray leaves from just above the mirror
    rd = d * [1, 1, -1]
    pr = pm + ((10.0 - pm[:, 2:]) / rd[:, 2:]) * rd  # on the red quad
    nrm = np.array([0.0, 0.0, -1.0])
    above = pr + eps * nrm
    to_l = pos - above
    dist = np.linalg.norm(to_l, axis=1)
    cos = (to_l @ nrm) / dist
    expect = np.asarray(RED) * (AMBIENT + inten[None, :] / dist[:, None] ** 2 * cos[:, None])
    np.testing.assert_allclose(r.image.reshape(-1, 3), expect, rtol=2e-5)
    assert_same_image(render(sc, size, size, optimizations="none", threads=2, strand=3), r, "lit mirror")


def test_mirror_reflecting_background() -> None:
    sc = mirror_scene((1.0, 1.0, 1.0), with_red=False)
    bg = np.asarray(BG, np.float32)
    r = render(sc, 16, 16, optimizations="all", threads=1)
    assert (r.triangle >= 0).all()
    np.testing.assert_array_equal(bits(r.image), bits(np.broadcast_to(bg, r.image.shape)))
    # A custom background too.
    r2 = render(sc, 8, 8, optimizations="none", threads=1, background=(0.25, 0.5, 1.0))
    np.testing.assert_array_equal(r2.image, np.broadcast_to(np.float32([0.25, 0.5, 1.0]), r2.image.shape))
    # Reflectivity 1/2 with no light: half the mirror's ambient term plus half the background.
    half = mirror_scene((0.0, 0.0, 0.0), with_red=False, reflectivity=0.5)
    rh = render(half, 8, 8, optimizations="all", threads=1)
    np.testing.assert_allclose(rh.image, np.broadcast_to(0.5 * AMBIENT * 1.0 + 0.5 * bg, rh.image.shape), rtol=1e-6)
    # max_depth = 0 on a perfect mirror: its local term only, which is zero.
    r0 = render(sc, 16, 16, optimizations="all", max_depth=0, threads=1)
    assert (r0.triangle >= 0).all()
    np.testing.assert_array_equal(r0.image, np.zeros_like(r0.image))
    assert r0.secondary_rays.sum() == 0 and r0.shadow_rays.sum() == 0


def glass_slab_scene() -> Scene:
    mats = [mat("glass", "glass", (1.0, 1.0, 1.0), ior=1.5)]
    parts = [(quad(0.0, 10.0), 0), (quad(-0.5, 10.0), 0)]
    return make_scene(parts, mats, [light((0.0, 5.0, 5.0), (1.0, 1.0, 1.0))], CAM, name="slab")


def schlick(cos, ior=1.5):
    r0 = ((1 - ior) / (1 + ior)) ** 2
    return r0 + (1 - r0) * (1 - np.clip(cos, 0, 1)) ** 5


def test_glass_slab_fresnel() -> None:
    sc = glass_slab_scene()
    size = 12
    o, d = CAM.rays(size, size)
    cos_i = -d[:, 2].astype(np.float64)  # normal +z faces the camera
    R = schlick(cos_i)[:, None]
    bg = np.asarray(BG, np.float64)[None, :]
    # max_depth 1: the front reflection escapes to the background; the refracted ray ends inside the glass.
    r1 = render(sc, size, size, optimizations="all", max_depth=1, threads=1)
    np.testing.assert_allclose(r1.image.reshape(-1, 3), R * bg, rtol=1e-5)
    assert (r1.secondary_rays == 2).all() and r1.shadow_rays.sum() == 0
    # max_depth 2: plus the ray transmitted through both (parallel) faces, exiting at the entry angle.
    r2 = render(sc, size, size, optimizations="all", max_depth=2, threads=1)
    np.testing.assert_allclose(r2.image.reshape(-1, 3), (R + (1 - R) ** 2) * bg, rtol=1e-5)
    assert (r2.secondary_rays == 4).all()
    # max_depth 0: glass has no local term.
    r0 = render(sc, size, size, optimizations="none", max_depth=0, threads=1)
    np.testing.assert_array_equal(r0.image, np.zeros_like(r0.image))
    # Energy: never brighter than the background; switches don't matter.
    r8 = render(sc, size, size, optimizations="all", max_depth=8, threads=1)
    assert (r8.image <= np.float32(BG) * (1 + 1e-6)).all()
    # (Images only: the triangle ids on the quads' shared diagonals hit the seed+PET tie bug, see below.)
    r8n = render(sc, size, size, optimizations="none", max_depth=8, threads=2, strand=5)
    np.testing.assert_array_equal(bits(r8n.image), bits(r8.image))
    np.testing.assert_array_equal(r8n.secondary_rays, r8.secondary_rays)


def two_colour_quad_scene() -> Scene:
    """A quad filling CAM's view: triangle 0 red, triangle 1 green, sharing the diagonal y = x."""
    v, f = quad(0.0, 1.0)
    mats = [mat("red", "diffuse", (1.0, 0.0, 0.0)), mat("green", "diffuse", (0.0, 1.0, 0.0))]
    return make_scene([((v, f[:1]), 0), ((v, f[1:]), 1)], mats, [light(EYE, (1, 1, 1))], CAM)


def test_two_colour_quad_without_seed_and_pet_together() -> None:
    sc = two_colour_quad_scene()
    ref = render(sc, 12, 12, order="scanline", optimizations="none", threads=1)
    assert set(np.unique(ref.triangle)) == {0, 1}
    for opt in ("pet", "seed", "pet,occ,set", "seed,occ,set"):
        assert_same_image(render(sc, 12, 12, order="scanline", optimizations=opt, threads=1), ref, opt)


def test_seed_pet_keep_tie_rule_on_shared_edge() -> None:
    sc = two_colour_quad_scene()
    ref = render(sc, 12, 12, order="scanline", optimizations="none", threads=1)
    for opt in ("pet,seed", "all"):
        r = render(sc, 12, 12, order="scanline", optimizations=opt, threads=1)
        assert_same_image(r, ref, opt)


# --------------------------------------------------------------------------- #
# Bad input
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("opt", ["bogus", "pet,fast", "all,none", ["pet", "x"]])
def test_unknown_optimization_lists_valid(opt) -> None:
    with pytest.raises(ValueError) as e:
        render(scene("bunny"), 4, 4, optimizations=opt, threads=1)
    msg = str(e.value)
    for name in OPTIMIZATIONS:
        assert name in msg
    assert "all" in msg and "none" in msg


@pytest.mark.parametrize("depth", [-1, 9, 100, 2.0, True])
def test_bad_max_depth(depth) -> None:
    with pytest.raises(ValueError, match="max_depth"):
        render(scene("bunny"), 4, 4, max_depth=depth, threads=1)


@pytest.mark.parametrize("kw", [{"threads": 0}, {"threads": -2}, {"strand": 0}, {"order": "zigzag"}])
def test_bad_threads_strand_order(kw) -> None:
    with pytest.raises(ValueError):
        render(scene("bunny"), 4, 4, **kw)


@pytest.mark.parametrize("w,h", [(0, 4), (4, 0), (16385, 1)])
def test_bad_size(w, h) -> None:
    with pytest.raises(ValueError):
        render(scene("bunny"), w, h, threads=1)


def test_too_many_lights() -> None:
    sc = mirror_scene((1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="lights: at most 8"):
        dataclasses.replace(sc, lights=[light((0.0, 0.0, 8.0), (0.1, 0.1, 0.1))] * 9)


def test_sizes_that_cannot_fit_are_refused_up_front(monkeypatch) -> None:
    import wtrace.base.memory as mem

    monkeypatch.setattr(mem, "available_bytes", lambda: 64 * 2**20)  # a 64 MiB machine
    with pytest.raises(MemoryError, match=r"render at 4096x4096 needs about 3\.4 GiB .* 64 MiB is available"):
        render(scene("bunny"), 4096, 4096, threads=1)
    with pytest.raises(MemoryError, match="coherence_map at 4096x4096"):
        wtrace.coherence_map(scene("bunny"), 4096, 4096)
    assert render(scene("bunny"), 64, 64, threads=1).image.shape == (64, 64, 3)  # what fits still runs


# --------------------------------------------------------------------------- #
# Shading that overflows float32 is refused, naming the fields, never drawn as NaN
# --------------------------------------------------------------------------- #
def _brighter(sc: Scene, intensity: float, which: slice = slice(None)) -> Scene:
    import dataclasses

    lights = list(sc.lights)
    lights[which] = [Light(l.position, (intensity,) * 3) for l in lights[which]]
    return dataclasses.replace(sc, lights=lights)


@pytest.mark.parametrize("name, which, opt", [("office", slice(None), "all"), ("bunny", slice(0, 1), "thesis"),
                                              ("bunny", slice(None), "every"), ("office", slice(None), "none")])
def test_overflowing_light_intensity_is_refused_naming_it(name: str, which: slice, opt: str) -> None:
    sc = _brighter(scene(name), 3e38, which)
    with pytest.raises(ValueError, match=r"overflows float32 at [\d,]+ pixels .*Light\.intensity"):
        render(sc, 24, 16, optimizations=opt, threads=1, max_depth=2)


def test_overflowing_specular_is_refused_naming_it() -> None:
    import dataclasses

    sc = scene("office")
    mats = [dataclasses.replace(m, specular=3e38) for m in sc.materials]
    with pytest.raises(ValueError, match=r"specular up to 3e\+38 \(Material\.specular\)"):
        render(dataclasses.replace(sc, materials=mats), 16, 16, threads=1, max_depth=1)


def test_bright_but_finite_shading_is_rendered() -> None:
    """1e30 is bright but far from overflow on office: drawn, finite, and in proportion to the normal light."""
    sc = scene("office")
    base = render(_brighter(sc, 1.0), 16, 16, threads=1, max_depth=0, ambient=0.0, background=(0.0, 0.0, 0.0))
    bright = render(_brighter(sc, 1e30), 16, 16, threads=1, max_depth=0, ambient=0.0, background=(0.0, 0.0, 0.0))
    assert np.isfinite(bright.image).all()
    np.testing.assert_allclose(bright.image, base.image * np.float32(1e30), rtol=1e-5)
