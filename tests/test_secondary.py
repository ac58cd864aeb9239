"""Secondary-ray coherence: batches of one bounce, pixel order and sorted, against Embree and hand geometry."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wtrace
from wtrace.geometry.camera import Camera
from wtrace.rendering.renderer import render
from wtrace.scene import Light, Material, Scene, load_scene
from wtrace.study.secondary import SORT_KEYS, SecondaryCoherenceResult, secondary_coherence_map, sort_rays

from oracles import Embree, assert_hits_match

SIZE = 48


@functools.lru_cache(maxsize=None)
def conference():
    return load_scene("conference")  # mirrors and glass: depth-2 rays and refraction


@functools.lru_cache(maxsize=None)
def batch(depth: int, sort: str | None, kind: str = "all") -> SecondaryCoherenceResult:
    return secondary_coherence_map(conference(), SIZE, SIZE, depth, kind=kind, sort=sort)


def recount(tri: np.ndarray) -> int:
    """Rays whose triangle equals the previous ray's (a miss is -1), in the given order."""
    return int((tri[1:] == tri[:-1]).sum())


def test_batch_is_the_renderers_secondary_rays() -> None:
    # Per pixel, the rays of every bounce add up to the renderer's own count of secondary rays.
    img = render(conference(), SIZE, SIZE, max_depth=3, optimizations="none")
    per_pixel = np.zeros(SIZE * SIZE, np.int64)
    for depth in (1, 2, 3):
        r = secondary_coherence_map(conference(), SIZE, SIZE, depth, max_depth=3)
        per_pixel += np.bincount(r.pixel, minlength=SIZE * SIZE)
    assert batch(1, None).rays > 0 and batch(2, None).rays > 0
    np.testing.assert_array_equal(per_pixel.reshape(SIZE, SIZE), img.secondary_rays)


@pytest.mark.parametrize("depth", [1, 2])
def test_sorted_equals_unsorted_and_embree(depth: int) -> None:
    base = batch(depth, None)
    np.testing.assert_array_equal(base.trace_order, np.arange(base.rays))
    emb = Embree(conference().vertices, conference().faces)
    t_ref, id_ref, _, _ = emb.closest(base.origins, base.directions)
    assert_hits_match(base.t, base.triangle, t_ref, id_ref, conference().vertices, conference().faces, base.origins,
                      base.directions, what=f"depth {depth}")
    for key in SORT_KEYS:
        r = batch(depth, key)
        inv = np.argsort(r.trace_order)
        assert sorted(r.trace_order.tolist()) == list(range(base.rays))
        for name in ("triangle", "t", "nodes", "pixel", "parent", "ray_kind", "origins", "directions"):
            if name == "nodes":
                continue  # seed makes the counters depend on the order
            np.testing.assert_array_equal(getattr(r, name)[inv], getattr(base, name), err_msg=f"{key} {name}")
        assert r.count == recount(r.triangle)
        np.testing.assert_array_equal(r.same[1:], r.triangle[1:] == r.triangle[:-1])
        assert not r.same[0] and r.sort_seconds > 0.0
    assert base.count == recount(base.triangle)


def test_kinds_split_the_batch() -> None:
    full = batch(1, None)
    refl, refr = batch(1, None, "reflection"), batch(1, None, "refraction")
    assert refl.rays + refr.rays == full.rays and refr.rays > 0 and refl.rays > 0
    assert (refl.ray_kind == 0).all() and (refr.ray_kind == 1).all()
    np.testing.assert_array_equal(refr.triangle, full.triangle[full.ray_kind == 1])
    assert refr.count == recount(refr.triangle)


def test_sort_keys_order() -> None:
    # The keys sort what they say: octants of the direction last for morton, the parent for parent.
    r = batch(1, "parent")
    assert (np.diff(r.parent) >= 0).all()
    base = batch(1, None)
    for p in np.unique(base.parent):  # ties keep pixel order (stable)
        assert (np.diff(r.trace_order[r.parent == p]) > 0).all()
    d = base.directions
    perm = sort_rays(d * 0.0, d, base.parent, "morton", ((0, 0, 0), (1, 1, 1)))  # one origin: octant alone decides
    octant = (d[perm, 0] < 0) * 4 + (d[perm, 1] < 0) * 2 + (d[perm, 2] < 0)
    assert (np.diff(octant) >= 0).all()


def mirror_wall_scene() -> Scene:
    """A mirror (one triangle, at z = 0, facing the camera) and, behind the camera, a wall of two triangles."""
    mirror = np.array([[-4.0, -4.0, 0.0], [4.0, -4.0, 0.0], [0.0, 6.0, 0.0]], np.float32)
    wall = np.array([[-40.0, -40.0, 10.0], [40.0, -40.0, 10.0], [40.0, 40.0, 10.0], [-40.0, 40.0, 10.0]], np.float32)
    verts = np.concatenate([mirror, wall])
    # Wall triangles 1 (below) and 2 (above) meet along the diagonal y = x + 0.06 (corners 3 and 5 raised).
    verts[3, 1] += 0.06
    verts[5, 1] += 0.06
    faces = np.array([[0, 1, 2], [3, 4, 5], [3, 5, 6]], np.int32)
    mats = [Material(name="mirror", kind="mirror", color=np.ones(3, np.float32), reflectivity=1.0),
            Material(name="wall", kind="diffuse", color=np.full(3, 0.5, np.float32))]
    cam = Camera(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=15.0)
    return Scene(name="mirror_wall", vertices=verts, faces=faces, camera=cam,
                 lights=[Light(np.array([0.0, 0.0, 8.0], np.float32), np.ones(3, np.float32))], materials=mats,
                 material_ids=np.array([0, 1, 1], np.int32), mesh_triangles=3)


def test_mirror_facing_a_wall_known_exactly() -> None:
    sc = mirror_wall_scene()
    w = h = 16
    r = secondary_coherence_map(sc, w, h, 1, order="scanline")
    # By hand: each pixel's ray meets the mirror plane z = 0 at p (inside the mirror triangle for every pixel),
    # reflects to (dx, dy, -dz) and meets the wall z = 10 at q = p + (10 / -dz') d'; the wall's triangle is
    # the side of its diagonal from (-40, -40) to (40, 37) that q lies on.
    o, d = sc.camera.rays(w, h)
    o, d = o.astype(np.float64), d.astype(np.float64)
    p = o + d * (-o[:, 2:] / d[:, 2:])
    assert (np.abs(p[:, :2]) < 1.2).all()  # well inside the mirror
    refl = d * np.array([1.0, 1.0, -1.0])
    q = p + refl * ((10.0 - p[:, 2:]) / refl[:, 2:])
    side = q[:, 1] - q[:, 0] - 0.06  # > 0: above the diagonal, triangle 2
    assert np.abs(side).min() > 0.05  # no pixel near the diagonal
    expect = np.where(side > 0, 2, 1)
    assert r.rays == w * h and (r.parent == 0).all() and (r.ray_kind == 0).all()
    np.testing.assert_array_equal(r.pixel, np.arange(w * h))  # scanline: the batch in row-major order
    np.testing.assert_array_equal(r.triangle, expect)
    switches = int((expect[1:] != expect[:-1]).sum())
    # The wall point is q = 3 p (the mirror image of the eye, (0, 0, -5), through p), pixel centres sit on a
    # grid symmetric about x = y, and the diagonal passes 0.06 above its own diagonal: every row but the
    # bottom one starts above it and ends below it (one switch in the row, one to the next row's start),
    # and the bottom row lies wholly below.
    assert switches == (h - 1) + (h - 2)
    assert r.count == w * h - 1 - switches and r.hit_count == r.count
    # One parent triangle: the stable parent sort keeps pixel order.
    s = secondary_coherence_map(sc, w, h, 1, order="scanline", sort="parent")
    np.testing.assert_array_equal(s.trace_order, np.arange(w * h))
    assert s.count == r.count
    # The wall is diffuse: nothing at depth 2.
    empty = secondary_coherence_map(sc, w, h, 2, order="scanline", sort="morton")
    assert empty.rays == 0 and empty.count == 0 and empty.fraction == 0.0
    rays, coherent = r.pixel_counts()
    assert (rays == 1).all() and coherent.sum() == r.count


@pytest.mark.parametrize("kwargs, match", [
    ({"depth": 0}, "depth must be an int >= 1"),
    ({"depth": 5}, "beyond the render's max_depth 4"),
    ({"depth": 2, "max_depth": 1}, "beyond the render's max_depth 1"),
    ({"depth": 1.0}, "depth must be an int"),
    ({"kind": "diffuse"}, "unknown kind 'diffuse'"),
    ({"sort": "hilbert"}, "unknown sort key 'hilbert'"),
    ({"max_depth": 9}, "max_depth must be an int in 0..8"),
])
def test_bad_input(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        secondary_coherence_map(mirror_wall_scene(), 4, 4, **kwargs)
    with pytest.raises(ValueError, match="unknown sort key"):
        sort_rays(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), np.zeros(1, np.int32), "x",
                  ((0, 0, 0), (1, 1, 1)))


def test_exported() -> None:
    assert wtrace.secondary_coherence_map is secondary_coherence_map
    assert wtrace.SecondaryCoherenceResult is SecondaryCoherenceResult


def test_plot_colours() -> None:
    from wtrace import viz

    sc = mirror_wall_scene()
    n = 16
    r = secondary_coherence_map(sc, n, n, 1, order="scanline")
    p = viz.secondary_coherence_plot(r)
    img = p.screenshot(None, return_img=True)[..., :3]
    p.close()
    scale, top = 256 // n, viz.TITLE_PX

    def at(row: int, col: int) -> tuple:
        return tuple(int(c) for c in img[top + row * scale + scale // 2, col * scale + scale // 2])

    same = r.same.reshape(n, n)  # scanline: ray k is pixel k
    for row, col in [(0, 0), (0, 5), (5, 5), (15, 15), (3, 15)]:
        assert at(row, col) == (viz.COHERENT_RGB if same[row, col] else (0, 0, 0)), (row, col)
    assert not same[0, 0] and same[0, 5]
    # Two rays at one pixel, one coherent; a pixel with none.
    rgb = viz.secondary_coherence_rgb(np.array([[2, 0], [1, 1]]), np.array([[1, 0], [0, 1]]))
    assert [tuple(c) for c in rgb.reshape(-1, 3)] == [viz.SECONDARY_LEGEND[1][1], viz.SECONDARY_LEGEND[3][1],
                                                      (0, 0, 0), viz.COHERENT_RGB]
    with pytest.raises(TypeError, match="SecondaryCoherenceResult"):
        viz.secondary_coherence_plot(batch_like_nothing())
    with pytest.raises(ValueError, match="coherent must lie in 0..rays"):
        viz.secondary_coherence_rgb(np.array([[1]]), np.array([[2]]))


def batch_like_nothing():
    return object()


def test_cli_depth_writes_outputs(capsys, tmp_path) -> None:
    from wtrace import viz
    from wtrace.app.cli import main

    out = tmp_path / "sec"
    assert main(["coherence", "conference", "--depth", "2", "--sort", "direction", "--size", "32", "--order",
                 "hilbert", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    ref = secondary_coherence_map("conference", 32, 32, 2, sort="direction")
    assert f"{ref.count} / {ref.rays} rays coherent" in text and "depth 2" in text and "sorted by direction" in text
    npz, png = out / "conference_hilbert_depth2_direction.npz", out / "conference_hilbert_depth2_direction.png"
    assert f"wrote {npz}" in text and npz.is_file() and png.is_file()
    with np.load(npz) as z:
        for key in ("pixel", "triangle", "same", "parent", "trace_order", "origins"):
            np.testing.assert_array_equal(z[key], getattr(ref, key))
        assert str(z["kind"]) == "secondary_coherence" and int(z["depth"]) == 2 and str(z["sort"]) == "direction"
    assert viz.read_png(png).shape[1] == 256
    assert main(["coherence", "conference", "--depth", "1", "--kind", "refraction", "--size", "16"]) == 0
    assert "depth 1 (refraction, pixel order)" in capsys.readouterr().out


@pytest.mark.parametrize("argv, match", [
    (["coherence", "conference", "--depth", "9", "--size", "8"], "expected a bounce in 1..8, got 9"),
    (["coherence", "conference", "--depth", "0"], "expected a bounce in 1..8, got 0"),
    (["coherence", "conference", "--depth", "1", "--sort", "hilbert"], "invalid choice"),
    (["coherence", "conference", "--sort", "morton"], "--sort and --kind need --depth N"),
    (["coherence", "conference", "--depth", "1", "--shadow", "0"], "--depth and --shadow"),
])
def test_cli_bad_depth_is_one_line_exit_2(capsys, argv, match) -> None:
    from wtrace.app.cli import main

    try:
        code = main(argv)
    except SystemExit as e:  # argparse usage errors
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err and match in err
