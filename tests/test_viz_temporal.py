"""Pictures of temporal coherence (wtrace.output.viz): one frame's map pixel for pixel, the temporal vs
spatial chart's lines where the numbers put them, and the animated GIF frame for frame (off-screen, small)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import wtrace
from wtrace.output import viz
from wtrace.output.io import OutputError

W, H = 20, 12
BLUE = np.array(viz.COHERENT_RGB)


@pytest.fixture(scope="module")
def result():
    scene = wtrace.load_scene("bunny")
    return wtrace.frame_coherence_map(scene, wtrace.camera_path(scene, "orbit", frames=4, step=4.0), W, H)


def test_frame_plot_is_the_map(result, tmp_path) -> None:
    out = tmp_path / "f.png"
    viz.frame_coherence_plot(result, 2, screenshot=out, scale=3).close()
    img = viz.read_png(out)[..., :3].astype(int)
    assert img.shape == (viz.TITLE_PX + 3 * H + max(viz.LEGEND_PX, 6 + 16 * len(viz.TEMPORAL_LEGEND)), 3 * W, 3)
    centres = img[viz.TITLE_PX + 1 : viz.TITLE_PX + 3 * H : 3, 1 : 3 * W : 3]
    blue = (np.abs(centres - BLUE).sum(axis=2) == 0)
    black = centres.sum(axis=2) == 0
    np.testing.assert_array_equal(blue, result.same[2])
    np.testing.assert_array_equal(black, ~result.same[2])
    assert 0 < result.same[2].sum() < W * H
    viz.frame_coherence_plot(result, 0, screenshot=out, scale=3, legend=False, title=False).close()  # no frame before
    assert viz.read_png(out)[..., :3].max() == 0
    with pytest.raises(ValueError, match="frame must be in 0..3"):
        viz.frame_coherence_plot(result, 4)
    with pytest.raises(TypeError, match="frame must be an int"):
        viz.frame_coherence_plot(result, 1.0)
    with pytest.raises(TypeError, match="TemporalCoherenceResult"):
        viz.frame_coherence_plot(object())


def _line_rows(img: np.ndarray, rgb) -> float:
    """Mean image row of the pixels of one line colour (antialiasing aside)."""
    mask = np.abs(img.astype(int) - np.array(rgb)).sum(axis=2) < 40
    assert mask.sum() > 50, f"no line of colour {rgb}"
    return float(np.argwhere(mask)[:, 0].mean())


def test_chart_draws_both_lines_where_the_numbers_are(result, tmp_path) -> None:
    import dataclasses

    out = tmp_path / "chart.png"
    low = dataclasses.replace(result, spatial=np.full(result.frames, 0.05))  # spatial well below temporal
    viz.temporal_chart(low, screenshot=out, window_size=(400, 300)).close()
    img = viz.read_png(out)[..., :3]
    assert img.shape == (300, 400, 3)
    assert result.temporal[1:].min() > 0.3
    assert _line_rows(img, viz.TEMPORAL_RGB) < _line_rows(img, viz.SPATIAL_RGB)  # higher value, higher on screen
    high = dataclasses.replace(result, spatial=np.full(result.frames, 0.98))
    viz.temporal_chart(high, screenshot=out, window_size=(400, 300)).close()
    img = viz.read_png(out)[..., :3]
    assert _line_rows(img, viz.TEMPORAL_RGB) > _line_rows(img, viz.SPATIAL_RGB)


def test_gif_holds_the_maps_frame_for_frame(result, tmp_path) -> None:
    from PIL import Image

    out = viz.frame_coherence_gif(result, tmp_path / "maps.gif", fps=20, scale=2)
    expect = viz.frame_coherence_frames(result, 2)
    assert expect.shape == (4, 2 * H, 2 * W, 3)
    with Image.open(out) as gif:
        got = []
        for k in range(gif.n_frames):
            gif.seek(k)
            got.append((np.asarray(gif.convert("RGB")), gif.info.get("duration")))
    # consecutive equal maps may share one GIF frame (Pillow), lasting as long as both
    distinct = [0] + [f for f in range(1, 4) if not np.array_equal(expect[f], expect[f - 1])]
    assert len(got) == len(distinct)
    for k, f in enumerate(distinct):
        np.testing.assert_array_equal(got[k][0], expect[f])
    assert sum(d for _, d in got) == 4 * 50
    with pytest.raises(ValueError, match="fps"):
        viz.frame_coherence_gif(result, tmp_path / "x.gif", fps=0)
    with pytest.raises(OutputError, match=".gif"):
        viz.frame_coherence_gif(result, tmp_path / "x.mp4")


def test_gif_without_a_writer_says_what_to_install(result, tmp_path, monkeypatch) -> None:
    for name in ("imageio", "imageio.v3", "PIL", "PIL.Image"):
        monkeypatch.setitem(sys.modules, name, None)  # import fails
    with pytest.raises(ImportError, match="pip install imageio"):
        viz.frame_coherence_gif(result, tmp_path / "maps.gif")
    assert not (tmp_path / "maps.gif").exists()
