"""Pinhole camera that generates primary rays (numpy only).

Conventions
-----------
* Right-handed: ``forward = normalize(target - eye)``,
  ``right = normalize(forward x up)``, ``true_up = right x forward``.
* Image pixels are numbered row-major, ``index = y * width + x``; ``y = 0`` is
  the **top** row of the image and ``x = 0`` the left column.
* Rays pass through pixel centres ``(x + 0.5, y + 0.5)``; ``fov`` is the
  vertical field of view in degrees and the aspect ratio is ``width / height``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..base.checks import as_array, check_int, is_number
from .orders import MAX_SIZE, check_image_size

__all__ = ["Camera", "MAX_IMAGE_SIZE"]

#: Largest accepted image width or height, in pixels.
MAX_IMAGE_SIZE: int = MAX_SIZE

Vec3 = tuple[float, float, float]


def as_vec3(value: Sequence[float] | np.ndarray, name: str) -> Vec3:
    """Convert ``value`` to a finite 3-tuple of floats or raise ``ValueError`` (bools and strings are not numbers)."""
    arr = as_array(value, name).astype(np.float64)
    if arr.shape != (3,):
        raise ValueError(f"{name} must be 3 numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _image_size(value: object, name: str) -> int:
    """Validate an image dimension (the rule shared with the traversal orders)."""
    return check_image_size(name, value)


@dataclass(frozen=True)
class Camera:
    """Pinhole camera.

    Parameters
    ----------
    eye : tuple of 3 float
        Camera position (world space).
    target : tuple of 3 float
        Point the camera looks at; must differ from ``eye``.
    up : tuple of 3 float
        Approximate up direction; must not be parallel to ``target - eye``.
    fov : float
        Vertical field of view in degrees, in the open interval (0, 180).

    Raises
    ------
    ValueError
        On non-finite values, ``eye == target``, ``up`` parallel to the view
        direction (or zero), or ``fov`` outside (0, 180).
    """

    eye: Vec3
    target: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 45.0

    def __post_init__(self) -> None:
        eye = as_vec3(self.eye, "eye")
        target = as_vec3(self.target, "target")
        up = as_vec3(self.up, "up")
        if not is_number(self.fov):
            raise ValueError(f"fov must be a number, got {self.fov!r}")
        fov = float(self.fov)
        if not math.isfinite(fov) or not 0.0 < fov < 180.0:
            raise ValueError(f"fov must be in (0, 180) degrees, got {self.fov!r}")
        d = np.subtract(target, eye)
        dn = float(np.linalg.norm(d))
        if dn == 0.0 or dn <= 1e-12 * max(1.0, float(np.abs(eye).max())):
            raise ValueError(f"eye and target must differ, both are {list(eye)}")
        un = float(np.linalg.norm(up))
        if un == 0.0:
            raise ValueError("up must be a non-zero vector")
        s = float(np.linalg.norm(np.cross(d / dn, np.asarray(up) / un)))
        if s < 1e-6:
            raise ValueError(f"up {list(up)} is parallel to the view direction {(d / dn).tolist()}")
        object.__setattr__(self, "eye", eye)
        object.__setattr__(self, "target", target)
        object.__setattr__(self, "up", up)
        object.__setattr__(self, "fov", fov)

    # ------------------------------------------------------------------ basis
    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Orthonormal camera frame.

        Returns
        -------
        right, true_up, forward : ndarray, shape (3,), float64
            Unit vectors; ``forward`` points from ``eye`` to ``target``,
            ``right = forward x up`` (normalised), ``true_up = right x forward``.
        """
        forward = np.subtract(self.target, self.eye).astype(np.float64)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, np.asarray(self.up, dtype=np.float64))
        right /= np.linalg.norm(right)
        true_up = np.cross(right, forward)
        true_up /= np.linalg.norm(true_up)
        return right, true_up, forward

    # ------------------------------------------------------------------- rays
    def _directions(
        self, xs: np.ndarray, ys: np.ndarray, width: int, height: int
    ) -> np.ndarray:
        """Unit float32 directions, shape (N, 3), for integer pixel coords ``xs, ys``."""
        right, true_up, forward = self.basis()
        tan_half = math.tan(math.radians(self.fov) * 0.5)
        aspect = width / height
        u = ((xs.astype(np.float64) + 0.5) / width * 2.0 - 1.0) * (tan_half * aspect)
        v = (1.0 - (ys.astype(np.float64) + 0.5) / height * 2.0) * tan_half
        d = forward[None, :] + u[:, None] * right[None, :] + v[:, None] * true_up[None, :]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d.astype(np.float32)

    def rays(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Primary rays for every pixel.

        Parameters
        ----------
        width, height : int
            Image size in pixels, each in ``1..16384``.

        Returns
        -------
        origins : ndarray, shape (height*width, 3), float32
            All equal to ``eye``.
        directions : ndarray, shape (height*width, 3), float32
            Unit directions through pixel centres, row-major
            (``index = y * width + x``, ``y = 0`` is the top row).

        Raises
        ------
        ValueError
            If ``width`` or ``height`` is not an int in ``1..16384``.
        """
        width = _image_size(width, "width")
        height = _image_size(height, "height")
        ys, xs = np.divmod(np.arange(width * height, dtype=np.int64), width)
        dirs = self._directions(xs, ys, width, height)
        origins = np.empty_like(dirs)
        origins[:] = np.asarray(self.eye, dtype=np.float32)
        return origins, dirs

    def rays_at(self, xs: np.ndarray, ys: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Primary rays through the pixels ``(xs[k], ys[k])``: a chunk of a frame, streamed.

        Identical (bit for bit) to ``rays(width, height)`` at ``ys * width + xs``,
        without making the whole frame's rays.  Coordinates are not checked
        (callers pass pixels of a traversal order).

        Returns
        -------
        origins, directions : ndarray, shape (len(xs), 3), float32
        """
        width = _image_size(width, "width")
        height = _image_size(height, "height")
        dirs = self._directions(np.asarray(xs), np.asarray(ys), width, height)
        origins = np.empty_like(dirs)
        origins[:] = np.asarray(self.eye, dtype=np.float32)
        return origins, dirs

    def pixel_ray(self, x: int, y: int, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """The primary ray through pixel ``(x, y)``.

        Identical (bit for bit) to ``rays(width, height)[k][y * width + x]``.

        Returns
        -------
        origin, direction : ndarray, shape (3,), float32

        Raises
        ------
        ValueError
            If the size is invalid or ``(x, y)`` lies outside the image.
        """
        width = _image_size(width, "width")
        height = _image_size(height, "height")
        x, y = check_int(x, "x", 0, width - 1), check_int(y, "y", 0, height - 1)
        d = self._directions(np.array([x]), np.array([y]), width, height)[0]
        return np.asarray(self.eye, dtype=np.float32), d

    # ---------------------------------------------------------------- framing
    @classmethod
    def framing(
        cls,
        lo: Sequence[float] | np.ndarray,
        hi: Sequence[float] | np.ndarray,
        fov: float = 45.0,
        up: Sequence[float] = (0.0, 1.0, 0.0),
    ) -> "Camera":
        """A default camera that frames the axis-aligned box ``[lo, hi]``.

        The camera looks at the box centre from a front, slightly raised and
        slightly sideways direction, far enough that the box's bounding sphere
        fits the vertical field of view (so the whole box is visible for any
        aspect ratio >= 1).

        Parameters
        ----------
        lo, hi : array_like, shape (3,)
            Box corners, ``lo <= hi`` component-wise, finite.
        fov : float
            Vertical field of view, degrees.
        up : array_like, shape (3,)
            World up direction.

        Returns
        -------
        Camera
        """
        lo_v = np.asarray(as_vec3(lo, "lo"))
        hi_v = np.asarray(as_vec3(hi, "hi"))
        if np.any(lo_v > hi_v):
            raise ValueError(f"lo {lo_v.tolist()} must be <= hi {hi_v.tolist()}")
        up_v = np.asarray(as_vec3(up, "up"))
        if np.linalg.norm(up_v) == 0.0:
            raise ValueError("up must be a non-zero vector")
        fov_f = float(fov)
        if not math.isfinite(fov_f) or not 0.0 < fov_f < 180.0:
            raise ValueError(f"fov must be in (0, 180) degrees, got {fov!r}")
        up_v = up_v / np.linalg.norm(up_v)
        centre = 0.5 * (lo_v + hi_v)
        radius = 0.5 * float(np.linalg.norm(hi_v - lo_v))
        if radius <= 0.0:
            radius = max(1e-3, 1e-3 * float(np.abs(centre).max()))
        # "back": the world axis least aligned with up, made perpendicular to it.
        axes = np.eye(3)
        back = axes[2] if abs(up_v[2]) < 0.9 else axes[1]
        back = back - np.dot(back, up_v) * up_v
        back /= np.linalg.norm(back)
        side = np.cross(up_v, back)
        offset = back + 0.35 * up_v + 0.25 * side
        offset /= np.linalg.norm(offset)
        dist = radius / math.sin(math.radians(fov_f) * 0.5) * 1.05
        eye = centre + dist * offset
        return cls(eye=tuple(eye), target=tuple(centre), up=tuple(up_v), fov=fov_f)
