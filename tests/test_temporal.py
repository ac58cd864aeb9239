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


@pytest.mark.parametrize("scene_name", ["bunny", "conference"])
def test_frame_seed_changes_no_hit_only_the_work(bundled_scene, scene_name) -> None:
    scene = bundled_scene(scene_name)
    path = wtrace.camera_path(scene, "orbit", frames=3, step=0.5)
    seeded = wtrace.frame_coherence_map(scene, path, W, H, frame_seed=True, threads=2)
    plain = wtrace.frame_coherence_map(scene, path, W, H, frame_seed=True, optimizations="pet")
    spatial = wtrace.frame_coherence_map(scene, path, W, H)
    ids = np.stack([_trace_ids(scene, cam) for cam in path])
    for r in (seeded, plain, spatial):
        np.testing.assert_array_equal(r.triangle, ids)
        np.testing.assert_array_equal(r.same, spatial.same)
        np.testing.assert_allclose(r.spatial, [_spatial(i, "hilbert") for i in ids])
    assert (seeded.seeding, plain.seeding, spatial.seeding) == ("frame", "none", "spatial")
    assert seeded.steps[0] == plain.steps[0]  # frame 0 has nothing to seed from
    assert not np.array_equal(seeded.steps, plain.steps)
    # A still camera: each seed is the ray's own hit, so the walk only visits boxes it would have visited
    # anyway (the cull bound starts at the final t); the seed costs at most its one test per hit ray.
    still = wtrace.CameraPath.from_poses([scene.camera, scene.camera])
    a = wtrace.frame_coherence_map(scene, still, W, H, frame_seed=True)
    b = wtrace.frame_coherence_map(scene, still, W, H, frame_seed=True, optimizations="pet")
    assert a.steps[1] <= b.steps[1] + (a.triangle[1] >= 0).mean()
    if scene_name == "conference":  # every ray hits, deep in the tree: the seed pays
        assert a.steps[1] < b.steps[1] - 1.0


def test_frame_seed_on_rays_through_shared_edges() -> None:
    """A fan of triangles around one vertex, seen head-on with the camera's rays crossing edges and the
    vertex: seeded or not, every hit is trace()'s (the smallest (t, id))."""
    k = 8
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    v = np.vstack([[0.0, 0.0, 0.0], np.c_[np.cos(ang), np.sin(ang), np.zeros(k)]]).astype(np.float32)
    f = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)], np.int32)
    f = np.vstack([f, f])  # every triangle twice: exact ties in t everywhere
    cam = wtrace.Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 30.0)
    scene = wtrace.Scene(name="fan", vertices=v, faces=f, camera=cam, lights=[wtrace.Light((0, 0, 3), (1, 1, 1))],
                         materials=[wtrace.Material("m", "diffuse", (0.5, 0.5, 0.5))], material_ids=np.zeros(len(f), np.int32),
                         mesh_triangles=len(f), path=None, description="", default_material=0)
    path = wtrace.CameraPath.from_poses([cam, cam, wtrace.Camera((0.0, 0.0, 2.5), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 30.0)])
    r = wtrace.frame_coherence_map(scene, path, 17, 17, frame_seed=True)
    for frame, c in enumerate(path):
        o, d = c.rays(17, 17)
        np.testing.assert_array_equal(r.triangle[frame].reshape(-1), wtrace.trace(scene_bvh(scene), o, d).triangle)
    assert (r.triangle[0] < k).all()  # the lower id of each duplicated pair wins
    assert r.temporal[1] == 1.0
