"""A render whose packet rays ran uncounted: what it holds, draws and saves says so, never zeros.

``render(..., stats=False)`` (the default) traces packet rays without counters.  The primary and
shadow counters are then None (a file leaves them out and says ``counted: False``), their step maps
raise a ValueError naming ``stats=True``, and what was counted (secondary rays, the image, the ray
counts) still draws and saves.  The oracle for every counted number is the same render with
``stats=True``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wtrace
import wtrace.rendering.renderer
from wtrace.output.io import render_arrays, write_render
from wtrace.rendering.renderer import render
from wtrace.scene import load_scene

#: (scene, width, height, switches): small frames, packets forced on below.
CASES = [("sibenik", 40, 24, "all"), ("sponza", 33, 17, "packet"), ("conference", 24, 24, "every")]


@pytest.fixture(autouse=True)
def packets_everywhere(monkeypatch):
    """Packets on every frame, so small frames take the uncounted path of a large one."""
    monkeypatch.setattr(wtrace.rendering.renderer, "packets_pay", lambda *args: True)


@pytest.fixture(scope="module")
def rendering() -> None:
    from wtrace.output import gl

    try:
        gl.probe_rendering()
    except gl.RenderingUnavailable as exc:  # test_viz's probe test fails loudly
        pytest.skip(str(exc))


@functools.lru_cache(maxsize=None)
def _pair(name: str, w: int, h: int, opt: str):
    sc = load_scene(name)
    return (render(sc, w, h, optimizations=opt, threads=1, max_depth=2),
            render(sc, w, h, optimizations=opt, threads=1, max_depth=2, stats=True))


@pytest.mark.parametrize("name, w, h, opt", CASES)
def test_uncounted_counters_are_none_not_zeros(name: str, w: int, h: int, opt: str) -> None:
    fast, counted = _pair(name, w, h, opt)
    assert fast.packets and not fast.counted and counted.counted
    assert fast.primary is None and fast.shadow is None
    assert counted.primary.shape == counted.shadow.shape == (h, w, 3)
    for kind in ("primary", "shadow"):
        assert all(fast.stats[f"{kind}_{n}"] is None for n in ("nodes", "leaves", "tests", "steps"))
    np.testing.assert_array_equal(fast.secondary, counted.secondary)
    np.testing.assert_array_equal(fast.image, counted.image)


@pytest.mark.parametrize("name, w, h, opt", CASES)
def test_heatmaps_draw_what_was_counted_and_name_stats_for_the_rest(name: str, w: int, h: int, opt: str) -> None:
    from wtrace.output import viz

    fast, counted = _pair(name, w, h, opt)
    np.testing.assert_array_equal(viz.steps_array(fast, "secondary"), counted.secondary.sum(axis=2))
    for kind in ("primary", "shadow", "total"):
        with pytest.raises(ValueError, match=r"stats=True"):
            viz.steps_array(fast, kind)
        with pytest.raises(ValueError, match=r"stats=True"):
            viz.steps_heatmap(fast, kind)
        assert viz.steps_array(counted, kind).sum() > 0
    with pytest.raises(ValueError, match=r"stats=True"):
        viz.steps_heatmap(counted, "shadow", minus=fast)


def test_secondary_heatmap_of_an_uncounted_render_is_drawn(rendering, tmp_path) -> None:
    from wtrace.output import viz

    fast, counted = _pair(*CASES[0])
    shots = [tmp_path / "fast.png", tmp_path / "counted.png"]
    for r, shot in zip((fast, counted), shots):
        viz.steps_heatmap(r, "secondary", clim=(0, 50), screenshot=shot).close()
    a, b = (viz.read_png(s) for s in shots)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name, w, h, opt", CASES)
def test_npz_says_counted_and_leaves_uncounted_counters_out(name: str, w: int, h: int, opt: str, tmp_path) -> None:
    fast, counted = _pair(name, w, h, opt)
    for r, path in ((fast, tmp_path / "fast.npz"), (counted, tmp_path / "counted.npz")):
        write_render(path, r)
        with np.load(path) as z:
            assert z["counted"].dtype == bool and bool(z["counted"]) == r.counted
            for key in ("primary", "shadow"):
                assert (key in z.files) == r.counted, key
                if r.counted:
                    np.testing.assert_array_equal(z[key], getattr(r, key))
            np.testing.assert_array_equal(z["secondary"], r.secondary)
    assert set(render_arrays(counted)) - set(render_arrays(fast)) == {"primary", "shadow"}


def test_a_frame_without_packets_is_counted_whatever_stats_says(monkeypatch) -> None:
    monkeypatch.setattr(wtrace.rendering.renderer, "packets_pay", lambda *args: False)
    r = render(load_scene("sibenik"), 16, 12, optimizations="all", threads=1)
    assert r.counted and not r.packets
    assert r.primary_steps.sum() > 0 and r.stats["primary_steps"] == int(r.primary_steps.sum())
