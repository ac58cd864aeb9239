"""Streamed frames: ``coherence_map`` makes its rays a chunk at a time and equals the whole-frame trace.

The oracle is the unstreamed path: every ray of the frame made at once
(``Frame``, ``Camera.rays``) and traced in one ``trace_strands`` call.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import wtrace
from wtrace.study.coherence import trace_strands
from wtrace.study.frame import Frame
from wtrace.base import progress as progress_bars
from wtrace.geometry import orders
from wtrace.study.coherence import memory_estimate

KEYS = ("triangle", "same", "nodes", "leaves", "tests", "t")


def unstreamed(scene, width, height, order, strand=None, camera=None):
    f = Frame.of(scene, width, height, order, camera=camera)
    out = trace_strands(f.bvh, f.ordered_origins, f.ordered_directions, f.pixels if strand is None else strand)
    return dict(zip(KEYS, (f.to_image(a) for a in out)))


def assert_equal_maps(m, ref, what=""):
    for key in KEYS:
        got = getattr(m, key)
        assert got.shape == (m.height, m.width)
        np.testing.assert_array_equal(got, ref[key].astype(got.dtype), err_msg=f"{what} {key}")


def test_a_1024_map_streamed_in_odd_chunks_equals_the_whole_frame(bundled_scene):
    scene = bundled_scene("sponza")
    ref = unstreamed(scene, 1024, 1024, "hilbert", strand=1000)
    for chunk in (99_991, 300_007):  # neither divides 1024^2 nor the strand
        m = wtrace.coherence_map(scene, 1024, 1024, "hilbert", strand=1000, chunk=chunk, threads=2)
        assert_equal_maps(m, ref, f"chunk={chunk}")
    assert m.count > 0 and (m.triangle >= 0).mean() > 0.9


@settings(max_examples=12)
@given(width=st.integers(1, 70), height=st.integers(1, 50), order=st.sampled_from(wtrace.ORDERS),
       strand=st.one_of(st.none(), st.integers(1, 400)), chunk=st.integers(1, 3000), threads=st.integers(1, 3))
def test_any_chunk_any_strand_equals_the_whole_frame(bundled_scene, width, height, order, strand, chunk, threads):
    scene = bundled_scene("office")
    ref = unstreamed(scene, width, height, order, strand)
    m = wtrace.coherence_map(scene, width, height, order, strand=strand, chunk=chunk, threads=threads)
    assert_equal_maps(m, ref, f"{width}x{height} {order} strand={strand} chunk={chunk}")
    np.testing.assert_array_equal(m.order_xy, wtrace.pixel_order(order, width, height))


def test_a_custom_camera_streams_too(bundled_scene):
    scene = bundled_scene("bunny")
    cam = wtrace.Camera(eye=(0.0, 0.1, 0.4), target=(0.0, 0.1, 0.0), fov=50)
    m = wtrace.coherence_map(scene, 45, 31, "serpentine", camera=cam, chunk=17)
    assert_equal_maps(m, unstreamed(scene, 45, 31, "serpentine", camera=cam))


def test_rays_at_equals_the_whole_frame_rays():
    cam = wtrace.Camera(eye=(1.0, 2.0, 3.0), target=(0.0, 0.5, -1.0), fov=61)
    o, d = cam.rays(33, 17)
    rng = np.random.default_rng(0)
    xs, ys = rng.integers(0, 33, 200), rng.integers(0, 17, 200)
    oo, dd = cam.rays_at(xs, ys, 33, 17)
    np.testing.assert_array_equal(dd, d[ys * 33 + xs])
    np.testing.assert_array_equal(oo, o[ys * 33 + xs])


@pytest.mark.parametrize("chunk", [0, -3, 2.5, True, "8"])
def test_bad_chunk_is_refused(chunk):
    with pytest.raises(ValueError, match="chunk must be a positive int"):
        wtrace.coherence_map("office", 8, 8, chunk=chunk)


def test_the_refusal_estimate_bounds_the_measured_growth():
    """In a fresh process: the estimate (the outputs plus one chunk) is at least the peak growth and at most twice it."""
    code = textwrap.dedent("""
        import json, wtrace
        scene = wtrace.load_scene("sponza")
        wtrace.coherence_map(scene, 16, 16)  # tree built, kernels loaded
        def status(key):
            return next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith(key))
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # the peak (VmHWM) starts again from here
        base = status("VmRSS")
        wtrace.coherence_map(scene, 1024, 1024, "hilbert")
        print(json.dumps(status("VmHWM") - base))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    grown = json.loads(out.stdout.strip().splitlines()[-1])
    estimate = memory_estimate(1024, 1024)
    assert grown <= estimate <= 2 * grown, f"measured {grown / 2**20:.1f} MiB, estimated {estimate / 2**20:.1f} MiB"


def test_the_refusal_names_the_outputs_estimate(monkeypatch):
    from wtrace.base import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 2**30)
    need = memory_estimate(16384, 16384) / 2**30
    with pytest.raises(MemoryError, match=f"16384x16384 needs about {need:.1f} GiB"):
        wtrace.coherence_map("office", 16384, 16384)
    assert 8.0 <= need <= 8.1  # 32 B per pixel of outputs, one chunk's rays


def sorted_order(kind, width, height, tile=8):
    """The oracle: every pixel's curve / tile key computed at once and sorted (the order's definition)."""
    y, x = np.divmod(np.arange(width * height, dtype=np.int64), width)
    n = 1 << max(0, (max(width, height) - 1).bit_length())
    if kind == "hilbert":
        key = orders.hilbert_xy2d(n, x, y)
    elif kind == "morton":
        key = orders.morton_encode(x, y, bits=max(0, (n - 1).bit_length()))
    elif kind == "tiled":
        key = ((y // tile) * -(-width // tile) + x // tile) * tile * tile + (y % tile) * tile + x % tile
    elif kind == "serpentine":
        key = y * width + np.where(y % 2 == 1, width - 1 - x, x)
    else:
        key = y * width + x
    idx = np.argsort(key, kind="stable")
    return np.stack([x[idx], y[idx]], axis=1).astype(np.int32)


@settings(max_examples=25, deadline=None)
@given(width=st.integers(1, 600), height=st.integers(1, 600), kind=st.sampled_from(wtrace.ORDERS),
       tile=st.integers(1, 20), block=st.sampled_from([1, 4, 64, 1 << 12, 1 << 16]))
def test_orders_made_a_block_at_a_time_equal_the_sorted_keys(width, height, kind, tile, block):
    got = orders._make_order(kind, width, height, tile, block=block)
    np.testing.assert_array_equal(got, sorted_order(kind, width, height, tile))


def test_a_large_order_is_not_cached_and_equals_the_sorted_keys():
    orders._cached_order.cache_clear()
    got = wtrace.pixel_order("hilbert", 1500, 1100)
    assert orders._cached_order.cache_info().currsize == 0  # 1.65M pixels: made again, never held twice
    np.testing.assert_array_equal(got, sorted_order("hilbert", 1500, 1100))


# ---------------------------------------------------------------- progress bars
def test_a_forced_bar_shows_and_changes_nothing(bundled_scene, capsys):
    scene = bundled_scene("office")
    quiet = wtrace.coherence_map(scene, 40, 30, "hilbert", chunk=97, progress=False)
    assert capsys.readouterr().err == ""
    shown = wtrace.coherence_map(scene, 40, 30, "hilbert", chunk=97, progress=True)
    err = capsys.readouterr().err
    assert "coherence 40x30" in err and "1.20k/1.20k" in err, err
    for key in KEYS:
        np.testing.assert_array_equal(getattr(shown, key), getattr(quiet, key))


def test_auto_bars_stay_quiet_off_a_terminal(bundled_scene, capsys, monkeypatch):
    """capsys's stderr is not a terminal: auto (None) prints nothing, nor does WTRACE_PROGRESS=0 when forced by env."""
    scene = bundled_scene("office")
    wtrace.coherence_map(scene, 40, 30, progress=None)
    wtrace.shadow_coherence_map(scene, 24, 16)
    wtrace.build_bvh(scene.vertices, scene.faces)
    assert capsys.readouterr().err == ""
    monkeypatch.setenv(progress_bars.ENV, "1")
    wtrace.coherence_map(scene, 40, 30)
    assert "coherence 40x30" in capsys.readouterr().err
    monkeypatch.setenv(progress_bars.ENV, "0")
    wtrace.coherence_map(scene, 40, 30)
    assert capsys.readouterr().err == ""


def test_shadow_map_and_build_bars_when_forced(bundled_scene, capsys):
    scene = bundled_scene("office")
    quiet = wtrace.shadow_coherence_map(scene, 24, 16, progress=False)
    shown = wtrace.shadow_coherence_map(scene, 24, 16, progress=True)
    err = capsys.readouterr().err
    assert "shadow coherence 24x16" in err and "2/2" in err, err
    for key in ("same", "occluder", "occ", "nodes", "leaves", "tests"):
        np.testing.assert_array_equal(getattr(shown, key), getattr(quiet, key))
    a = wtrace.build_bvh(scene.vertices, scene.faces, progress=True)
    err = capsys.readouterr().err
    assert "BVH build" in err, err
    b = wtrace.build_bvh(scene.vertices, scene.faces, progress=False)
    assert capsys.readouterr().err == ""
    np.testing.assert_array_equal(a.node_first, b.node_first)
    np.testing.assert_array_equal(a.prim_idx, b.prim_idx)


@pytest.mark.parametrize("bad", [1, "yes", 0.5])
def test_bad_progress_is_refused(bad):
    with pytest.raises(ValueError, match="progress must be True, False or None"):
        wtrace.coherence_map("office", 8, 8, progress=bad)
