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
from wtrace.base.memory import COHERENCE_BYTES_PER_PIXEL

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
    """In a fresh process: the estimate is at least the peak memory growth and at most twice it."""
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
    grown = json.loads(out.stdout.strip().splitlines()[-1]) / 1024**2
    assert grown <= COHERENCE_BYTES_PER_PIXEL <= 2 * grown, f"measured {grown:.1f} B per pixel"
