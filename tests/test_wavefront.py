"""The renderer's wavefront pass (the ``sort`` switch): the same image as the depth-first kernel, bit for bit.

Secondary rays traced as a batch per bounce, in pixel order or sorted by
each key, must render the image the depth-first kernel renders (same float
sums in the same order), with the same ray trees (secondary and shadow ray
counts), on every bundled scene (each has mirrors and glass) and a
hand-built mirror and glass pane, with 1 and 2 threads; each batch's hits
must equal Embree's on the same rays.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wtrace
from wtrace.base.optimizations import OPTIMIZATIONS, SORT_KEYS, SWITCHES, Optimizations
from wtrace.geometry.camera import Camera
from wtrace.rendering import wavefront
from wtrace.rendering.renderer import render
from wtrace.scene import Light, Material, Scene, load_scene

from oracles import SCENE_NAMES, Embree, assert_hits_match

KEYS = (None, *SORT_KEYS)  # None: the batches in pixel order


@pytest.fixture(autouse=True)
def packets_everywhere(monkeypatch):
    """Small frames would skip the packet passes (``packets_pay``); run them, so ``packet`` + ``sort`` is covered."""
    monkeypatch.setattr(wtrace.rendering.renderer, "packets_pay", lambda *args: True)


@functools.lru_cache(maxsize=None)
def scene(name: str):
    return load_scene(name)


def bits(image: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(image, np.float32).view(np.uint32)


def assert_same_render(a, b, what: str) -> None:
    np.testing.assert_array_equal(bits(a.image), bits(b.image), err_msg=f"{what}: image bits differ")
    np.testing.assert_array_equal(a.triangle, b.triangle, err_msg=f"{what}: primary triangles differ")
    np.testing.assert_array_equal(bits(a.t), bits(b.t), err_msg=f"{what}: primary distances differ")
    np.testing.assert_array_equal(a.shadow_rays, b.shadow_rays, err_msg=f"{what}: shadow ray counts differ")
    np.testing.assert_array_equal(a.secondary_rays, b.secondary_rays, err_msg=f"{what}: secondary ray counts differ")


def glass_and_mirror_scene() -> Scene:
    """A floor, a mirror behind a glass pane, a wall behind the camera: every pixel's tree has glass and mirror rays."""
    quad = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    floor = np.array([[-10, -2, -10], [10, -2, -10], [10, -2, 10], [-10, -2, 10]], np.float32)
    mirror = np.array([[-3, -2, -4], [3, -2, -4], [3, 3, -4.5], [-3, 3, -4.5]], np.float32)
    pane = np.array([[-1.5, -1.5, -1], [1.5, -1.5, -1.2], [1.5, 1.5, -1], [-1.5, 1.5, -0.8]], np.float32)
    wall = np.array([[-10, -2, 8], [10, -2, 8], [10, 8, 8], [-10, 8, 8]], np.float32)
    verts = np.concatenate([floor, mirror, pane, wall])
    faces = np.concatenate([quad + 4 * k for k in range(4)])
    mats = [Material(name="floor", kind="diffuse", color=np.array([0.7, 0.6, 0.5], np.float32)),
            Material(name="mirror", kind="mirror", color=np.ones(3, np.float32), reflectivity=0.8),
            Material(name="pane", kind="glass", color=np.array([0.9, 0.95, 1.0], np.float32), ior=1.5),
            Material(name="wall", kind="diffuse", color=np.full(3, 0.4, np.float32))]
    cam = Camera(eye=(0.3, 0.5, 4.0), target=(0.0, 0.0, -2.0), up=(0.0, 1.0, 0.0), fov=50.0)
    lights = [Light(np.array([2.0, 6.0, 2.0], np.float32), np.full(3, 30.0, np.float32)),
              Light(np.array([-3.0, 4.0, -2.0], np.float32), np.full(3, 10.0, np.float32))]
    return Scene(name="glass_and_mirror", vertices=verts, faces=faces, camera=cam, lights=lights, materials=mats,
                 material_ids=np.repeat(np.arange(4, dtype=np.int32), 2), mesh_triangles=len(faces))


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_sorted_wavefront_renders_the_depth_first_image(name: str) -> None:
    sc = scene(name)
    ref = render(sc, 32, 32, optimizations="all", threads=1)
    assert ref.stats["secondary_rays"] > 0, f"{name}: no secondary rays to test"
    for key in KEYS:
        for opt, threads, strand in (("every", 1, None), ("sort", 2, 7), ("pet,seed,occ,set,sort", 2, None)):
            r = render(sc, 32, 32, optimizations=opt, threads=threads, strand=strand, sort_key=key)
            assert_same_render(r, ref, f"{name} {opt} sort_key={key} threads={threads}")
            assert sum(r.wavefront["rays"]) == ref.stats["secondary_rays"]
            assert (r.occ_hits <= r.shadow_rays).all()


def test_hand_built_mirror_and_glass_pane() -> None:
    sc = glass_and_mirror_scene()
    for max_depth in (0, 1, 2, 5):
        ref = render(sc, 40, 30, optimizations="none", max_depth=max_depth, threads=1)
        if max_depth >= 2:
            assert ref.stats["secondary_rays"] > 40 * 30, "the pane should send two rays from most of its pixels"
        for key in KEYS:
            for occ_cache in ("triangle", "leaf"):
                r = render(sc, 40, 30, optimizations="every", max_depth=max_depth, threads=2, sort_key=key,
                           occ_cache=occ_cache)
                assert_same_render(r, ref, f"max_depth={max_depth} sort_key={key} occ_cache={occ_cache}")
        assert len(r.wavefront["rays"]) <= max_depth


def test_counters_do_not_depend_on_the_thread_count() -> None:
    sc = scene("sponza")
    one = render(sc, 32, 32, optimizations="every", threads=1, strand=9, stats=True)
    two = render(sc, 32, 32, optimizations="every", threads=2, strand=9, stats=True)
    assert_same_render(one, two, "threads")
    for name in ("primary", "shadow", "secondary", "occ_hits"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)


@pytest.fixture
def kept_batches(monkeypatch):
    """Make the renderer's wavefront pass keep each bounce's rays and answers."""
    passes = wavefront.secondary_passes
    monkeypatch.setattr(wavefront, "secondary_passes", lambda *a, **k: passes(*a, keep_rays=True, **k))


def test_wavefront_hits_equal_embree_and_every_order(kept_batches) -> None:
    sc = scene("conference")
    emb = Embree(sc.vertices, sc.faces)
    base = render(sc, 48, 48, optimizations="every", sort_key=None, threads=1).wavefront["batches"]
    assert len(base) >= 2
    for depth, b in enumerate(base, start=1):
        np.testing.assert_array_equal(b["order"], np.arange(len(b["org"])))
        t_ref, id_ref, _, _ = emb.closest(b["org"], b["dir"])
        t = np.where(b["triangle"] >= 0, b["t"], np.inf)
        assert_hits_match(t, b["triangle"], t_ref, id_ref, sc.vertices, sc.faces, b["org"], b["dir"],
                          what=f"wavefront depth {depth}")
    for key in SORT_KEYS:
        batches = render(sc, 48, 48, optimizations="every", sort_key=key, threads=1).wavefront["batches"]
        assert len(batches) == len(base)
        for b, ref in zip(batches, base):
            assert sorted(b["order"].tolist()) == list(range(len(ref["org"]))), f"{key}: not a permutation"
            for field in ("org", "dir", "triangle", "t"):
                np.testing.assert_array_equal(b[field], ref[field], err_msg=f"{key}: {field}")
        assert any((b["order"] != np.arange(len(b["order"]))).any() for b in batches), f"{key} sorted nothing"


def test_sort_switch_is_not_in_all() -> None:
    assert "sort" in SWITCHES and "sort" not in OPTIMIZATIONS
    assert not Optimizations.all().sort and Optimizations.every().sort
    assert Optimizations.parse("every") == Optimizations.all().replace(sort=True)
    assert str(Optimizations.every()) == "every" and str(Optimizations.parse("pet,sort")) == "pet+sort"
    for text in ("every", "sort", "all", "wide,sort"):
        assert Optimizations.parse(str(Optimizations.parse(text))) == Optimizations.parse(text)
    with pytest.raises(TypeError, match="Optimizations.sort"):
        Optimizations(sort=1)


@pytest.mark.parametrize("key", ["hilbert", "", "Direction", 1, True, ["morton"]])
def test_bad_sort_key_is_refused(key) -> None:
    with pytest.raises(ValueError, match="unknown sort_key"):
        render(scene("office"), 4, 4, optimizations="every", sort_key=key)
    with pytest.raises(ValueError, match="unknown sort_key"):  # refused even when the switch is off
        render(scene("office"), 4, 4, optimizations="all", sort_key=key)


def test_a_wavefront_that_cannot_fit_is_refused(monkeypatch) -> None:
    """The pass's bounce-ray slots and batches are checked against the memory left, with the numbers in the message."""
    import wtrace.base.memory as mem

    sc = scene("sponza")
    asked: list[int] = []

    def available() -> int:  # the frame's own check passes; then 300 kB are left, less than 8,192 slots of 48 B
        asked.append(1)
        return 2**40 if len(asked) == 1 else 300_000

    monkeypatch.setattr(mem, "available_bytes", available)
    with pytest.raises(MemoryError, match=r"wavefront pass \(sort\), 8,192 bounce-ray slots needs .* \(48 B per slot\)"):
        render(sc, 64, 64, optimizations="every", threads=1)
    asked.clear()
    assert render(sc, 64, 64, optimizations="all", threads=1).image.shape == (64, 64, 3)  # no pass, no refusal
