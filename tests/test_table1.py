"""Tests for wtrace.study.table1: the thesis's Table 1 (scanline vs Hilbert coherence)."""

from __future__ import annotations

import csv
import functools

import numpy as np
import pytest

from wtrace.geometry.camera import Camera
from wtrace.study.coherence import coherence_map
from wtrace.scene import load_scene
from wtrace.output.table1 import write
from wtrace.study.table1 import THESIS, THESIS_PIXELS, Row, bare_mesh, gain, jittered_poses, markdown, table1

SCENES = ["bunny", "sibenik"]
SIZE = 64
POSES = 2


@functools.lru_cache(maxsize=None)
def scene(name: str):
    """The bare mesh Table 1 traces by default."""
    return bare_mesh(load_scene(name))


@pytest.fixture(scope="module")
def rows() -> list[Row]:
    return table1(scenes=SCENES, size=SIZE, poses=POSES, progress=False)


def test_rows_match_coherence_maps(rows) -> None:
    assert [r.scene for r in rows] == SCENES
    for r in rows:
        sc = scene(r.scene)
        assert r.triangles == sc.triangle_count
        assert r.pixels == SIZE * SIZE
        for order in ("scanline", "hilbert"):
            ref = coherence_map(sc, SIZE, SIZE, order)
            assert getattr(r, order) == ref.count, order
            assert getattr(r, f"{order}_hits") == ref.hit_count, order
            m = r.maps[order]
            assert m.order == order and m.width == SIZE and m.height == SIZE
            np.testing.assert_array_equal(m.same, ref.same)
            np.testing.assert_array_equal(m.triangle, ref.triangle)
        assert r.coherence == pytest.approx(100.0 * r.hilbert / r.pixels)
        assert r.gain == pytest.approx(100.0 * (r.hilbert - r.scanline) / r.scanline)


def test_pose_rows_recomputed(rows) -> None:
    from wtrace.study import table1 as t1
    for r in rows:
        sc = scene(r.scene)
        assert len(r.poses) == POSES
        # Recompute the poses: seeded candidates, skipping degenerate views where table1 does.
        expected, rejected = [], 0
        for cam in jittered_poses(sc.camera, 5 * POSES, seed=0):
            if len(expected) == POSES:
                break
            scan = coherence_map(sc, SIZE, SIZE, "scanline", camera=cam)
            if t1.degenerate_view(scan.triangle):
                rejected += 1
                continue
            h = coherence_map(sc, SIZE, SIZE, "hilbert", camera=cam).count
            expected.append((100.0 * h / (SIZE * SIZE), gain(scan.count, h)))
        assert r.rejected_poses == rejected
        for (coh, g), (ecoh, eg) in zip(r.poses, expected):
            assert coh == pytest.approx(ecoh)
            assert g == pytest.approx(eg)
        d = r.as_dict()
        cohs = [p[0] for p in r.poses]
        gains = [p[1] for p in r.poses]
        assert d["poses"] == POSES
        assert d["pose_coherence_min"] == pytest.approx(round(min(cohs), 2))
        assert d["pose_coherence_max"] == pytest.approx(round(max(cohs), 2))
        assert d["pose_gain_median"] == pytest.approx(round(float(np.median(gains)), 2))
        assert d["pose_gain_positive"] == sum(g > 0 for g in gains)


def test_gain_formula() -> None:
    assert gain(100, 110) == pytest.approx(10.0)
    assert gain(200, 150) == pytest.approx(-25.0)
    assert gain(5, 5) == 0.0
    assert np.isnan(gain(0, 10))


def test_thesis_recomputed_gains() -> None:
    expected = {"bunny": -0.1, "conference": 0.6, "sibenik": 6.2, "office": -1.8, "sponza": 3.7}
    assert list(THESIS) == list(expected)
    assert THESIS_PIXELS == 256 * 256
    for name, (s, h, coh, printed) in THESIS.items():
        assert round(gain(s, h), 1) == expected[name], name
        # The printed gain is the recomputed one divided by ten (to print precision).
        assert abs(printed - gain(s, h) / 10) <= 0.051, name
        # The printed coherence is the Hilbert count over the pixels (to the printed integer, within 1%).
        assert abs(coh - 100.0 * h / THESIS_PIXELS) <= 1.0, name


def test_markdown_has_thesis_and_recomputed_figures(rows) -> None:
    md = markdown(rows)
    lines = md.splitlines()
    assert lines[0].startswith("| scene |")
    for r in rows:
        s, h, coh, printed = THESIS[r.scene]
        line = next(l for l in lines if l.startswith(f"| {r.scene} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[2] == str(r.scanline) and cells[3] == str(r.hilbert)
        assert cells[4] == f"{r.coherence:.1f}%"
        assert cells[5] == f"{r.gain:+.1f}%"
        assert cells[6] == str(s) and cells[7] == str(h)
        assert cells[8] == f"{coh:.0f}%"  # printed coherence
        assert cells[9] == f"{printed:.1f}%"  # printed gain
        assert cells[10] == f"{gain(s, h):+.1f}%"  # recomputed
    assert "| bunny |" in md and "94%" in md and "-0.1%" in md
    assert "| sibenik |" in md and "62%" in md and "0.6%" in md and "+6.2%" in md
    assert "Camera sensitivity" in md
    # Without poses there is no sensitivity table.
    bare = [Row(r.scene, r.triangles, r.pixels, r.scanline, r.hilbert, r.scanline_hits, r.hilbert_hits) for r in rows]
    assert "Camera sensitivity" not in markdown(bare)


def test_unknown_scene_row_in_markdown() -> None:
    r = Row("custom", 10, 100, 50, 60, 40, 45)
    md = markdown([r])
    assert "| custom |" in md and "- | - | - | - | -" in md
    d = r.as_dict()
    assert "thesis_scanline" not in d and d["hilbert_gain_pct"] == pytest.approx(20.0)


def test_write_files(rows, tmp_path) -> None:
    import wtrace.output.gl as gl

    out = tmp_path / "t1"
    written = write(rows, out)
    md, cs = out / "table1.md", out / "table1.csv"
    assert md in written and cs in written
    assert md.read_text() == markdown(rows) + "\n"
    with open(cs, newline="") as f:
        data = list(csv.DictReader(f))
    assert [d["scene"] for d in data] == SCENES
    must = {
        "scene", "triangles", "pixels", "scanline", "hilbert", "coherence_pct", "hilbert_gain_pct",
        "scanline_hits_only", "hilbert_hits_only", "thesis_scanline", "thesis_hilbert",
        "thesis_coherence_printed_pct", "thesis_gain_printed_pct", "thesis_gain_recomputed_pct",
        "poses", "pose_coherence_min", "pose_coherence_median", "pose_coherence_max",
        "pose_gain_min", "pose_gain_median", "pose_gain_max", "pose_gain_positive",
    }  # fmt: skip
    assert must <= set(data[0])
    for d, r in zip(data, rows):
        assert int(d["scanline"]) == r.scanline and int(d["hilbert"]) == r.hilbert
        assert int(d["pixels"]) == SIZE * SIZE and int(d["triangles"]) == r.triangles
        assert float(d["coherence_pct"]) == pytest.approx(r.coherence, abs=0.006)
        assert float(d["hilbert_gain_pct"]) == pytest.approx(r.gain, abs=0.006)
        assert float(d["thesis_gain_recomputed_pct"]) == pytest.approx(gain(*THESIS[r.scene][:2]), abs=0.006)
        assert int(d["poses"]) == POSES
        assert int(d["rejected_poses"]) == r.rejected_poses
        assert d["spheres"] == "0"
    for r in rows:
        for order in ("scanline", "hilbert"):
            npz = out / f"{r.scene}_{order}.npz"
            assert npz in written
            with np.load(npz) as z:
                np.testing.assert_array_equal(z["same"], r.maps[order].same)
                assert str(z["scene"]) == r.scene and str(z["order"]) == order and str(z["kind"]) == "coherence"
                assert int(z["width"]) == SIZE and int(z["strand"]) == SIZE * SIZE
                np.testing.assert_allclose(z["camera_eye"], scene(r.scene).camera.eye)
            if gl.rendering_available():
                assert out / f"{r.scene}_{order}.png" in written
    assert all(p.is_file() for p in written)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_write_figures(rows, tmp_path) -> None:
    """One thesis-style figure per scene (scanline | Hilbert, counts in the titles) and one grid of all."""
    import wtrace.output.gl as gl

    if not gl.rendering_available():
        pytest.skip("no off-screen rendering")
    from wtrace.output import viz
    out = tmp_path / "fig"
    written = write(rows, out)
    s = max(1, 256 // SIZE)
    t, m = viz.TITLE_PX, SIZE * s
    for r in rows:
        path = out / f"{r.scene}_table1.png"
        assert path in written
        png = viz.read_png(path)[..., :3]
        assert png.shape == (t + m + viz.LEGEND_PX, 2 * m, 3)
        for j, order in enumerate(("scanline", "hilbert")):
            expected = np.kron(viz.coherence_rgb(r.maps[order].same), np.ones((s, s, 1), np.uint8))
            np.testing.assert_array_equal(png[t : t + m, j * m : (j + 1) * m], expected, err_msg=order)
    grid = viz.read_png(out / "table1_grid.png")[..., :3]
    assert grid.shape == (len(rows) * (t + m) + viz.LEGEND_PX, 2 * m, 3)
    from wtrace.output.table1 import figure_titles

    assert figure_titles(rows[0])[1] == (
        f"{rows[0].scene} · hilbert · {rows[0].hilbert}/{SIZE * SIZE} ({100 * rows[0].hilbert / SIZE**2:.1f}%)"
    )


def test_bare_mesh_drops_only_the_spheres() -> None:
    full = load_scene("bunny")
    bare = bare_mesh(full)
    assert full.triangle_count > full.mesh_triangles  # the descriptor appends spheres
    assert bare.triangle_count == full.mesh_triangles
    np.testing.assert_array_equal(bare.faces, full.faces[: full.mesh_triangles])
    np.testing.assert_array_equal(bare.material_ids, full.material_ids[: full.mesh_triangles])
    assert {full.materials[i].kind for i in np.unique(full.material_ids[full.mesh_triangles :])} == {"mirror", "glass"}
    assert bare_mesh(bare) is bare


def test_with_spheres_traces_the_spheres() -> None:
    bare, = table1(scenes=["bunny"], size=32, progress=False)
    full, = table1(scenes=["bunny"], size=32, progress=False, spheres=True)
    n = load_scene("bunny").mesh_triangles
    assert bare.triangles == n and not bare.spheres
    assert full.triangles == load_scene("bunny").triangle_count and full.spheres
    assert (bare.maps["hilbert"].triangle < n).all()  # no sphere triangle in the bare view
    assert (full.maps["hilbert"].triangle >= n).any()  # the spheres are in the frame
    assert full.hilbert == coherence_map(load_scene("bunny"), 32, 32, "hilbert").count
    assert "bare meshes" in markdown([bare]) and "with the mirror and glass spheres" in markdown([full])


def test_threads_do_not_change_rows() -> None:
    one = table1(scenes=["sibenik"], size=24, poses=3, seed=5, threads=1, progress=False)
    two = table1(scenes=["sibenik"], size=24, poses=3, seed=5, threads=2, progress=False)
    assert [r.as_dict() for r in one] == [r.as_dict() for r in two]


@pytest.mark.parametrize("kwargs, exc", [(dict(poses=-1), ValueError), (dict(poses=1.5), TypeError),
                                         (dict(size=0), ValueError), (dict(threads=0), ValueError)])
def test_bad_arguments(kwargs, exc) -> None:
    with pytest.raises(exc, match=next(iter(kwargs))):
        table1(scenes=["bunny"], progress=False, **kwargs)


def test_jittered_poses_seeded() -> None:
    cam = scene("bunny").camera
    a = jittered_poses(cam, 4, seed=3)
    b = jittered_poses(cam, 4, seed=3)
    c = jittered_poses(cam, 4, seed=4)
    assert len(a) == 4 and all(isinstance(p, Camera) for p in a)
    assert a == b
    assert a != c
    assert all(p != cam for p in a)
    assert len({p.eye for p in a}) == 4  # the poses differ from each other
    assert jittered_poses(cam, 0) == []
    dist0 = np.linalg.norm(np.subtract(cam.eye, cam.target))
    for p in a:
        assert p.fov == cam.fov and p.up == cam.up
        d = np.linalg.norm(np.subtract(p.eye, p.target))
        assert 0.8 * dist0 - 1e-9 <= d <= 1.2 * dist0 + 1e-9
        # Orbit: the view direction stays within yaw 25 + pitch 10 degrees of the default.
        v0 = np.subtract(cam.target, cam.eye) / dist0
        v1 = np.subtract(p.target, p.eye) / d
        assert np.degrees(np.arccos(np.clip(v0 @ v1, -1, 1))) <= 25 + 10 + 1e-6
    # The poses change what the camera sees.
    sc = scene("bunny")
    base = coherence_map(sc, 32, 32).triangle
    assert not np.array_equal(coherence_map(sc, 32, 32, camera=a[0]).triangle, base)


def test_table1_without_poses_and_threads() -> None:
    rows = table1(scenes=["office"], size=32, poses=0, threads=2, progress=False)
    assert len(rows) == 1 and rows[0].poses == []
    r = rows[0]
    assert r.scanline == coherence_map(scene("office"), 32, 32, "scanline").count
    assert r.hilbert == coherence_map(scene("office"), 32, 32, "hilbert").count
    assert "pose_gain_min" not in r.as_dict()


def test_table1_shows_a_bar_only_when_asked_or_on_a_terminal(capsys) -> None:
    """The progress rule of every long call: off by default when stderr is not a terminal (as under pytest), on when asked."""
    quiet = table1(scenes=["office"], size=16)
    assert capsys.readouterr().err == ""
    shown = table1(scenes=["office"], size=16, progress=True)
    assert "table1" in capsys.readouterr().err
    assert [(r.scanline, r.hilbert) for r in shown] == [(r.scanline, r.hilbert) for r in quiet]
