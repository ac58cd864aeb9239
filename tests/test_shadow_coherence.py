"""Tests for wtrace.study.shadow_coherence (shadow-ray coherence and what OCC captures of it), the
``occ_cache`` / ``shadow_order`` switches of the shadow strands and of ``render``, the
``wtrace coherence --shadow`` command and ``viz.shadow_coherence_plot``.

Oracles: a numpy recount from the returned occluder ids in the returned order, a hand-built
scene whose counts are worked out by hand, and the switch-free answers (blocked rays, images)
that every switch must reproduce bit for bit.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

import wtrace
from wtrace.output import viz
from wtrace.geometry.camera import Camera
from wtrace.app.cli import main
from wtrace.accel.device import leaf_ranges, scene_bvh
from wtrace.rendering.renderer import render
from wtrace.scene import Light, Material, Scene, load_scene
from wtrace.study.shadow_coherence import OCC_CODES, ShadowCoherenceResult, shadow_coherence_map
from wtrace.tracing.shadows import light_space_key, light_space_order, octahedral, shadow_rays, trace_shadow_strands

from oracles import SCENE_NAMES

COMBOS = list(itertools.product(("triangle", "leaf"), ("pixel", "light")))


@functools.lru_cache(maxsize=None)
def scene(name: str):
    return load_scene(name)


def recount(r: ShadowCoherenceResult) -> tuple[int, np.ndarray]:
    """Coherent shadow rays from the returned occluder ids along the returned sequence (numpy only)."""
    occ = r.occluder.reshape(-1)[r.sequence]
    same = np.zeros(len(occ), bool)
    same[1:] = occ[1:] == occ[:-1]
    same[np.arange(0, len(occ), r.strand)] = False
    return int(same.sum()), same


def assert_consistent(r: ShadowCoherenceResult) -> None:
    h, w = r.height, r.width
    for a in (r.sends, r.same, r.occluder, r.blocked, r.occ, r.nodes, r.leaves, r.tests):
        assert a.shape == (h, w)
    # The sequence: every sending pixel once, in pixel order.
    flat = r.order_xy[:, 1] * w + r.order_xy[:, 0]
    np.testing.assert_array_equal(r.sequence, flat[r.sends.reshape(-1)[flat]])
    assert r.rays == len(r.sequence) == int(r.sends.sum())
    count, same = recount(r)
    assert r.count == count
    np.testing.assert_array_equal(r.same.reshape(-1)[r.sequence], same)
    assert not r.same[~r.sends].any() and not r.blocked[~r.sends].any() and (r.occluder[~r.sends] == -1).all()
    np.testing.assert_array_equal(r.blocked, r.occluder >= 0)
    assert r.fraction == pytest.approx(count / r.rays if r.rays else 0.0)
    # OCC outcomes: every ray one code; every blocked ray a hit or one of the two misses.
    assert ((r.occ == -1) == ~r.sends).all() and set(np.unique(r.occ)) <= set(OCC_CODES.values())
    assert r.occ_hits + r.miss_after_unblocked + r.miss_changed == r.blocked_count
    assert ((r.occ == 0) == (r.sends & ~r.blocked)).all()
    # The cache is empty after an unblocked ray and at a strand's start: along the tracing
    # order, exactly those blocked rays are the "previous ray unblocked" misses.
    b = r.blocked.reshape(-1)[r.sequence][r.trace_order]
    empty = np.ones(len(b), bool)
    empty[1:] = ~b[:-1]
    empty[np.arange(0, len(b), r.strand)] = True
    code = r.occ.reshape(-1)[r.sequence][r.trace_order]
    np.testing.assert_array_equal(code == 2, b & empty)
    assert (r.tests[r.occ == 1] >= 1).all() and (r.nodes[r.occ == 1] == 0).all()


# --------------------------------------------------------------------------- #
# Switches never change an answer
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("name", SCENE_NAMES)
def test_every_switch_gives_the_same_answers_on_every_scene(name: str) -> None:
    sc = scene(name)
    for light in sorted({0, len(sc.lights) - 1}):
        base = shadow_coherence_map(sc, 32, 32, "hilbert", light, occ_cache="triangle", shadow_order="pixel")
        assert_consistent(base)
        strand = max(1, base.rays // 4)
        for (cache, order), threads in itertools.product(COMBOS, (1, 2)):
            r = shadow_coherence_map(sc, 32, 32, "hilbert", light, occ_cache=cache, shadow_order=order,
                                     threads=threads, strand=strand if threads == 2 else None)
            assert_consistent(r)
            for key in ("sends", "blocked", "occluder"):
                np.testing.assert_array_equal(getattr(r, key), getattr(base, key), err_msg=f"{key} {cache} {order}")
            if threads == 2:  # counters depend on the strands, never on the threads
                one = shadow_coherence_map(sc, 32, 32, "hilbert", light, occ_cache=cache, shadow_order=order,
                                           strand=strand)
                for key in ("same", "occ", "nodes", "leaves", "tests"):
                    np.testing.assert_array_equal(getattr(r, key), getattr(one, key), err_msg=key)
            else:
                np.testing.assert_array_equal(r.same, base.same)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_render_occ_cache_leaf_is_bit_identical(name: str) -> None:
    sc = scene(name)
    ref = render(sc, 24, 24, optimizations="none", threads=1)
    for (opt, cache), threads in itertools.product((("thesis", "triangle"), ("thesis", "leaf"), ("all", "leaf")), (1, 2)):
        r = render(sc, 24, 24, optimizations=opt, threads=threads, occ_cache=cache)
        np.testing.assert_array_equal(r.image.view(np.uint32), ref.image.view(np.uint32),
                                      err_msg=f"{opt} {cache} {threads}")
        np.testing.assert_array_equal(r.shadow_rays, ref.shadow_rays)


def test_leaf_cache_answers_at_least_what_the_triangle_cache_does() -> None:
    sc = scene("sponza")
    tri = shadow_coherence_map(sc, 48, 48, "scanline", 0, occ_cache="triangle")
    leaf = shadow_coherence_map(sc, 48, 48, "scanline", 0, occ_cache="leaf")
    # In pixel order with SET the leaf cache re-tests a superset, so it answers every ray the
    # triangle cache answers until the two keep different occluders; overall it answers more.
    assert leaf.occ_hits > tri.occ_hits
    assert leaf.miss_after_unblocked == tri.miss_after_unblocked  # the same rays leave the cache empty
    bvh = scene_bvh(sc)
    rng = leaf_ranges(bvh, None)
    assert rng.shape == (len(bvh.prim_idx), 2) and (rng[:, 1] >= 1).all() and (rng[:, 1] <= bvh.config.leaf_size).all()
    slot = np.arange(len(rng))
    assert ((rng[:, 0] <= slot) & (slot < rng[:, 0] + rng[:, 1])).all()


def test_light_space_order_is_a_permutation_sorted_on_the_octahedral_map() -> None:
    rng = np.random.default_rng(3)
    d = rng.normal(size=(500, 3)).astype(np.float32)
    uv = octahedral(d)
    assert uv.shape == (500, 2) and (uv >= 0).all() and (uv <= 1).all()
    # The poles and the equator land where the map puts them.
    np.testing.assert_allclose(octahedral(np.array([[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]])),
                               [[0.5, 0.5], [1.0, 1.0], [1.0, 0.5]])
    p = light_space_order(d)
    np.testing.assert_array_equal(np.sort(p), np.arange(500))
    e = d.copy()
    e[:20] = np.round(e[:20])  # axis-aligned and diagonal directions: ties and cell edges
    e[20] = 0.0
    for x in (d, e):  # the kernel's key is the numpy reference's
        np.testing.assert_array_equal(light_space_order(x), np.argsort(light_space_key(x), kind="stable"))
    # Consecutive rays in light order point in nearby directions (much nearer than at random).
    u = -d / np.linalg.norm(d, axis=1, keepdims=True)
    step = np.arccos(np.clip((u[p[1:]] * u[p[:-1]]).sum(1), -1, 1)).mean()
    rand = np.arccos(np.clip((u[1:] * u[:-1]).sum(1), -1, 1)).mean()
    assert step < rand / 3


def test_trace_shadow_strands_returns_answers_in_the_given_order() -> None:
    sc = scene("office")
    r = shadow_coherence_map(sc, 32, 32, "scanline", 0)
    bvh = scene_bvh(sc)
    from wtrace.tracing.shadows import shadow_rays
    from wtrace.tracing.closest import trace

    o, d = sc.camera.rays(32, 32)
    hits = trace(bvh, o, d)
    so, sd, st = shadow_rays(sc, d, hits, 0)
    ok = ~np.isnan(so[:, 0])
    a = trace_shadow_strands(bvh, so[ok], sd[ok], st[ok], shadow_order="pixel")
    b = trace_shadow_strands(bvh, so[ok], sd[ok], st[ok], shadow_order="light", occ_cache="leaf")
    np.testing.assert_array_equal(a.blocked, b.blocked)
    np.testing.assert_array_equal(a.blocked, r.blocked.reshape(-1)[ok])
    np.testing.assert_array_equal(np.sort(b.order), np.arange(int(ok.sum())))
    assert b.seconds > 0 and b.shadow_order == "light" and b.occ_cache == "leaf"


# --------------------------------------------------------------------------- #
# A hand-built scene: one big triangle shadows the left half of the image
# --------------------------------------------------------------------------- #
def half_shadow_scene() -> Scene:
    """A floor (2 triangles, z = 0) seen from z = 5; one triangle at z = 10, behind the camera, covers
    x <= 0 (|y| <= 100 + x) and shadows the floor's x < 0 half from a light at (0, 0, 1000)."""
    v = np.array([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0],
                  [0, -100, 10], [0, 100, 10], [-100, 0, 10]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]], np.int32)
    cam = Camera(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=15.0)
    mat = Material(name="grey", kind="diffuse", color=np.array([0.5, 0.5, 0.5], np.float32))
    light = Light(np.array([0.0, 0.0, 1000.0], np.float32), np.array([1e6, 1e6, 1e6], np.float32))
    return Scene(name="half_shadow", vertices=v, faces=f, camera=cam, lights=[light], materials=[mat],
                 material_ids=np.zeros(3, np.int32), mesh_triangles=3)


def test_half_shadow_scene_counts_by_hand() -> None:
    sc = half_shadow_scene()
    n = 16
    r = shadow_coherence_map(sc, n, n, "scanline", 0, optimizations="thesis")
    assert_consistent(r)
    # Every pixel sees the floor and sends a ray; columns 0..7 (x < 0) are blocked by triangle 2.
    assert r.sends.all() and r.rays == n * n
    expect = np.where(np.arange(n) < n // 2, 2, -1)
    np.testing.assert_array_equal(r.occluder, np.broadcast_to(expect, (n, n)))
    # Scanline: each row is 8 blocked then 8 free rays, 7 + 7 coherent; the row change
    # (free -> blocked) and the first ray are not: 16 * 14 = 224.
    assert r.count == 224 and r.same_occluder_count == 16 * 7
    assert r.blocked_count == 128 and r.blocked_fraction == 0.5
    # OCC: the first blocked ray of each row follows a free ray (cache empty), the other 7 are answered.
    assert (r.occ_hits, r.miss_after_unblocked, r.miss_changed) == (16 * 7, 16, 0)
    assert r.occ_hit_rate == pytest.approx(112 / 256)
    # Serpentine: the rows alternate direction, so each row change joins two free or two
    # blocked rays: 224 + 15 coherent.  OCC misses the blocked run of row 0 and of every
    # right-to-left row (1, 3, ..., 15: it follows that row's free run), 1 + 8 misses.
    s = shadow_coherence_map(sc, n, n, "serpentine", 0, optimizations="thesis")
    assert s.count == 239
    assert (s.occ_hits, s.miss_after_unblocked, s.miss_changed) == (128 - 9, 9, 0)
    # Without OCC nothing is answered; the coherence does not change.
    off = shadow_coherence_map(sc, n, n, "scanline", 0, optimizations="pet,set", occ_cache="leaf", shadow_order="light")
    assert off.count == 224 and off.occ_hits == 0 and off.miss_after_unblocked + off.miss_changed == 128


def test_half_shadow_plot_colours() -> None:
    sc = half_shadow_scene()
    r = shadow_coherence_map(sc, 16, 16, "scanline", 0)
    p = viz.shadow_coherence_plot(r)
    img = p.screenshot(None, return_img=True)[..., :3]
    p.close()
    scale = 256 // 16
    top = viz.TITLE_PX

    def at(row: int, col: int) -> tuple:
        return tuple(int(c) for c in img[top + row * scale + scale // 2, col * scale + scale // 2])

    assert at(5, 3) == viz.SHADOW_LEGEND[0][1]  # blocked by the same occluder
    assert at(5, 12) == viz.SHADOW_LEGEND[1][1]  # unblocked after unblocked
    assert at(5, 0) == (0, 0, 0)  # the row's first ray follows a free one
    q = viz.shadow_coherence_plot(r, "occ")
    occ = q.screenshot(None, return_img=True)[..., :3]
    q.close()

    def pick(row: int, col: int) -> tuple:
        return tuple(int(c) for c in occ[top + row * scale + scale // 2, col * scale + scale // 2])

    assert pick(5, 3) == viz.OCC_LEGEND[1][1] and pick(5, 0) == viz.OCC_LEGEND[2][1] and pick(5, 12) == (0, 0, 0)


# --------------------------------------------------------------------------- #
# Bad input and the command line
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("kw,match", [
    (dict(light=2), "light 2 is out of range"),
    (dict(light=-1), "out of range"),
    (dict(occ_cache="bvh"), "unknown occ_cache 'bvh'; valid: triangle, leaf"),
    (dict(shadow_order="random"), "unknown shadow_order 'random'; valid: pixel, light"),
])
def test_bad_input_is_a_clear_value_error(kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        shadow_coherence_map(scene("sponza"), 8, 8, **kw)


@pytest.mark.parametrize("light", [1.0, 0.0, True, "0", None, np.float32(1)], ids=repr)
def test_a_light_that_is_not_an_int_is_a_type_error_saying_so(light) -> None:
    """``light=1.0`` is not "out of range" (light 1 exists): the index must be an int."""
    sc = scene("sponza")
    assert len(sc.lights) >= 2
    with pytest.raises(TypeError, match=r"light must be an int index into scene\.lights, got "):
        shadow_coherence_map(sc, 8, 8, light=light)
    o, d = sc.camera.rays(4, 4)
    with pytest.raises(TypeError, match=r"light must be an int index"):
        shadow_rays(sc, d, wtrace.trace(scene_bvh(sc), o, d), light=light)


def test_bad_switch_values_elsewhere() -> None:
    z = np.zeros((1, 3), np.float32)
    with pytest.raises(ValueError, match="unknown occ_cache"):
        trace_shadow_strands(scene_bvh(scene("bunny")), z, z + 1, np.ones(1, np.float32), occ_cache="leaves")
    with pytest.raises(ValueError, match="unknown shadow_order"):
        trace_shadow_strands(scene_bvh(scene("bunny")), z, z + 1, np.ones(1, np.float32), shadow_order="hilbert")
    with pytest.raises(ValueError, match="unknown occ_cache"):
        render(scene("bunny"), 8, 8, occ_cache="tri")


def test_cli_shadow_writes_outputs(capsys, tmp_path) -> None:
    out = tmp_path / "sh"
    assert main(["coherence", "sponza", "--shadow", "1", "--size", "32", "--order", "hilbert",
                 "--occ-cache", "leaf", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    ref = shadow_coherence_map("sponza", 32, 32, "hilbert", 1, occ_cache="leaf")
    assert f"{ref.count} / {ref.rays} shadow rays coherent" in text and "light 1" in text
    npz, png = out / "sponza_hilbert_shadow1.npz", out / "sponza_hilbert_shadow1.png"
    assert f"wrote {npz}" in text and npz.is_file() and png.is_file()
    with np.load(npz) as z:
        for key in ("same", "occluder", "blocked", "occ", "sends", "sequence"):
            np.testing.assert_array_equal(z[key], getattr(ref, key))
        assert str(z["kind"]) == "shadow_coherence" and int(z["light"]) == 1 and str(z["occ_cache"]) == "leaf"
    assert viz.read_png(png).shape[1] == 2 * 256


@pytest.mark.parametrize("argv", [
    ["coherence", "sponza", "--shadow", "7", "--size", "8"],
    ["coherence", "sponza", "--shadow", "x"],
    ["coherence", "sponza", "--shadow-order", "light"],
    ["coherence", "sponza", "--shadow", "0", "--occ-cache", "bvh"],
])
def test_cli_bad_shadow_is_one_line_exit_2(capsys, argv) -> None:
    try:
        code = main(argv)
    except SystemExit as e:  # argparse usage errors
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err
    if "7" in argv:
        assert "light 7 is out of range" in err
