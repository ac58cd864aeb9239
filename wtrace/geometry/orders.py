"""Pixel traversal orders.

A traversal order is the sequence in which primary rays are launched over the
image.  Ray coherence is measured along this sequence: pixel ``k`` is coherent
when its primary ray hits the same triangle as pixel ``k - 1``.

All orders are returned as ``int32`` arrays of shape ``(width * height, 2)``
holding ``(x, y)`` pixel coordinates, ``x`` in ``[0, width)`` and ``y`` in
``[0, height)``; ``y = 0`` is the top image row.  Every order is a permutation
of all pixels.  Everything here is vectorised numpy (no per-pixel Python loop).
"""

from __future__ import annotations

import functools
import numbers

import numpy as np

__all__ = [
    "ORDERS",
    "MAX_SIZE",
    "pixel_order",
    "order_index",
    "hilbert_d2xy",
    "hilbert_xy2d",
    "morton_encode",
    "morton_decode",
]

ORDERS: tuple[str, ...] = ("scanline", "serpentine", "hilbert", "morton", "tiled")
"""Names accepted by :func:`pixel_order` (and every ``order=`` argument)."""

#: Largest accepted image width / height.
MAX_SIZE = 16384


def check_image_size(name: str, value: object) -> int:
    """Return ``value`` as an int image dimension in 1..MAX_SIZE, else ``ValueError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an int in 1..{MAX_SIZE}, got {value!r}")
    value = int(value)
    if not 1 <= value <= MAX_SIZE:
        raise ValueError(f"{name} must be an int in 1..{MAX_SIZE}, got {value}")
    return value


def _bits_for(n: int) -> int:
    """Number of bits ``b`` such that ``2**b >= n`` (0 for ``n == 1``)."""
    return max(0, int(n - 1).bit_length())


# --------------------------------------------------------------------------- #
# Hilbert curve (Wikipedia "Hilbert curve" d2xy / xy2d, vectorised)
# --------------------------------------------------------------------------- #
def hilbert_d2xy(n: int, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map Hilbert indices to coordinates on an ``n x n`` grid.

    Vectorised transliteration of Wikipedia's ``d2xy``; loops only over the
    ``log2(n)`` bit levels.

    Parameters
    ----------
    n : int
        Side of the square, a power of two.
    d : ndarray of int, shape (M,)
        Curve indices in ``[0, n*n)``.

    Returns
    -------
    x, y : ndarray of int64, shape (M,)
    """
    if n < 1 or n & (n - 1):
        raise ValueError(f"n must be a power of two, got {n}")
    t = np.asarray(d, dtype=np.int64).copy()
    x = np.zeros_like(t)
    y = np.zeros_like(t)
    s = 1
    while s < n:
        rx = 1 & (t // 2)
        ry = 1 & (t ^ rx)
        # rot(s, x, y, rx, ry)
        flip = (ry == 0) & (rx == 1)
        x = np.where(flip, s - 1 - x, x)
        y = np.where(flip, s - 1 - y, y)
        swap = ry == 0
        x, y = np.where(swap, y, x), np.where(swap, x, y)
        x += s * rx
        y += s * ry
        t //= 4
        s *= 2
    return x, y


def hilbert_xy2d(n: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Map coordinates on an ``n x n`` grid to Hilbert indices.

    Vectorised transliteration of Wikipedia's ``xy2d`` (inverse of
    :func:`hilbert_d2xy`).

    Parameters
    ----------
    n : int
        Side of the square, a power of two.
    x, y : ndarray of int, shape (M,)
        Coordinates in ``[0, n)``.

    Returns
    -------
    d : ndarray of int64, shape (M,)
    """
    if n < 1 or n & (n - 1):
        raise ValueError(f"n must be a power of two, got {n}")
    x = np.asarray(x, dtype=np.int64).copy()
    y = np.asarray(y, dtype=np.int64).copy()
    d = np.zeros(np.broadcast(x, y).shape, dtype=np.int64)
    s = n // 2
    while s > 0:
        rx = ((x & s) > 0).astype(np.int64)
        ry = ((y & s) > 0).astype(np.int64)
        d += s * s * ((3 * rx) ^ ry)
        # rot(n, x, y, rx, ry)
        flip = (ry == 0) & (rx == 1)
        x = np.where(flip, n - 1 - x, x)
        y = np.where(flip, n - 1 - y, y)
        swap = ry == 0
        x, y = np.where(swap, y, x), np.where(swap, x, y)
        s //= 2
    return d


# --------------------------------------------------------------------------- #
# Morton (Z-order): x bits in even positions, y bits in odd positions
# --------------------------------------------------------------------------- #
def morton_encode(x: np.ndarray, y: np.ndarray, bits: int = 16) -> np.ndarray:
    """Interleave bits: bit ``i`` of ``x`` -> bit ``2i``, of ``y`` -> ``2i+1``.

    Parameters
    ----------
    x, y : ndarray of int, shape (M,)
    bits : int
        Number of low bits of each coordinate to interleave.

    Returns
    -------
    key : ndarray of int64, shape (M,)
    """
    x = np.asarray(x, dtype=np.int64)
    y = np.asarray(y, dtype=np.int64)
    key = np.zeros(np.broadcast(x, y).shape, dtype=np.int64)
    for i in range(bits):
        key |= ((x >> i) & 1) << (2 * i)
        key |= ((y >> i) & 1) << (2 * i + 1)
    return key


def morton_decode(key: np.ndarray, bits: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`morton_encode`.

    Parameters
    ----------
    key : ndarray of int, shape (M,)
    bits : int

    Returns
    -------
    x, y : ndarray of int64, shape (M,)
    """
    key = np.asarray(key, dtype=np.int64)
    x = np.zeros_like(key)
    y = np.zeros_like(key)
    for i in range(bits):
        x |= ((key >> (2 * i)) & 1) << i
        y |= ((key >> (2 * i + 1)) & 1) << i
    return x, y


# --------------------------------------------------------------------------- #
# Orders
# --------------------------------------------------------------------------- #
def _grid(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Scanline-ordered pixel coordinates, each int64 of shape (W*H,)."""
    y, x = np.divmod(np.arange(width * height, dtype=np.int64), width)
    return x, y


def _sort_by_key(x: np.ndarray, y: np.ndarray, key: np.ndarray) -> np.ndarray:
    idx = np.argsort(key, kind="stable")
    return np.stack([x[idx], y[idx]], axis=1).astype(np.int32)


@functools.lru_cache(maxsize=16)
def _cached_order(kind: str, width: int, height: int, tile: int) -> np.ndarray:
    if kind == "scanline":
        x, y = _grid(width, height)
        out = np.stack([x, y], axis=1).astype(np.int32)
    elif kind == "serpentine":
        x, y = _grid(width, height)
        x = np.where(y % 2 == 1, width - 1 - x, x)
        out = np.stack([x, y], axis=1).astype(np.int32)
    elif kind == "hilbert":
        # Cover the enclosing power-of-two square and drop outside pixels.
        # Computing the key per in-image pixel and sorting is equivalent to
        # walking d = 0 .. n*n-1 with d2xy and discarding, but never allocates
        # the (possibly much larger) square.
        n = 1 << _bits_for(max(width, height))
        x, y = _grid(width, height)
        out = _sort_by_key(x, y, hilbert_xy2d(n, x, y))
    elif kind == "morton":
        x, y = _grid(width, height)
        out = _sort_by_key(x, y, morton_encode(x, y, bits=_bits_for(max(width, height))))
    elif kind == "tiled":
        x, y = _grid(width, height)
        tiles_x = -(-width // tile)
        tile_id = (y // tile) * tiles_x + (x // tile)
        key = tile_id * (tile * tile) + (y % tile) * tile + (x % tile)
        out = _sort_by_key(x, y, key)
    else:  # pragma: no cover - validated by caller
        raise AssertionError(kind)
    out.setflags(write=False)
    return out


def pixel_order(kind: str, width: int, height: int, *, tile: int = 8) -> np.ndarray:
    """Pixel traversal order.

    Parameters
    ----------
    kind : {"scanline", "serpentine", "hilbert", "morton", "tiled"}
        ``scanline``: rows top to bottom (``y = 0`` first), left to right.
        ``serpentine``: boustrophedon; even rows left->right, odd rows
        right->left.
        ``hilbert``: Hilbert curve (Wikipedia ``d2xy``) over the enclosing
        power-of-two square, pixels outside the image dropped.
        ``morton``: Z-order (x bits in even bit positions) over the enclosing
        power-of-two square, pixels outside the image dropped.
        ``tiled``: ``tile x tile`` tiles in scanline order of tiles, scanline
        inside each tile; edge tiles are partial.
    width, height : int
        Image size, each in ``1..16384``.
    tile : int, optional
        Tile side for ``kind="tiled"`` (``>= 1``; ignored otherwise).

    Returns
    -------
    order : ndarray of int32, shape (width*height, 2)
        ``(x, y)`` per step; a permutation of all pixels.  A fresh, writeable
        copy (results are cached internally).

    Raises
    ------
    ValueError
        Unknown ``kind``, or ``width`` / ``height`` / ``tile`` out of range.
    """
    width = check_image_size("width", width)
    height = check_image_size("height", height)
    if not isinstance(kind, str) or kind not in ORDERS:
        raise ValueError(f"unknown order kind {kind!r}; valid orders: {', '.join(ORDERS)}")
    if isinstance(tile, bool) or not isinstance(tile, numbers.Integral) or tile < 1:
        raise ValueError(f"tile must be an int >= 1, got {tile!r}")
    tile = int(tile) if kind == "tiled" else 8  # do not fragment the cache
    return _cached_order(kind, width, height, tile).copy()


def order_index(order: np.ndarray, width: int | None = None) -> np.ndarray:
    """Flat pixel indices ``y * width + x`` of an order.

    Parameters
    ----------
    order : ndarray of int, shape (N, 2)
        ``(x, y)`` pairs as returned by :func:`pixel_order`.
    width : int, optional
        Image width.  If omitted it is inferred as ``max(x) + 1``, which is
        exact for any complete order (a permutation of all pixels).

    Returns
    -------
    index : ndarray of int32, shape (N,)
    """
    order = np.asarray(order)
    if order.ndim != 2 or order.shape[1] != 2:
        raise ValueError(f"order must have shape (N, 2), got {order.shape}")
    if width is None:
        width = int(order[:, 0].max()) + 1 if len(order) else 1
    else:
        width = check_image_size("width", width)
    return (order[:, 1].astype(np.int64) * width + order[:, 0]).astype(np.int32)
