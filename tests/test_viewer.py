"""Tests for wtrace.app.viewer: ViewerState without a window (picking, one render per
change, coherence derived from the render), the window's keys and clicks, and
the headless / off-screen ``run`` paths (small images; ~15 s)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

import wtrace.output.gl as gl
from wtrace.app import viewer as vw
from wtrace.geometry.orders import ORDERS

W = H = 32


@pytest.fixture(scope="module")
def viewer() -> vw.ViewerState:
    return vw.ViewerState("bunny", W, H, "hilbert", "all", threads=1)


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    vw.add_arguments(parser)
    return parser.parse_args(list(argv))


def _png_shape(path) -> tuple[int, int]:
    from wtrace.output import viz
    return viz.read_png(path).shape[:2]


# --------------------------------------------------------------------------- #
# Picking without a window
# --------------------------------------------------------------------------- #
def test_state_has_no_pyvista() -> None:
    """ViewerState is importable and usable without pyvista (run in a clean interpreter)."""
    import subprocess
    import sys

    code = (
        "import sys; from wtrace.app.viewer import ViewerState; "
        "s = ViewerState('bunny', 8, 8, threads=1); s.toggle('pet'); s.pick(4, 4); "
        "print('pyvista' in sys.modules, 'vtk' in sys.modules, s.renders)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False", "2"]


def test_coherence_derived_from_render_equals_coherence_map(viewer: vw.ViewerState) -> None:
    from wtrace.study.coherence import coherence_map

    for order in ("hilbert", "scanline"):
        viewer.set_order(order)
        ref = coherence_map(viewer.scene, W, H, order)
        np.testing.assert_array_equal(viewer.coherence.same, ref.same)
        np.testing.assert_array_equal(viewer.coherence.triangle, ref.triangle)
        np.testing.assert_array_equal(viewer.coherence.order_xy, ref.order_xy)
        assert viewer.coherence.count == ref.count
        np.testing.assert_array_equal(viewer.coherence.nodes, viewer.result.primary[..., 0])
    viewer.set_order("hilbert")


def test_one_render_per_state_change() -> None:
    s = vw.ViewerState("bunny", 16, 16, "hilbert", "all", threads=1)
    assert s.renders == 1
    s.cycle_panel()
    s.pick(3, 3)
    assert s.renders == 1  # panel and pick trace nothing new
    s.toggle("pet")
    assert s.renders == 2
    s.cycle_order()
    assert s.renders == 3


def test_heatmap_scale_shared_across_toggles() -> None:
    s = vw.ViewerState("bunny", 16, 16, "hilbert", "thesis", panel="heatmap", threads=1)
    seen = [float(s.result.total_steps.max())]
    assert s.heat_clim() == (0.0, seen[0])
    for opt in ("pet", "seed", "occ", "set"):
        s.toggle(opt)
        seen.append(float(s.result.total_steps.max()))
        assert s.heat_clim() == (0.0, max(seen))  # the largest so far, never one render's own
    assert seen[-1] > seen[0]  # without the switches the work grows ...
    top = max(seen)
    for opt in ("pet", "seed", "occ", "set"):
        s.toggle(opt)
    assert float(s.result.total_steps.max()) < top
    assert s.heat_clim() == (0.0, top)  # ... and the scale stays put when it shrinks again


def test_keys_avoid_vtk_and_pyvista_defaults() -> None:
    assert not set(vw.KEYS) & vw.RESERVED_KEYS
    assert "3" in vw.RESERVED_KEYS and "r" in vw.RESERVED_KEYS  # the collisions of the old keys
    from wtrace.base.optimizations import OPTIMIZATIONS

    assert sorted(vw.TOGGLE_KEYS.values()) == sorted(OPTIMIZATIONS)
    text = vw.keys_help()
    for key, what in vw.KEYS.items():
        assert f"{key}" in text and what in text


def test_pick_matches_coherence_map(viewer: vw.ViewerState) -> None:
    c = viewer.coherence
    misses = np.argwhere(c.triangle < 0)
    hits = np.argwhere(c.triangle >= 0)
    assert c.triangle[0, 0] == -1  # a corner of the bunny scene misses
    # the corner, other misses, a spread of hits, and the first pixel of the order
    first = (int(c.order_xy[0, 1]), int(c.order_xy[0, 0]))  # (y, x) like argwhere
    pixels = [(0, 0), (H - 1, W - 1), tuple(misses[len(misses) // 2]), first]
    pixels += [tuple(hits[i]) for i in np.linspace(0, len(hits) - 1, 12).astype(int)]
    seen_coherent = set()
    for y, x in pixels:
        x, y = int(x), int(y)
        info = viewer.pick(x, y)
        assert viewer.picked is info
        assert (info.x, info.y) == (x, y)
        assert info.triangle == c.triangle[y, x]
        o, d = viewer.scene.camera.pixel_ray(x, y, W, H)
        np.testing.assert_array_equal(info.origin, o)
        np.testing.assert_array_equal(info.direction, d)
        assert info.coherent == bool(c.same[y, x])
        assert info.steps == c.steps[y, x]
        assert (info.nodes, info.leaves, info.tests) == (c.nodes[y, x], c.leaves[y, x], c.tests[y, x])
        k = int(np.flatnonzero((c.order_xy[:, 0] == x) & (c.order_xy[:, 1] == y))[0])
        assert info.previous == (None if k == 0 else tuple(int(v) for v in c.order_xy[k - 1]))
        if info.hit:
            assert np.isfinite(info.t) and info.t > 0
            np.testing.assert_allclose(info.point, o + info.t * d.astype(np.float64), rtol=1e-6)
            # the hit point lies in the plane of the hit triangle
            a, b, cc = viewer.scene.vertices[viewer.scene.faces[info.triangle]].astype(np.float64)
            n = np.cross(b - a, cc - a)
            n /= np.linalg.norm(n)
            assert abs(np.dot(info.point - a, n)) < 1e-4
            assert f"triangle {info.triangle}" in info.describe()
        else:
            assert info.t == np.inf and info.point is None
            assert "miss" in info.describe()
        seen_coherent.add(info.coherent)
    x0, y0 = (int(v) for v in c.order_xy[0])  # the first pixel of the order
    assert viewer.pick(x0, y0).previous is None and not viewer.picked.coherent
    assert seen_coherent == {True, False}
    with pytest.raises(ValueError):
        viewer.pick(W, 0)


def test_world_pixel_conversion_round_trip() -> None:
    w, h = 7, 5
    for y in range(h):
        for x in range(w):
            cx, cy = vw.pixel_to_world(x, y, h)
            assert vw.world_to_pixel((cx, cy, 0.0), w, h) == (x, y)
            # anywhere inside the pixel's cell maps to it too
            assert vw.world_to_pixel((cx - 0.49, cy + 0.49), w, h) == (x, y)
    # row flip: image row 0 is the top of the panel (world y near h)
    assert vw.pixel_to_world(0, 0, h) == (0.5, h - 0.5)
    assert vw.world_to_pixel((0.5, 0.5), w, h) == (0, h - 1)
    assert vw.world_to_pixel((w - 0.01, h - 0.01), w, h) == (w - 1, 0)
    for outside in [(-0.1, 1.0), (w, 1.0), (1.0, -0.1), (1.0, h), (np.nan, 1.0)]:
        assert vw.world_to_pixel(outside, w, h) is None


# --------------------------------------------------------------------------- #
# Re-tracing: switches never change hits, orders change `same` only
# --------------------------------------------------------------------------- #
def test_toggles_and_orders_retrace_keep_triangles() -> None:
    v = vw.ViewerState("bunny", W, H, "hilbert", "thesis", threads=1)
    tri = v.coherence.triangle.copy()
    image = v.result.image.copy()
    steps = v.result.total_steps.copy()
    np.testing.assert_array_equal(v.result.triangle, tri)
    assert v.opt_name == "pet+seed+occ+set"
    v.pick(16, 16)
    for opt in ("pet", "seed", "occ", "set"):
        before = v.coherence
        assert v.toggle(opt) is False and opt not in v.optimizations
        assert v.coherence is not before  # re-traced
        np.testing.assert_array_equal(v.coherence.triangle, tri)
        np.testing.assert_array_equal(v.result.triangle, tri)
        assert v.result.optimizations == v.opt_name
    assert v.opt_name == "none"
    np.testing.assert_allclose(v.result.image, image, atol=1e-6)  # no switch changes a pixel
    assert v.result.total_steps.sum() > steps.sum()  # ... only the work
    assert v.toggle("pet") is True and v.opt_name == "pet"
    with pytest.raises(ValueError):
        v.toggle("bogus")

    same = {}
    for kind in ORDERS:
        v.set_order(kind)
        assert v.order == kind == v.coherence.order == v.result.order
        np.testing.assert_array_equal(v.coherence.triangle, tri)
        same[kind] = v.coherence.same.copy()
        assert v.picked.order == kind  # the pick is refreshed
        assert v.picked.coherent == bool(v.coherence.same[16, 16])
    assert not np.array_equal(same["scanline"], same["hilbert"])
    assert v.cycle_order() == ORDERS[0]  # "tiled" wraps around
    with pytest.raises(ValueError):
        v.set_order("zigzag")
    assert [v.cycle_panel() for _ in vw.PANELS] == ["coherence", "heatmap", "image"]


# --------------------------------------------------------------------------- #
# Plotter: key and click handlers through the real interactor, off-screen
# --------------------------------------------------------------------------- #
def test_plotter_keys_and_click(tmp_path) -> None:
    win = vw.Viewer("bunny", W, H, "hilbert", "thesis", threads=1)
    v = win.state
    p = win.plotter(off_screen=True)
    try:
        assert p.shape == (1, 2)
        assert tuple(p.window_size) == win.window_size()
        p.render()
        it = p.iren.interactor

        def press(key: str) -> None:
            it.SetKeySym(key)
            it.InvokeEvent("KeyPressEvent")

        def heat_index() -> np.ndarray:
            """(H, W) viridis index of each map pixel's centre in the panel."""
            from wtrace.output import viz
            from wtrace.output.colormaps import colormap_rgb

            img = p.screenshot(None, return_img=True)[..., :3].astype(int)
            k = v.panel_scale()
            x0, y0 = win.window_size()[0] // 2, viz.TITLE_PX
            centres = img[y0 + k // 2 : y0 + H * k : k, x0 + k // 2 : x0 + W * k : k]
            lut = colormap_rgb("viridis").astype(int)
            return np.abs(centres[:, :, None, :] - lut[None, None]).sum(axis=3).argmin(axis=2)

        def expected_index() -> np.ndarray:
            lo, hi = v.heat_clim()
            return np.round(255 * (v.result.total_steps - lo) / (hi - lo))

        press("n")
        assert v.panel == "coherence"
        press("n")
        assert v.panel == "heatmap"
        press("F2")
        assert v.optimizations == {"pet", "occ", "set"}
        press("F1")  # without PET: more steps
        assert v.optimizations == {"occ", "set"}
        without = heat_index()
        assert np.abs(without - expected_index()).max() <= 2
        press("3")  # VTK's stereo key: no wtrace action, no re-render
        assert v.optimizations == {"occ", "set"} and v.renders == 3
        clim = v.heat_clim()
        press("F1")  # PET back on: same colour scale, so the map darkens
        assert v.heat_clim() == clim
        with_pet = heat_index()
        assert np.abs(with_pet - expected_index()).max() <= 2
        assert with_pet.mean() < without.mean() - 1
        press("o")
        assert v.order == "morton"
        assert "opt pet+occ+set" in v.status() and f"{v.coherence.count}/{W * H}" in v.status()
        press("h")  # the 3-D pane looks through the scene camera
        cam = v.scene.camera
        pos = p.renderers[0].camera_position
        np.testing.assert_allclose(pos[0], cam.eye)
        np.testing.assert_allclose(pos[1], cam.target)
        assert p.renderers[0].camera.view_angle == pytest.approx(cam.fov)

        # click on the centre of pixel (20, 10) of the 2D panel
        ren = p.renderers[1]
        wx, wy = vw.pixel_to_world(20, 10, H)
        ren.SetWorldPoint(wx, wy, 0.0, 1.0)
        ren.WorldToDisplay()
        dx, dy, _ = ren.GetDisplayPoint()
        it.SetEventPosition(int(round(dx)), int(round(dy)))
        it.InvokeEvent("LeftButtonPressEvent")
        it.InvokeEvent("LeftButtonReleaseEvent")
        assert v.picked is not None and (v.picked.x, v.picked.y) == (20, 10)
        assert v.picked.triangle == v.coherence.triangle[10, 20]
        assert p.renderers[0].actors.get("ray") is not None
        # a click on the 3D viewport picks nothing
        v.picked = None
        assert win.on_click((10, 10)) is None and v.picked is None
        out = tmp_path / "keys.png"
        p.screenshot(str(out))
        assert _png_shape(out) == (win.window_size()[1], win.window_size()[0])
    finally:
        p.close()


# --------------------------------------------------------------------------- #
# run(): headless message and --screenshot
# --------------------------------------------------------------------------- #
def test_run_without_display_returns_2(monkeypatch, capsys) -> None:
    monkeypatch.setattr(gl, "has_display", lambda: False)
    assert vw.run(_args("bunny", "--size", "32")) == 2
    err = capsys.readouterr().err
    assert "no display found; use --screenshot FILE to render the viewer off-screen" in err


def test_run_rendering_unavailable_returns_2(monkeypatch, capsys, tmp_path) -> None:
    def broken(*a, **k):
        raise gl.RenderingUnavailable("Off-screen rendering with pyvista/VTK is unavailable: test.")

    monkeypatch.setattr(gl, "probe_rendering", broken)
    assert vw.run(_args("bunny", "--size", "32", "--screenshot", str(tmp_path / "x.png"))) == 2
    assert "unavailable: test" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_run_screenshot_writes_png(monkeypatch, capsys, tmp_path) -> None:
    monkeypatch.setattr(gl, "has_display", lambda: False)
    out = tmp_path / "view.png"
    rc = vw.run(_args("bunny", "--size", "32", "--pick", "16", "14", "--panel", "coherence", "--screenshot", str(out)))
    assert rc == 0
    assert str(out) in capsys.readouterr().out
    assert out.stat().st_size > 1000
    ww, wh = vw.Viewer("bunny", 32, threads=1).window_size()
    png = __import__("wtrace.output.viz", fromlist=["read_png"]).read_png(out)[..., :3]
    assert png[:, ww // 2 :].max(axis=2).astype(bool).any()  # the panel is drawn
    assert _png_shape(out) == (wh, ww)


def test_size_w_h(monkeypatch, tmp_path) -> None:
    out = tmp_path / "wide.png"
    assert vw.run(_args("bunny", "--size", "40", "24", "--order", "scanline", "--opt", "none", "--screenshot", str(out))) == 0
    v = vw.Viewer("bunny", 40, 24, threads=1)
    assert _png_shape(out) == (v.window_size()[1], v.window_size()[0])
