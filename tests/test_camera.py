"""Tests for wtrace.geometry.camera.Camera (numpy only)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from wtrace.geometry.camera import Camera


def _cam() -> Camera:
    return Camera(eye=(1.0, 2.0, 3.0), target=(0.5, 1.5, -2.0), up=(0.0, 1.0, 0.0), fov=50.0)


def test_rays_shapes_and_dtypes() -> None:
    o, d = _cam().rays(7, 5)
    assert o.shape == (35, 3) and d.shape == (35, 3)
    assert o.dtype == np.float32 and d.dtype == np.float32
    np.testing.assert_array_equal(o, np.tile(np.float32([1.0, 2.0, 3.0]), (35, 1)))


def test_rays_unit_length() -> None:
    _, d = _cam().rays(33, 17)
    np.testing.assert_allclose(np.linalg.norm(d.astype(np.float64), axis=1), 1.0, atol=1e-6)


@pytest.mark.parametrize("w,h", [(1, 1), (5, 3), (9, 15), (101, 51)])
def test_centre_pixel_is_forward_for_odd_sizes(w: int, h: int) -> None:
    cam = _cam()
    _, d = cam.rays(w, h)
    _, _, fwd = cam.basis()
    np.testing.assert_allclose(d[(h // 2) * w + w // 2], fwd, atol=1e-6)


def test_basis_orthonormal_right_handed() -> None:
    r, u, f = _cam().basis()
    m = np.stack([r, u, f])
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(r, u), -f, atol=1e-12)  # right x up = -forward
    assert u[1] > 0.9


def test_hand_computed_corner_ray() -> None:
    # Looking down -Z with +Y up, fov 90 -> tan(45) = 1, aspect 2.
    cam = Camera(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov=90.0)
    r, u, f = cam.basis()
    np.testing.assert_allclose(r, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(u, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(f, [0, 0, -1], atol=1e-12)
    _, d = cam.rays(4, 2)
    # pixel (0, 0): u = (0.5/4*2 - 1) * 2 = -1.5, v = 1 - 0.5/2*2 = 0.5
    expect = np.array([-1.5, 0.5, -1.0]) / math.sqrt(3.5)
    np.testing.assert_allclose(d[0], expect, atol=1e-6)
    # bottom-right pixel (3, 1) mirrors it
    np.testing.assert_allclose(d[1 * 4 + 3], expect * [-1, -1, 1], atol=1e-6)


def test_pixel_ray_matches_rays() -> None:
    cam = _cam()
    w, h = 13, 7
    o, d = cam.rays(w, h)
    for x, y in [(0, 0), (12, 0), (0, 6), (12, 6), (5, 3), (7, 2)]:
        po, pd = cam.pixel_ray(x, y, w, h)
        assert po.dtype == np.float32 and pd.dtype == np.float32
        np.testing.assert_array_equal(po, o[y * w + x])
        np.testing.assert_array_equal(pd, d[y * w + x])


def test_row_zero_is_top_and_x_zero_is_left() -> None:
    cam = Camera(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=60.0)
    w, h = 8, 6
    _, d = cam.rays(w, h)
    col = d.reshape(h, w, 3)[:, 3, 1]  # y-component down one column
    assert np.all(np.diff(col) < 0)
    row = d.reshape(h, w, 3)[2, :, 0]  # x-component along one row
    assert np.all(np.diff(row) > 0)


def test_aspect_ratio_horizontal_extent() -> None:
    cam = Camera(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), fov=60.0)
    w, h = 200, 100
    _, d = cam.rays(w, h)
    d = d.reshape(h, w, 3).astype(np.float64)
    # tangent of the left/right-edge pixel centres is aspect * tan(fov/2) * (1 - 1/w)
    t = math.tan(math.radians(30.0))
    x_edge = d[h // 2, -1, 0] / -d[h // 2, -1, 2]
    assert x_edge == pytest.approx(2.0 * t * (1 - 1 / w), rel=1e-5)
    y_top = d[0, w // 2, 1] / -d[0, w // 2, 2]
    assert y_top == pytest.approx(t * (1 - 1 / h), rel=1e-5)


@pytest.mark.parametrize("bad", [0, -1, 16385, 2.5, "8", None, True, np.float64(8.0)])
@pytest.mark.parametrize("which", ["width", "height"])
def test_bad_image_size_raises(bad: object, which: str) -> None:
    args = {"width": 8, "height": 8, which: bad}
    with pytest.raises(ValueError, match=which):
        _cam().rays(args["width"], args["height"])
    with pytest.raises(ValueError, match=which):
        _cam().pixel_ray(0, 0, args["width"], args["height"])


def test_numpy_int_sizes_accepted_and_limits() -> None:
    o, _ = _cam().rays(np.int64(3), np.int32(2))
    assert o.shape == (6, 3)
    o, _ = Camera((0, 0, 0), (0, 0, -1)).rays(16384, 1)
    assert o.shape == (16384, 3)


def test_pixel_ray_out_of_image() -> None:
    with pytest.raises(ValueError, match="x"):
        _cam().pixel_ray(4, 0, 4, 4)
    with pytest.raises(ValueError, match="y"):
        _cam().pixel_ray(0, -1, 4, 4)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(eye=(1, 2, 3), target=(1, 2, 3)), "differ"),
        (dict(eye=(0, 0, 0), target=(0, 5, 0), up=(0, 1, 0)), "parallel"),
        (dict(eye=(0, 0, 0), target=(0, -5, 0), up=(0, 2, 0)), "parallel"),
        (dict(eye=(0, 0, 0), target=(0, 0, -1), up=(0, 0, 0)), "up"),
        (dict(eye=(0, 0, 0), target=(0, 0, -1), fov=0.0), "fov"),
        (dict(eye=(0, 0, 0), target=(0, 0, -1), fov=180.0), "fov"),
        (dict(eye=(0, 0, 0), target=(0, 0, -1), fov=-10.0), "fov"),
        (dict(eye=(0, 0, 0), target=(0, 0, -1), fov=float("nan")), "fov"),
        (dict(eye=(0, 0, float("nan")), target=(0, 0, -1)), "eye"),
        (dict(eye=(0, 0, 0), target=(0, float("inf"), -1)), "target"),
        (dict(eye=(0, 0, 0), target=(0, 0, -1), up=(0, float("nan"), 0)), "up"),
        (dict(eye=(0, 0), target=(0, 0, -1)), "eye"),
    ],
)
def test_bad_camera_raises(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Camera(**kwargs)


def test_camera_is_frozen_and_normalises_fields() -> None:
    cam = Camera(eye=np.array([1, 2, 3]), target=[0, 0, 0], up=(0, 1, 0), fov=40)
    assert cam.eye == (1.0, 2.0, 3.0) and isinstance(cam.eye[0], float)
    assert cam.target == (0.0, 0.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.fov = 10.0  # type: ignore[misc]
    assert cam == Camera((1, 2, 3), (0, 0, 0), (0, 1, 0), 40.0)


@pytest.mark.parametrize("up", [(0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)])
def test_framing_sees_whole_box(up: tuple[float, float, float]) -> None:
    lo = np.array([-1.0, 2.0, 0.5])
    hi = np.array([3.0, 2.5, 4.0])
    cam = Camera.framing(lo, hi, fov=40.0, up=up)
    r, u, f = cam.basis()
    np.testing.assert_allclose(cam.target, 0.5 * (lo + hi))
    assert np.dot(u, up) > 0.5  # upright
    t = math.tan(math.radians(20.0))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    rel = corners - np.asarray(cam.eye)
    depth = rel @ f
    assert np.all(depth > 0)
    assert np.all(np.abs(rel @ r) / depth < t)  # fits horizontally even at aspect 1
    assert np.all(np.abs(rel @ u) / depth < t)


def test_framing_degenerate_and_bad_boxes() -> None:
    cam = Camera.framing((1, 1, 1), (1, 1, 1))
    assert cam.target == (1.0, 1.0, 1.0) and cam.eye != cam.target
    with pytest.raises(ValueError):
        Camera.framing((1, 0, 0), (0, 1, 1))
    with pytest.raises(ValueError):
        Camera.framing((0, 0, 0), (1, 1, float("inf")))
