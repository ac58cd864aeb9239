"""Camera paths: the cameras of an animation, one per frame (numpy only).

A :class:`CameraPath` is an immutable tuple of :class:`~wtrace.geometry.camera.Camera`.
It is made by moving one camera (:func:`orbit`, :func:`dolly`, :func:`flythrough`,
each frame 0 the camera itself), from a list of poses (:meth:`CameraPath.from_poses`)
or from a small TOML or JSON file (:meth:`CameraPath.load`; ``docs/formats.md``).
Every bad path -- zero frames, a NaN pose, an eye equal to its target, a file
that is not a path -- raises one :class:`CameraPathError` (a ``ValueError``)
that names the frame, the field or the file.

Writing a path is :func:`wtrace.output.io.write_camera_path` (atomic, as every
file wtrace writes); :meth:`CameraPath.dumps` is its text.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..base.checks import check_int, is_number
from .camera import Camera

__all__ = ["CameraPath", "CameraPathError", "KINDS", "MAX_FRAMES", "MAX_PATH_BYTES", "dolly", "flythrough", "moved", "orbit"]

#: Kinds of path :func:`moved` makes from one camera.
KINDS: tuple[str, ...] = ("orbit", "dolly", "flythrough")
#: Default ``step`` of each kind: degrees per frame (orbit, flythrough), fraction of the view distance per frame (dolly).
DEFAULT_STEP: dict[str, float] = {"orbit": 1.0, "dolly": 0.01, "flythrough": 1.0}
#: Most frames a path may hold.
MAX_FRAMES: int = 100_000
#: Largest path file read (bytes).
MAX_PATH_BYTES: int = 16 << 20
#: What a path file may hold: top-level keys and the keys of one pose.
_TOP_KEYS = ("format", "poses")
_POSE_KEYS = ("eye", "target", "up", "fov")
#: The value of a path file's ``format`` key.
FORMAT = "wtrace-camera-path-1"


class CameraPathError(ValueError):
    """A camera path, its poses or its file is not valid; the message names the frame, field or file."""


@dataclass(frozen=True)
class CameraPath:
    """The cameras of an animation, frame 0 first; at least one.

    Parameters
    ----------
    cameras : sequence of Camera
    """

    cameras: tuple[Camera, ...]

    def __post_init__(self) -> None:
        cams = tuple(self.cameras) if isinstance(self.cameras, (list, tuple)) else None
        if cams is None:
            raise CameraPathError(f"cameras must be a list or tuple of wtrace.Camera, got {type(self.cameras).__name__}")
        if not cams:
            raise CameraPathError("a camera path needs at least one frame, got none")
        if len(cams) > MAX_FRAMES:
            raise CameraPathError(f"a camera path holds at most {MAX_FRAMES} frames, got {len(cams)}")
        for i, c in enumerate(cams):
            if not isinstance(c, Camera):
                raise CameraPathError(f"cameras[{i}] (frame {i}) must be a wtrace.Camera, got {type(c).__name__}")
        object.__setattr__(self, "cameras", cams)

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self) -> Iterator[Camera]:
        return iter(self.cameras)

    def __getitem__(self, i: int) -> Camera:
        return self.cameras[i]

    # ------------------------------------------------------------ poses
    @classmethod
    def from_poses(cls, poses: Sequence[Any]) -> "CameraPath":
        """A path from a list of poses, one per frame.

        Each pose is a :class:`Camera`, a mapping with ``eye``, ``target`` and
        optionally ``up`` (default ``[0, 1, 0]``) and ``fov`` (default 45), or
        a sequence ``(eye, target[, up[, fov]])``.

        Raises
        ------
        CameraPathError
            No poses, or a pose that is not a camera (``frame k: ...`` names it and the field).
        """
        if isinstance(poses, (str, bytes, Mapping)) or not isinstance(poses, Sequence):
            raise CameraPathError(f"poses must be a list of poses, got {type(poses).__name__}")
        return cls(tuple(_pose(p, f"frame {i}") for i, p in enumerate(poses)))

    def poses(self) -> list[dict[str, Any]]:
        """One ``{"eye", "target", "up", "fov"}`` dict of plain floats per frame (what a file holds)."""
        return [{"eye": list(c.eye), "target": list(c.target), "up": list(c.up), "fov": c.fov} for c in self.cameras]

    # ------------------------------------------------------------- files
    def dumps(self, fmt: str = "toml") -> str:
        """The path file's text, ``fmt`` ``"toml"`` or ``"json"`` (floats written exactly: they read back equal)."""
        if fmt == "json":
            return json.dumps({"format": FORMAT, "poses": self.poses()}, indent=1) + "\n"
        if fmt != "toml":
            raise CameraPathError(f"fmt must be 'toml' or 'json', got {fmt!r}")
        lines = [f'format = "{FORMAT}"', ""]
        for pose in self.poses():
            lines.append("[[poses]]")
            for key in ("eye", "target", "up"):
                lines.append(f"{key} = [{', '.join(repr(float(v)) for v in pose[key])}]")
            lines.append(f"fov = {float(pose['fov'])!r}")
            lines.append("")
        return "\n".join(lines)

    @classmethod
    def loads(cls, text: str, fmt: str = "toml", where: str = "camera path") -> "CameraPath":
        """A path from the text of a path file (``where`` names it in errors)."""
        try:
            if fmt == "json":
                doc = json.loads(text)
            elif fmt == "toml":
                doc = tomllib.loads(text)
            else:
                raise CameraPathError(f"fmt must be 'toml' or 'json', got {fmt!r}")
        except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
            raise CameraPathError(f"{where}: not a camera path: {fmt.upper()} syntax error: {exc}") from None
        if not isinstance(doc, dict):
            raise CameraPathError(f"{where}: not a camera path: expected a table with a 'poses' list")
        if doc.get("format") != FORMAT or "poses" not in doc:
            raise CameraPathError(f"{where}: not a camera path: needs format = \"{FORMAT}\" and a 'poses' list")
        unknown = sorted(set(doc) - set(_TOP_KEYS))
        if unknown:
            raise CameraPathError(f"{where}: unknown field(s) {', '.join(unknown)} (known: {', '.join(_TOP_KEYS)})")
        poses = doc["poses"]
        if not isinstance(poses, list) or not all(isinstance(p, dict) for p in poses):
            raise CameraPathError(f"{where}: 'poses' must be a list of tables ([[poses]])")
        try:
            return cls.from_poses(poses)
        except CameraPathError as exc:
            raise CameraPathError(f"{where}: {exc}") from None

    @classmethod
    def load(cls, file: str | Path) -> "CameraPath":
        """Read a ``.toml`` or ``.json`` path file (:meth:`dumps`'s format; ``docs/formats.md``).

        Raises
        ------
        CameraPathError
            The file is missing, too large, not UTF-8, of another extension, or not a valid path.
        """
        p = Path(file)
        fmt = p.suffix.lower().lstrip(".")
        if fmt not in ("toml", "json"):
            raise CameraPathError(f"{p}: a camera path file ends in .toml or .json")
        try:
            with open(p, "rb") as f:
                data = f.read(MAX_PATH_BYTES + 1)
        except OSError as exc:
            raise CameraPathError(f"{p}: cannot read the camera path: {exc.strerror or exc}") from None
        if len(data) > MAX_PATH_BYTES:
            raise CameraPathError(f"{p}: not a camera path: larger than {MAX_PATH_BYTES} bytes")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise CameraPathError(f"{p}: not a camera path: not UTF-8 text") from None
        return cls.loads(text, fmt, str(p))


def _pose(pose: Any, where: str) -> Camera:
    """One pose as a Camera; a ``CameraPathError`` naming ``where`` and the field otherwise."""
    if isinstance(pose, Camera):
        return pose
    if isinstance(pose, Mapping):
        unknown = sorted(set(pose) - set(_POSE_KEYS))
        if unknown:
            raise CameraPathError(f"{where}: unknown field(s) {', '.join(map(str, unknown))} (known: {', '.join(_POSE_KEYS)})")
        missing = [k for k in ("eye", "target") if k not in pose]
        if missing:
            raise CameraPathError(f"{where}: missing field '{missing[0]}'")
        fields = dict(pose)
    elif isinstance(pose, Sequence) and not isinstance(pose, (str, bytes)) and 2 <= len(pose) <= 4:
        fields = dict(zip(_POSE_KEYS, pose))
    else:
        raise CameraPathError(f"{where}: a pose is a Camera, a table of eye, target, up, fov or (eye, target[, up[, fov]]), "
                              f"got {type(pose).__name__}")
    if "fov" in fields and not is_number(fields["fov"]):
        raise CameraPathError(f"{where}: fov must be a number, got {fields['fov']!r}")
    try:
        return Camera(**fields)
    except (TypeError, ValueError) as exc:
        raise CameraPathError(f"{where}: {exc}") from None


# ----------------------------------------------------------------- moving a camera
def _rotation(axis: np.ndarray, degrees: float) -> np.ndarray:
    """3x3 float64 rotation by ``degrees`` about the unit ``axis`` (right-handed)."""
    a = math.radians(degrees)
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(a) * k + (1.0 - math.cos(a)) * (k @ k)


def _turned(camera: Camera, centre: np.ndarray, frames: int, step: float) -> CameraPath:
    """The camera turned rigidly about the vertical (``camera.up``) axis through ``centre``, ``step`` degrees a frame."""
    up = np.asarray(camera.up, np.float64)
    up /= np.linalg.norm(up)
    eye, target = np.asarray(camera.eye, np.float64), np.asarray(camera.target, np.float64)
    cams = [camera]
    for i in range(1, frames):
        r = _rotation(up, step * i)
        cams.append(Camera(tuple(centre + r @ (eye - centre)), tuple(centre + r @ (target - centre)), camera.up, camera.fov))
    return CameraPath(tuple(cams))


def _check(camera: Any, frames: Any, step: Any) -> tuple[int, float]:
    if not isinstance(camera, Camera):
        raise CameraPathError(f"camera must be a wtrace.Camera, got {type(camera).__name__}")
    try:
        frames = check_int(frames, "frames", 1, MAX_FRAMES)
    except ValueError as exc:
        raise CameraPathError(str(exc)) from None
    if not is_number(step) or not math.isfinite(float(step)):
        raise CameraPathError(f"step must be a finite number, got {step!r}")
    return frames, float(step)


def orbit(camera: Camera, frames: int, step: float = DEFAULT_STEP["orbit"]) -> CameraPath:
    """The camera orbiting its target about the vertical axis, ``step`` degrees per frame (positive: counter-clockwise seen from above)."""
    frames, step = _check(camera, frames, step)
    return _turned(camera, np.asarray(camera.target, np.float64), frames, step)


def flythrough(camera: Camera, frames: int, step: float = DEFAULT_STEP["flythrough"]) -> CameraPath:
    """The camera flying a level circle, looking ahead along it, turning ``step`` degrees per frame.

    The circle's radius is half the eye-target distance, so the eye moves
    forward at first, towards the target, and the view sweeps the scene.
    """
    frames, step = _check(camera, frames, step)
    up = np.asarray(camera.up, np.float64)
    up /= np.linalg.norm(up)
    _, _, forward = camera.basis()
    heading = forward - np.dot(forward, up) * up
    heading /= np.linalg.norm(heading)  # non-zero: Camera refuses an up parallel to the view
    radius = 0.5 * float(np.linalg.norm(np.subtract(camera.target, camera.eye)))
    side = np.cross(up, heading) if step >= 0 else -np.cross(up, heading)
    return _turned(camera, np.asarray(camera.eye, np.float64) + radius * side, frames, step)


def dolly(camera: Camera, frames: int, step: float = DEFAULT_STEP["dolly"]) -> CameraPath:
    """The camera moving along its view direction (eye and target together), ``step`` view distances per frame (negative: back)."""
    frames, step = _check(camera, frames, step)
    eye, target = np.asarray(camera.eye, np.float64), np.asarray(camera.target, np.float64)
    move = step * (target - eye)
    cams = [camera] + [Camera(tuple(eye + i * move), tuple(target + i * move), camera.up, camera.fov) for i in range(1, frames)]
    return CameraPath(tuple(cams))


def moved(camera: Camera, kind: str = "orbit", frames: int = 30, step: float | None = None) -> CameraPath:
    """The path of one of :data:`KINDS` from ``camera`` (``step`` default :data:`DEFAULT_STEP` of the kind)."""
    if kind not in KINDS:
        raise CameraPathError(f"unknown camera path kind {kind!r}; valid: {', '.join(KINDS)}")
    make = {"orbit": orbit, "dolly": dolly, "flythrough": flythrough}[kind]
    return make(camera, frames, DEFAULT_STEP[kind] if step is None else step)
