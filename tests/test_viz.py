"""Tests for wtrace.output.gl and wtrace.output.viz (headless, off-screen; ~10 s)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import wtrace.output.gl as gl
from wtrace.output import viz
IMAGES = Path(__file__).resolve().parent / "images"

_spec = importlib.util.spec_from_file_location("wtrace_make_reference", IMAGES / "make_reference.py")
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)

from wtrace.output.colormaps import colormap_rgb  # noqa: E402

VIRIDIS = colormap_rgb("viridis")
BLUE = np.array(viz.COHERENT_RGB, np.uint8)
BLACK = np.zeros(3, np.uint8)


# --------------------------------------------------------------------------- #
# gl: probe and headless configuration
# --------------------------------------------------------------------------- #
@pytest.fixture
def fresh_probe(monkeypatch):
    """Run the probe from scratch; restore the real cached outcome afterwards."""
    saved = gl._probe_result
    gl._reset_probe_cache()
    yield
    gl._probe_result = saved


def test_probe_rendering_passes(fresh_probe) -> None:
    gl.probe_rendering()
    assert gl.rendering_available()


@pytest.mark.parametrize(
    "code,signame",
    [
        ("import os; os.abort()", "SIGABRT"),
        ("import ctypes; ctypes.string_at(0)", "SIGSEGV"),
        ("import sys; sys.exit(3)", "exit status 3"),
        ("print('no ok marker')", "did not report success"),
    ],
)
def test_probe_failure_raises_not_crashes(fresh_probe, monkeypatch, code: str, signame: str) -> None:
    monkeypatch.setattr(gl, "_probe_command", lambda: [sys.executable, "-c", code])
    with pytest.raises(gl.RenderingUnavailable) as exc:
        gl.probe_rendering()
    msg = str(exc.value)
    assert signame in msg
    assert "libegl1 libgl1-mesa-dri" in msg
    assert isinstance(exc.value, RuntimeError)
    # The failure is cached: no re-probe even if the command would now work.
    monkeypatch.setattr(gl, "_probe_command", lambda: [sys.executable, "-c", "print('PROBE_OK')"])
    with pytest.raises(gl.RenderingUnavailable):
        gl.probe_rendering()
    assert not gl.rendering_available()
    gl.probe_rendering(force=True)  # force re-probes


def test_probe_names_missing_libraries(fresh_probe, monkeypatch) -> None:
    monkeypatch.setattr(gl, "_probe_command", lambda: [sys.executable, "-c", "import os; os.abort()"])
    monkeypatch.setattr(gl.ctypes.util, "find_library", lambda name: None)
    with pytest.raises(gl.RenderingUnavailable, match=r"libEGL\.so, libGL\.so"):
        gl.probe_rendering()


def test_probe_timeout(fresh_probe, monkeypatch) -> None:
    monkeypatch.setattr(gl, "_probe_command", lambda: [sys.executable, "-c", "import time; time.sleep(30)"])
    with pytest.raises(gl.RenderingUnavailable, match="did not finish"):
        gl.probe_rendering(timeout=0.5)


def test_viz_raises_when_rendering_unavailable(monkeypatch) -> None:
    def broken(timeout: float = 60) -> None:
        raise gl.RenderingUnavailable("no GL here")

    monkeypatch.setattr(gl, "probe_rendering", broken)
    with pytest.raises(gl.RenderingUnavailable, match="no GL here"):
        viz.coherence_plot(ref.synthetic_coherence())


def test_configure_headless(monkeypatch) -> None:
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW", "PYVISTA_OFF_SCREEN"):
        monkeypatch.delenv(var, raising=False)
    if sys.platform in ("darwin", "win32"):
        pytest.skip("always has a display")
    assert not gl.has_display()
    assert gl.configure_headless()
    import os

    assert os.environ["VTK_DEFAULT_OPENGL_WINDOW"] == "vtkEGLRenderWindow"
    assert os.environ["PYVISTA_OFF_SCREEN"] == "true"
    monkeypatch.delenv("VTK_DEFAULT_OPENGL_WINDOW")
    monkeypatch.setenv("DISPLAY", ":0")
    assert gl.has_display()
    assert not gl.configure_headless()
    assert "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ


_IMPORT_ENV_CODE = """\
import os, sys
before = dict(os.environ)
import wtrace.viz, wtrace.output.viz, wtrace.app.viewer
assert dict(os.environ) == before, sorted(set(os.environ.items()) ^ set(before.items()))
if sys.argv[1] == "draw":
    sys.path.insert(0, sys.argv[2])
    import make_reference as ref
    img = wtrace.viz.coherence_plot(ref.synthetic_coherence(), screenshot=sys.argv[3])
    assert os.environ["VTK_DEFAULT_OPENGL_WINDOW"] == "vtkEGLRenderWindow"
print("ENV_OK")
"""


def test_importing_viz_sets_no_environment(tmp_path) -> None:
    """Importing the viz modules edits no environment variable; the headless set-up runs where a
    picture is made, and a headless screenshot still works."""
    import os
    import subprocess

    if sys.platform in ("darwin", "win32"):
        pytest.skip("always has a display")
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW", "PYVISTA_OFF_SCREEN")}
    draw = "draw" if gl.rendering_available() else "import"
    png = tmp_path / "map.png"
    out = subprocess.run([sys.executable, "-c", _IMPORT_ENV_CODE, draw, str(IMAGES), str(png)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "ENV_OK" in out.stdout, out.stderr[-3000:]
    if draw == "draw":
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- #
# viz: array helpers (no rendering)
# --------------------------------------------------------------------------- #
def test_to_rgb_uint8() -> None:
    img = np.array([[[0.0, 0.5, 1.0], [2.0, -1.0, np.nan]]], np.float32)
    out = viz.to_rgb_uint8(img)
    assert out.dtype == np.uint8 and out.shape == (1, 2, 3)
    assert out.tolist() == [[[0, round(255 * 0.5 ** (1 / 2.2)), 255], [255, 0, 0]]]


def test_image_data_layout() -> None:
    v = np.arange(6).reshape(2, 3)  # row 0 = top
    grid = viz.image_data(v)
    assert tuple(grid.dimensions) == (4, 3, 1)
    assert grid.n_cells == 6
    # VTK cell 0 is bottom-left = map row 1 (bottom), column 0.
    assert grid.cell_data["values"].tolist() == [3, 4, 5, 0, 1, 2]


def test_steps_array_kinds() -> None:
    coh, ren = ref.synthetic_coherence(), ref.synthetic_render()
    np.testing.assert_array_equal(viz.steps_array(coh, "primary"), coh.steps)
    np.testing.assert_array_equal(
        viz.steps_array(ren, "total"), ren.primary_steps + ren.shadow_steps + ren.secondary_steps
    )
    with pytest.raises(ValueError, match="primary steps only"):
        viz.steps_array(coh, "shadow")
    with pytest.raises(TypeError, match="result"):
        viz.steps_array(None, "primary")
    with pytest.raises(ValueError, match="valid kinds"):
        viz.steps_array(coh, "tertiary")


# --------------------------------------------------------------------------- #
# viz: rendered PNGs
# --------------------------------------------------------------------------- #
@pytest.fixture(scope="module")
def rendering() -> None:
    try:
        gl.probe_rendering()
    except gl.RenderingUnavailable as exc:  # test_probe_rendering_passes fails loudly
        pytest.skip(str(exc))


def _render(fn, path: Path, *args, **kwargs) -> np.ndarray:
    plotter = fn(*args, screenshot=path, **kwargs)
    try:
        assert path.is_file()
        return viz.read_png(path)[..., :3]
    finally:
        plotter.close()


def test_coherence_pixel_exact(rendering, tmp_path: Path) -> None:
    coh = ref.synthetic_coherence()
    png = _render(viz.coherence_plot, tmp_path / "c.png", coh, scale=1, title=False, legend=False)
    assert png.shape == (ref.H, ref.W, 3)
    np.testing.assert_array_equal(png, viz.coherence_rgb(coh.same))
    w, h = ref.W, ref.H
    assert (png[0, w - 1] == BLUE).all()  # top row of the map at the top of the PNG
    assert (png[1, w - 1] == BLACK).all()
    assert (png[h - 1, 0] == BLUE).all()
    assert (png[h - 1, w - 2] == BLACK).all()
    assert (png[h - 1, w - 1] == BLUE).all()


def test_coherence_scaled_with_title(rendering, tmp_path: Path) -> None:
    coh = ref.synthetic_coherence()
    s = 3
    png = _render(viz.coherence_plot, tmp_path / "c.png", coh, scale=s)
    t, m = viz.TITLE_PX, ref.H * s
    assert png.shape == (t + m + viz.LEGEND_PX, ref.W * s, 3)
    expected = np.kron(viz.coherence_rgb(coh.same), np.ones((s, s, 1), np.uint8))
    np.testing.assert_array_equal(png[t : t + m], expected)
    assert png[:t].max() > 100  # some title text was drawn


def test_coherence_legend(rendering, tmp_path: Path) -> None:
    """The legend row: a blue square, a grey-outlined black square, and white text beside each."""
    coh = ref.synthetic_coherence()
    s = 8
    png = _render(viz.coherence_plot, tmp_path / "c.png", coh, scale=s, title=False)
    legend = png[ref.H * s :]
    assert legend.shape[0] == viz.LEGEND_PX
    top_sq = legend[6:14, 9:17]  # inside the first square (centre 10 px below the row's top)
    assert (top_sq == BLUE).all()
    lo = 26  # the second line's centre, 16 px below the first (10 px from the top)
    assert (legend[lo - 3 : lo + 3, 10:16] == BLACK).all()  # black inside ...
    assert (legend[lo - 4 : lo + 4, 7] >= 100).all()  # ... a grey outline on its left edge
    for rows in (legend[4:16], legend[lo - 6 : lo + 6]):
        text = rows[:, 24:]
        assert (text.min(axis=2) > 100).sum() > 30  # grey-to-white (anti-aliased) text on each line
    assert viz.LEGEND_LINES == ("same triangle as previous pixel", "different (a miss is triangle -1)")


def test_title_font_is_fixed(rendering, tmp_path: Path) -> None:
    """A short and a long title are drawn at one glyph height; a long one wraps to two lines."""
    coh = ref.synthetic_coherence()

    def text_rows(title: str) -> np.ndarray:
        png = _render(viz.coherence_plot, tmp_path / "t.png", coh, scale=8, title=title, legend=False)
        band = png[: viz.TITLE_PX].max(axis=2) > 128
        return np.flatnonzero(band.any(axis=1))

    short, long_ = text_rows("Eg"), text_rows("Eg · " + "x" * 20)
    assert short.min() == long_.min() and short.max() == long_.max()  # same cap height and descender
    assert viz.title_lines("Eg · " + "x" * 20, 256) == ["Eg · " + "x" * 20]
    wrapped = viz.title_lines("sibenik · hilbert · 41251/65536 (62.9%)", 160)
    assert wrapped == ["sibenik · hilbert", "41251/65536 (62.9%)"]
    two = text_rows("sibenik · hilbert · 41251/65536 (62.9%) · more words")  # 256 px: two lines
    assert two.max() - two.min() > 1.6 * (short.max() - short.min())


def test_size_bounds_raise_before_vtk() -> None:
    """Pictures VTK cannot allocate are refused with a ValueError, not a SIGABRT."""
    coh = ref.synthetic_coherence()
    with pytest.raises(ValueError, match="too large"):
        viz.steps_heatmap(coh, scale=10**5)
    with pytest.raises(ValueError, match="too large"):
        viz.coherence_plot(coh, window_size=(200000, 200000))
    with pytest.raises(ValueError, match="too large"):
        viz.comparison_grid([coh] * 3, kind="primary", scale=400)
    with pytest.raises(ValueError, match="too large"):
        viz.order_plot("hilbert", 4, 4, scale=5000)
    with pytest.raises(ValueError, match="scale must be >= 1"):
        viz.coherence_plot(coh, scale=0)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: viz.coherence_plot(None), "result"),
        (lambda: viz.steps_heatmap(None), "result"),
        (lambda: viz.image_plot(object()), "result"),
        (lambda: viz.steps_heatmap(ref.synthetic_coherence(), minus=3), "minus"),
        (lambda: viz.comparison_grid(None), "results"),
        (lambda: viz.comparison_grid([ref.synthetic_coherence(), None]), "results\\[0\\]\\[1\\]"),
        (lambda: viz.coherence_plot(ref.synthetic_coherence(), scale="2"), "scale"),
        (lambda: viz.coherence_plot(ref.synthetic_coherence(), scale=True), "scale"),
        (lambda: viz.coherence_plot(ref.synthetic_coherence(), window_size=300), "window_size"),
        (lambda: viz.coherence_plot(ref.synthetic_coherence(), window_size=(300, 2.5)), "window_size"),
    ],
)
def test_wrong_types_name_the_argument(call, name: str) -> None:
    with pytest.raises(TypeError, match=name):
        call()


def test_coherence_grid_rows(rendering, tmp_path: Path) -> None:
    """Table 1's figure layout: rows x columns of pixel-exact maps above one legend row."""
    a, b = ref.synthetic_coherence(), ref.synthetic_coherence("morton")
    b.same = np.ascontiguousarray(a.same[::-1])
    titles = [["a", "b"], ["c", "d"]]
    p = viz.coherence_grid([[a, b], [b, a]], titles=titles, scale=2, screenshot=tmp_path / "g.png")
    p.close()
    png = viz.read_png(tmp_path / "g.png")[..., :3]
    t, mh, mw = viz.TITLE_PX, 2 * ref.H, 2 * ref.W
    assert png.shape == (2 * (t + mh) + viz.LEGEND_PX, 2 * mw, 3)
    ea = np.kron(viz.coherence_rgb(a.same), np.ones((2, 2, 1), np.uint8))
    eb = np.kron(viz.coherence_rgb(b.same), np.ones((2, 2, 1), np.uint8))
    for (i, j), e in {(0, 0): ea, (0, 1): eb, (1, 0): eb, (1, 1): ea}.items():
        y0 = i * (t + mh) + t
        np.testing.assert_array_equal(png[y0 : y0 + mh, j * mw : (j + 1) * mw], e, err_msg=f"cell {i},{j}")
    with pytest.raises(ValueError, match="rectangle"):
        viz.coherence_grid([[a, b], [a]])


def test_coherence_default_title_text() -> None:
    coh = ref.synthetic_coherence()
    n = ref.W * ref.H
    assert viz._coherence_title(coh) == f"synthetic · hilbert · {coh.count}/{n} ({100 * coh.count / n:.1f}%)"


def test_image_plot_pixels(rendering, tmp_path: Path) -> None:
    ren = ref.synthetic_render()
    png = _render(viz.image_plot, tmp_path / "i.png", ren, scale=1, title=False)
    np.testing.assert_array_equal(png, viz.to_rgb_uint8(ren.image))
    assert (png[0, 0] == 255).all()


def test_steps_heatmap_colours(rendering, tmp_path: Path) -> None:
    coh = ref.synthetic_coherence()
    png = _render(viz.steps_heatmap, tmp_path / "s.png", coh, "primary", scale=1, title=False)
    assert png.shape == (ref.H, ref.W + viz.BAR_PX, 3)
    # default clim (0, max): min -> first, max -> last viridis entry
    assert np.abs(png[0, 0].astype(int) - VIRIDIS[0]).max() <= 1
    assert np.abs(png[ref.H - 1, ref.W - 1].astype(int) - VIRIDIS[-1]).max() <= 1
    assert png[:, ref.W + 10 :].max() > 0  # scalar bar drawn in the right margin


def test_steps_heatmap_diff_symmetric(rendering, tmp_path: Path) -> None:
    a = ref.synthetic_coherence()
    b = ref.synthetic_coherence()
    b.nodes = np.ascontiguousarray(a.steps[:, ::-1])  # a - b antisymmetric in x
    png = _render(viz.steps_heatmap, tmp_path / "d.png", a, minus=b, scale=1, title=False)
    left, right = png[ref.H // 2, 0].astype(int), png[ref.H // 2, ref.W - 1].astype(int)
    assert left[2] > left[0]  # negative: blue side of RdBu_r
    assert right[0] > right[2]  # positive: red side
    # symmetric clim: equal magnitude -> mirrored colour intensity
    assert abs(int(left[2]) - int(right[0])) <= 8


def test_comparison_grid_shared_clim(rendering, tmp_path: Path) -> None:
    a = ref.synthetic_coherence(scale=2)  # max = 2 * max(b)
    b = ref.synthetic_coherence(order="morton")
    plotter = viz.comparison_grid([a, b], kind="primary", scale=1, screenshot=tmp_path / "g.png")
    assert plotter.shape == (1, 3)
    plotter.close()
    png = viz.read_png(tmp_path / "g.png")[..., :3]
    t = viz.TITLE_PX
    br_a = png[t + ref.H - 1, ref.W - 1].astype(int)
    br_b = png[t + ref.H - 1, 2 * ref.W - 1].astype(int)
    assert np.abs(br_a - VIRIDIS[-1]).max() <= 1
    assert np.abs(br_b - VIRIDIS[127]).max() <= 8  # half the shared max


def test_comparison_grid_coherence(rendering, tmp_path: Path) -> None:
    results = [ref.synthetic_coherence(o) for o in ("scanline", "hilbert", "morton")]
    plotter = viz.comparison_grid(results, titles=["a", "b", "c"], scale=1, screenshot=tmp_path / "g.png")
    assert plotter.shape == (2, 3)  # the maps and the legend row
    plotter.close()
    png = viz.read_png(tmp_path / "g.png")[..., :3]
    assert png.shape == (viz.TITLE_PX + ref.H + viz.LEGEND_PX, 3 * ref.W, 3)
    expected = viz.coherence_rgb(results[0].same)
    for i in range(3):
        np.testing.assert_array_equal(png[viz.TITLE_PX : viz.TITLE_PX + ref.H, i * ref.W : (i + 1) * ref.W], expected)


def test_order_plot_path_colours(rendering, tmp_path: Path) -> None:
    s = 32
    png = _render(viz.order_plot, tmp_path / "o.png", "hilbert", 4, 4, scale=s, title=False)
    assert png.shape == (4 * s, 4 * s + viz.BAR_PX, 3)
    # Path starts at pixel (0, 0) heading to (1, 0) and ends at (3, 0) coming
    # from (2, 0) (Wikipedia d2xy); sample just inside the first / last segment.
    first = png[s // 2, s // 2 + 3].astype(int)
    last = png[s // 2, 3 * s + s // 2 - 3].astype(int)
    assert np.abs(first - VIRIDIS[0]).max() <= 10
    assert np.abs(last - VIRIDIS[-1]).max() <= 10
    # between the segments (0,2)-(0,3) and (1,3)-(1,2): background
    assert (png[2 * s + s // 2, s] == 0).all()
    assert png[2 * s + s // 2, s // 2].max() > 0  # on segment (0,2)-(0,3)


@pytest.mark.parametrize("name", ref.CASE_NAMES)
def test_matches_reference_image(rendering, tmp_path: Path, name: str) -> None:
    reference = IMAGES / f"{name}.png"
    assert reference.is_file(), f"missing {reference}; run tests/images/make_reference.py"
    out = tmp_path / f"{name}.png"
    ref.render_case(name, out)
    a, b = viz.read_png(out)[..., :3], viz.read_png(reference)[..., :3]
    assert a.shape == b.shape
    mean_abs, frac = ref.image_difference(a, b)
    assert mean_abs < ref.MEAN_ABS_MAX and frac < ref.BAD_PIXEL_FRAC_MAX, (
        f"{name}: mean |diff| {mean_abs:.3f}/255 (max {ref.MEAN_ABS_MAX}), "
        f"{100 * frac:.2f}% pixels off by >{ref.BAD_PIXEL_DIFF} (max {100 * ref.BAD_PIXEL_FRAC_MAX}%); see {out}"
    )


def test_reference_threshold_detects_flip() -> None:
    b = viz.read_png(IMAGES / "coherence_32x24.png")[..., :3]
    assert ref.within_threshold(b, b)
    assert not ref.within_threshold(b[::-1], b)


# --------------------------------------------------------------------------- #
# The committed README figures match what the code draws
# --------------------------------------------------------------------------- #
DOCS = Path(__file__).resolve().parent.parent / "docs"
_fig_spec = importlib.util.spec_from_file_location("wtrace_make_figures", DOCS / "make_figures.py")
figures = importlib.util.module_from_spec(_fig_spec)
_fig_spec.loader.exec_module(figures)


@pytest.mark.parametrize("name", list(figures.FIGURES))
def test_committed_figure_matches_code(rendering, tmp_path: Path, name: str) -> None:
    """Redraw each docs/ figure; no pixel may differ by more than 16/255 (a changed digit, count or
    colour fails; sub-threshold anti-aliasing noise passes).  Fix: ``python docs/make_figures.py``."""
    fresh = figures.FIGURES[name](tmp_path)
    committed = DOCS / fresh.name
    a, b = viz.read_png(fresh)[..., :3], viz.read_png(committed)[..., :3]
    assert a.shape == b.shape, f"{committed.name}: size {b.shape} vs drawn {a.shape}; run docs/make_figures.py"
    bad = int((np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2) > ref.BAD_PIXEL_DIFF).sum())
    assert bad == 0, f"{committed.name}: {bad} pixels differ from what the code draws; run docs/make_figures.py {name}"
