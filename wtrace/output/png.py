"""Minimal PNG writer for rendered images (no GL, no extra dependency)."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from .files import write_bytes


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 array as an 8-bit RGB PNG (atomically); row 0 is the top. Returns ``Path(path)``."""
    rgb = np.ascontiguousarray(rgb, np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {rgb.shape}")
    h, w, _ = rgb.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rgb.reshape(h, w * 3)], axis=1).tobytes()

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_bytes(path, b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def to_rgb_uint8(image: np.ndarray, gamma: float = 2.2) -> np.ndarray:
    """Tone-map a linear image to 8-bit sRGB-ish RGB.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3) or (H, W, 4) or (H, W)
        Linear radiance (any float dtype).  ``uint8`` input is returned
        unchanged (alpha dropped, grey expanded to RGB).
    gamma : float
        Display gamma; values are clipped to ``[0, 1]`` and raised to
        ``1 / gamma``.  Non-finite values become 0.

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)
    """
    a = np.asarray(image)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"image must have shape (H, W, 3|4) or (H, W), got {a.shape}")
    a = a[:, :, :3]
    if a.dtype == np.uint8:
        return np.ascontiguousarray(a)
    f = np.nan_to_num(a.astype(np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    f = np.clip(f, 0.0, 1.0) ** (1.0 / gamma)
    return np.round(f * 255.0).astype(np.uint8)
