"""Tests for wtrace.frame_coherence_map: temporal maps against a brute-force per-frame comparison of the
triangle ids trace() gives each frame, and the spatial coherence beside them (small images, few frames)."""

from __future__ import annotations

import numpy as np
import pytest

import wtrace
from wtrace.accel.device import scene_bvh
from wtrace.geometry.orders import pixel_order

W, H = 24, 20


def _trace_ids(scene, cam) -> np.ndarray:
    """(H, W) triangle ids of one frame from trace(), the plain single-ray kernel."""
    o, d = cam.rays(W, H)
    return wtrace.trace(scene_bvh(scene), o, d).triangle.reshape(H, W)


def _spatial(ids: np.ndarray, order: str) -> float:
    """Spatial coherence from ids alone: each pixel against the one before it in the order."""
    xy = pixel_order(order, W, H)
    seq = ids[xy[:, 1], xy[:, 0]]
    return float((seq[1:] == seq[:-1]).sum()) / (W * H)


@pytest.mark.parametrize("scene_name, kind, step", [("bunny", "orbit", 3.0), ("sponza", "flythrough", 2.0),
                                                     ("conference", "dolly", 0.05)])
def test_temporal_map_equals_brute_force(bundled_scene, scene_name, kind, step) -> None:
    scene = bundled_scene(scene_name)
    path = wtrace.camera_path(scene, kind, frames=4, step=step)
    r = wtrace.frame_coherence_map(scene, path, W, H, "hilbert")
    assert r.frames == 4 and r.triangle.shape == r.same.shape == (4, H, W)
    ids = np.stack([_trace_ids(scene, cam) for cam in path])
    np.testing.assert_array_equal(r.triangle, ids)
    assert not r.same[0].any() and r.temporal[0] == 0.0  # no frame before the first
    for f in range(1, 4):
        expect = np.array([[ids[f, y, x] == ids[f - 1, y, x] for x in range(W)] for y in range(H)])
        np.testing.assert_array_equal(r.same[f], expect)
        assert r.temporal[f] == pytest.approx(expect.mean())
    for f in range(4):
        assert r.spatial[f] == pytest.approx(_spatial(ids[f], "hilbert"))
    assert 0.0 < r.temporal_mean < 1.0  # the camera moved, and not everything changed
    assert r.temporal_mean == pytest.approx(r.temporal[1:].mean())
    assert np.all(r.steps > 0)


def test_still_camera_is_fully_coherent_and_misses_count(bundled_scene) -> None:
    scene = bundled_scene("bunny")
    cam = scene.camera
    away = wtrace.Camera(cam.eye, tuple(2 * np.asarray(cam.eye) - np.asarray(cam.target)), cam.up, cam.fov)
    path = wtrace.CameraPath.from_poses([cam, cam, away, away])
    r = wtrace.frame_coherence_map(scene, path, W, H, "scanline")
    assert r.temporal[1] == 1.0  # the same camera twice: every pixel
    assert (r.triangle[2] == -1).all() and r.temporal[3] == 1.0  # looking away: miss after miss counts
    assert r.temporal[2] == pytest.approx((r.triangle[1] == -1).mean())
    assert r.spatial[3] == pytest.approx((W * H - 1) / (W * H))


def test_switches_and_order_change_no_triangle(bundled_scene) -> None:
    scene = bundled_scene("bunny")
    path = wtrace.camera_path(scene, "orbit", frames=3, step=5.0)
    a = wtrace.frame_coherence_map(scene, path, W, H, "hilbert")
    b = wtrace.frame_coherence_map(scene, path, W, H, "scanline", optimizations="none", threads=2, strand=37)
    np.testing.assert_array_equal(a.triangle, b.triangle)
    np.testing.assert_array_equal(a.same, b.same)  # temporal coherence has no order
    assert b.switches == "none" and a.switches == "pet+seed"
    assert "frames=3" in repr(a)


def test_bad_arguments(bundled_scene) -> None:
    scene = bundled_scene("bunny")
    with pytest.raises(TypeError, match="path must be a wtrace.CameraPath"):
        wtrace.frame_coherence_map(scene, [scene.camera], W, H)
    path = wtrace.camera_path(scene, frames=2)
    with pytest.raises(ValueError, match="width"):
        wtrace.frame_coherence_map(scene, path, 0, H)
    with pytest.raises(ValueError, match="order"):
        wtrace.frame_coherence_map(scene, path, W, H, "zigzag")
