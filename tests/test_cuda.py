"""The same answers on a CUDA device as on the CPU (skipped where Warp sees no GPU).

``trace``, ``trace_camera``, ``trace_shadows``, ``coherence_map`` and ``render`` run the same
kernels on ``device="cuda"``; ids, t, u, v, the blocked answers and the image must equal the
CPU's bit for bit (the kernels use no device-specific maths: same float operations, no fast-math).
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import wtrace
from wtrace.accel.device import scene_bvh
from wtrace.tracing.packets import SHADOW_TMAX, trace_camera, trace_shadows

pytestmark = pytest.mark.skipif(not wp.get_cuda_device_count(), reason="no CUDA device")

SCENES = ("bunny", "sponza")


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, np.float32).view(np.uint32)


def same_hits(a, b) -> None:
    np.testing.assert_array_equal(a.triangle, b.triangle)
    np.testing.assert_array_equal(bits(a.t), bits(b.t))
    hit = a.triangle >= 0
    np.testing.assert_array_equal(bits(a.u)[hit], bits(b.u)[hit])
    np.testing.assert_array_equal(bits(a.v)[hit], bits(b.v)[hit])


@pytest.mark.parametrize("name", SCENES)
def test_trace_and_packets_on_cuda(name: str) -> None:
    sc = wtrace.load_scene(name)
    bvh = scene_bvh(sc)
    o, d = sc.camera.rays(97, 61)
    cpu = wtrace.trace(bvh, o, d)
    same_hits(wtrace.trace(bvh, o, d, device="cuda"), cpu)
    for tile in (4, 8, 16):
        same_hits(trace_camera(bvh, sc.camera, 97, 61, tile=tile, device="cuda"), cpu)
    pts = np.where(cpu.hit[:, None], o + d * (cpu.t * (1.0 - 1e-4))[:, None], np.nan).astype(np.float32)
    lp = sc.lights[0].position
    ref = wtrace.trace(bvh, pts, np.asarray(lp, np.float32)[None] - pts, SHADOW_TMAX, any_hit=True)
    for occ in (False, True):
        np.testing.assert_array_equal(trace_shadows(bvh, pts, lp, 97, 61, occ=occ, device="cuda").blocked, ref.hit)


@pytest.mark.parametrize("name", SCENES)
def test_coherence_map_on_cuda(name: str) -> None:
    cpu = wtrace.coherence_map(name, 64, 48, "hilbert")
    gpu = wtrace.coherence_map(name, 64, 48, "hilbert", device="cuda")
    assert gpu.count == cpu.count
    np.testing.assert_array_equal(gpu.triangle, cpu.triangle)


@pytest.mark.parametrize("opt", ["thesis", "all"])
def test_render_on_cuda(opt: str, monkeypatch) -> None:
    monkeypatch.setattr(wtrace.rendering.renderer, "packets_pay", lambda *args: True)  # the packet passes too
    cpu = wtrace.render("sponza", 64, 48, optimizations=opt)
    gpu = wtrace.render("sponza", 64, 48, optimizations=opt, device="cuda")
    np.testing.assert_array_equal(gpu.triangle, cpu.triangle)
    np.testing.assert_array_equal(bits(gpu.image), bits(cpu.image))
