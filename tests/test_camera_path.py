"""Tests for wtrace.geometry.path (camera paths) and their files: motion checked by hand-computed geometry,
files read back equal, every bad path one CameraPathError (numpy only, fast)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import wtrace
from wtrace.geometry.camera import Camera
from wtrace.geometry.path import FORMAT, CameraPath, CameraPathError, dolly, flythrough, moved, orbit
from wtrace.output.io import OutputError, write_camera_path

CAM = Camera(eye=(1.0, 2.0, 3.0), target=(0.5, 1.0, -2.0), up=(0.0, 1.0, 0.0), fov=50.0)


def _horizontal(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return np.array([v[0], v[2]])


def _angle(a, b) -> float:
    """Signed angle (degrees) from a to b in the x-z plane, counter-clockwise seen from +y (about +y)."""
    a, b = _horizontal(a), _horizontal(b)
    # rotation about +y by t maps (x, z) to (x cos t + z sin t, -x sin t + z cos t)
    return math.degrees(math.atan2(a[1] * b[0] - a[0] * b[1], a[0] * b[0] + a[1] * b[1]))


def test_orbit_turns_about_the_target() -> None:
    path = orbit(CAM, 6, 7.5)
    assert len(path) == 6 and path[0] == CAM
    r0 = np.subtract(CAM.eye, CAM.target)
    for i, cam in enumerate(path):
        np.testing.assert_allclose(cam.target, CAM.target)
        r = np.subtract(cam.eye, cam.target)
        assert np.linalg.norm(r) == pytest.approx(np.linalg.norm(r0))
        assert r[1] == pytest.approx(r0[1])  # level: height above the target kept
        assert _angle(r0, r) == pytest.approx(7.5 * i)
        assert cam.up == CAM.up and cam.fov == CAM.fov
    back = orbit(CAM, 5, 90.0)[4]  # a full turn comes back
    np.testing.assert_allclose(back.eye, CAM.eye, atol=1e-12)


def test_dolly_moves_along_the_view() -> None:
    path = dolly(CAM, 4, 0.25)
    d = np.subtract(CAM.target, CAM.eye)
    for i, cam in enumerate(path):
        np.testing.assert_allclose(cam.eye, np.add(CAM.eye, 0.25 * i * d))
        np.testing.assert_allclose(cam.target, np.add(CAM.target, 0.25 * i * d))
        np.testing.assert_allclose(cam.basis()[2], CAM.basis()[2])
    np.testing.assert_allclose(dolly(CAM, 2, -1.0)[1].eye, np.subtract(CAM.eye, d))


def test_flythrough_looks_ahead_along_a_level_circle() -> None:
    step = 2.0
    path = flythrough(CAM, 40, step)
    heading = _horizontal(CAM.basis()[2])
    heading /= np.linalg.norm(heading)
    move = _horizontal(np.subtract(path[1].eye, path[0].eye))
    assert np.dot(move / np.linalg.norm(move), heading) == pytest.approx(math.cos(math.radians(step / 2)))
    radius = 0.5 * np.linalg.norm(np.subtract(CAM.target, CAM.eye))
    # the chord of one step on a circle of that radius
    assert np.linalg.norm(move) == pytest.approx(2 * radius * math.sin(math.radians(step / 2)))
    for i, cam in enumerate(path):
        assert cam.eye[1] == pytest.approx(CAM.eye[1])
        assert _angle(CAM.basis()[2], cam.basis()[2]) == pytest.approx(step * i)
        assert np.linalg.norm(np.subtract(cam.target, cam.eye)) == pytest.approx(2 * radius)
    # a right turn mirrors it
    right = flythrough(CAM, 3, -step)
    assert _angle(CAM.basis()[2], right[2].basis()[2]) == pytest.approx(-2 * step)


def test_camera_path_of_a_scene(bundled_scene) -> None:
    scene = bundled_scene("bunny")
    for kind in ("orbit", "dolly", "flythrough"):
        path = wtrace.camera_path(scene, kind, frames=3)
        assert path == moved(scene.camera, kind, 3) and path[0] == scene.camera
    assert wtrace.camera_path("bunny", "orbit", 2, 10.0) == orbit(scene.camera, 2, 10.0)
    assert wtrace.camera_path(scene, frames=2, camera=CAM)[0] == CAM


def test_from_poses_accepts_cameras_tables_and_tuples() -> None:
    other = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 45.0)
    path = CameraPath.from_poses([CAM, {"eye": [0, 0, 5], "target": [0, 0, 0]}, ([0, 0, 5], [0, 0, 0], [0, 1, 0], 45)])
    assert list(path) == [CAM, other, other]


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_file_round_trip(tmp_path, fmt) -> None:
    path = orbit(CAM, 5, 1.0 / 3.0)
    out = write_camera_path(tmp_path / f"p.{fmt}", path)
    assert CameraPath.load(out) == path  # every float back exactly
    doc = json.loads(out.read_text()) if fmt == "json" else __import__("tomllib").loads(out.read_text())
    assert doc["format"] == FORMAT and len(doc["poses"]) == 5
    with pytest.raises(OutputError, match=".toml, .json"):
        write_camera_path(tmp_path / "p.txt", path)
    with pytest.raises(TypeError, match="camera_path"):
        write_camera_path(tmp_path / "p.toml", [CAM])


@pytest.mark.parametrize("frames", [0, -3, 1.5, True, "4", None])
def test_bad_frame_counts(frames) -> None:
    with pytest.raises(CameraPathError, match="frames"):
        orbit(CAM, frames)
    with pytest.raises(CameraPathError, match="frames"):
        wtrace.camera_path("bunny", "dolly", frames)


def test_bad_paths_one_clear_error() -> None:
    cases = [
        (lambda: CameraPath.from_poses([]), "at least one frame"),
        (lambda: CameraPath(()), "at least one frame"),
        (lambda: CameraPath.from_poses([CAM, {"eye": [0, float("nan"), 1], "target": [0, 0, 0]}]), "frame 1: eye must be finite"),
        (lambda: CameraPath.from_poses([([1, 2, 3], [1, 2, 3])]), "frame 0: eye and target must differ"),
        (lambda: CameraPath.from_poses([{"eye": [0, 0, 1]}]), "frame 0: missing field 'target'"),
        (lambda: CameraPath.from_poses([{"eye": [0, 0, 1], "target": [0, 0, 0], "colour": 1}]), "unknown field"),
        (lambda: CameraPath.from_poses([{"eye": [0, 0, 1], "target": [0, 0, 0], "fov": "wide"}]), "fov must be a number"),
        (lambda: CameraPath.from_poses([{"eye": [0, 1, 0], "target": [0, 0, 0]}]), "parallel"),
        (lambda: CameraPath.from_poses([42]), "frame 0: a pose is"),
        (lambda: CameraPath.from_poses("poses"), "poses must be a list"),
        (lambda: CameraPath([CAM, "x"]), r"cameras\[1\] \(frame 1\) must be a wtrace.Camera"),
        (lambda: orbit(CAM, 3, float("nan")), "step must be a finite number"),
        (lambda: moved(CAM, "spiral", 3), "unknown camera path kind 'spiral'"),
        (lambda: wtrace.camera_path("bunny", "zoom"), "valid: orbit, dolly, flythrough"),
        (lambda: orbit("camera", 3), "camera must be a wtrace.Camera"),
    ]
    for make, message in cases:
        with pytest.raises(CameraPathError, match=message):
            make()
    assert issubclass(CameraPathError, ValueError)


def test_files_that_are_not_paths(tmp_path) -> None:
    good = orbit(CAM, 2).dumps()
    files = {
        "syntax.toml": ("eye = [1, 2", "TOML syntax error"),
        "descriptor.toml": ('name = "x"\nmesh = "a.ply"\n', "not a camera path"),
        "no_poses.json": (json.dumps({"format": FORMAT}), "not a camera path"),
        "list.json": ("[1, 2, 3]", "not a camera path"),
        "poses_not_tables.toml": (f'format = "{FORMAT}"\nposes = [1, 2]\n', "list of tables"),
        "extra.toml": (good + "\n[extra]\nspeed = 3\n", "unknown field"),
        "nan.toml": (good.replace("eye = [1.0, 2.0, 3.0]", "eye = [nan, 2.0, 3.0]"), "frame 0: eye must be finite"),
        "empty.toml": (f'format = "{FORMAT}"\nposes = []\n', "at least one frame"),
    }
    for name, (text, message) in files.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(CameraPathError, match=message) as err:
            CameraPath.load(p)
        assert str(p) in str(err.value)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(CameraPathError, match="not UTF-8"):
        CameraPath.load(binary)
    with pytest.raises(CameraPathError, match="cannot read"):
        CameraPath.load(tmp_path / "missing.toml")
    with pytest.raises(CameraPathError, match=r"ends in \.toml or \.json"):
        CameraPath.load(tmp_path / "path.txt")
    with pytest.raises(CameraPathError, match="not a camera path"):  # a scene descriptor is not a path
        CameraPath.load(Path(__file__).resolve().parents[1] / "scenes" / "bunny.toml")
