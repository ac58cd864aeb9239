"""Pixel traversal orders.

A traversal order is the sequence in which primary rays are launched over the
image.  Ray coherence is measured along this sequence: pixel ``k`` is coherent
when its primary ray hits the same triangle as pixel ``k - 1``.

All orders are returned as ``int32`` arrays of shape ``(width * height, 2)``
holding ``(x, y)`` pixel coordinates, ``x`` in ``[0, width)`` and ``y`` in
``[0, height)``; ``y = 0`` is the top image row.  Every order is a permutation
of all pixels.  Everything here is vectorised numpy (no per-pixel Python loop);
an order is made a block of pixels at a time, so making it takes little
memory beyond the order itself.
"""

from __future__ import annotations

import functools

import numpy as np

from ..base.checks import check_int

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
    return check_int(value, name, 1, MAX_SIZE)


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
# Orders, made a block at a time
# --------------------------------------------------------------------------- #
#: Pixels per block an order is made in: memory beyond the (N, 2) int32 result stays this small.
BLOCK = 1 << 16
#: Orders of at most this many pixels are cached (larger ones are made again: fast, and not held twice).
CACHED_PIXELS = 1 << 20


def _curve_blocks(kind: str, width: int, height: int, side: int):
    """(x, y) int64 of each in-image pixel, in curve order, one aligned ``side x side`` block at a time.

    A curve index ``d`` on the ``n x n`` square splits as block ``d // side**2``
    and position ``d % side**2`` in it.  Both curves visit aligned blocks
    whole.  Morton's positions inside a block are the same in every block;
    Hilbert's are the ``side x side`` curve under one of four symmetries per
    block (``hilbert_d2xy`` only flips both axes or swaps them), told apart by
    where the block's first and last points land.  Walking blocks in ``d``
    order and dropping outside pixels equals sorting the pixels by their key.
    """
    n = 1 << _bits_for(max(width, height))
    side = min(side, n)
    k = side * side
    blocks = np.arange((n // side) ** 2, dtype=np.int64)
    if kind == "morton":
        bx, by = morton_decode(blocks, bits=_bits_for(n // side))
        lx, ly = morton_decode(np.arange(k), bits=_bits_for(side))
        states = np.zeros(len(blocks), np.int64)
        shapes = [(lx, ly)]
    else:
        fx, fy = hilbert_d2xy(n, blocks * k)
        ex, ey = hilbert_d2xy(n, blocks * k + k - 1)
        bx, by = fx // side, fy // side
        lx, ly = hilbert_d2xy(side, np.arange(k))
        m = side - 1
        shapes = [(lx, ly), (ly, lx), (m - ly, m - lx), (m - lx, m - ly)]  # id, swap, anti-swap, flip both
        ends = [((0, 0), (m, 0)), ((0, 0), (0, m)), ((m, m), (m, 0)), ((m, m), (0, m))]
        f, e = (fx % side, fy % side), (ex % side, ey % side)
        states = np.full(len(blocks), -1, np.int64)
        for i, ((f0, f1), (e0, e1)) in enumerate(ends):
            states[(f[0] == f0) & (f[1] == f1) & (e[0] == e0) & (e[1] == e1)] = i
        if side > 1 and (states < 0).any():  # pragma: no cover - a property of the curve
            raise AssertionError("a Hilbert block matched none of the four symmetries")
    for b in np.flatnonzero((bx * side < width) & (by * side < height)):
        sx, sy = shapes[int(states[b])]
        x, y = bx[b] * side + sx, by[b] * side + sy
        if (bx[b] + 1) * side > width or (by[b] + 1) * side > height:
            inside = (x < width) & (y < height)
            x, y = x[inside], y[inside]
        yield x, y


def _positions(kind: str, width: int, height: int, tile: int, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) int64 of order positions ``a..b-1`` of the scanline, serpentine or tiled order."""
    k = np.arange(a, b, dtype=np.int64)
    if kind in ("scanline", "serpentine"):
        y, x = np.divmod(k, width)
        if kind == "serpentine":
            x = np.where(y % 2 == 1, width - 1 - x, x)
        return x, y
    # tiled: rows of tiles (tile * width pixels each), tiles in a row (tile * rows-in-this-row), scanline inside
    row, k = np.divmod(k, tile * width)
    th = np.minimum(tile, height - row * tile)
    col, k = np.divmod(k, tile * th)
    tw = np.minimum(tile, width - col * tile)
    ly, lx = np.divmod(k, tw)
    return col * tile + lx, row * tile + ly


def _make_order(kind: str, width: int, height: int, tile: int, block: int = BLOCK) -> np.ndarray:
    """The (W*H, 2) int32 order, written block by block into the result (no full-size temporaries)."""
    out = np.empty((width * height, 2), np.int32)
    if kind in ("hilbert", "morton"):
        side = 1 << max(0, _bits_for(block) // 2)
        at = 0
        for x, y in _curve_blocks(kind, width, height, side):
            out[at:at + len(x), 0], out[at:at + len(x), 1] = x, y
            at += len(x)
        assert at == len(out)
    else:
        for a in range(0, len(out), block):
            b = min(a + block, len(out))
            out[a:b, 0], out[a:b, 1] = _positions(kind, width, height, tile, a, b)
    return out


@functools.lru_cache(maxsize=16)
def _cached_order(kind: str, width: int, height: int, tile: int) -> np.ndarray:
    out = _make_order(kind, width, height, tile)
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
    tile = check_int(tile, "tile", 1)
    if kind != "tiled":
        tile = 8  # do not fragment the cache
    if width * height > CACHED_PIXELS:
        return _make_order(kind, width, height, tile)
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
