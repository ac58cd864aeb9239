"""Tests for wtrace.geometry.orders (pure numpy, fast)."""

from __future__ import annotations

import numpy as np
import pytest

from wtrace.geometry.orders import (
    ORDERS,
    hilbert_d2xy,
    hilbert_xy2d,
    morton_decode,
    morton_encode,
    order_index,
    pixel_order,
)

SIZES = [(1, 1), (1, 7), (7, 1), (2, 2), (3, 5), (8, 8), (13, 9), (16, 4), (33, 17), (64, 48)]


def _wiki_d2xy(n: int, d: int) -> tuple[int, int]:
    """Literal scalar transliteration of Wikipedia's C ``d2xy`` (reference)."""
    x = y = 0
    s, t = 1, d
    while s < n:
        rx = 1 & (t // 2)
        ry = 1 & (t ^ rx)
        if ry == 0:
            if rx == 1:
                x, y = s - 1 - x, s - 1 - y
            x, y = y, x
        x += s * rx
        y += s * ry
        t //= 4
        s *= 2
    return x, y


# Hand-written 4x4 Hilbert order in (x, y), traced by hand from Wikipedia's
# d2xy.  NOTE: the list in the task brief, (0,0),(0,1),(1,1),(1,0),(2,0),...,
# (0,3), is the transpose (x <-> y) of what Wikipedia's d2xy produces for n=4
# (they agree for n=2 only); the algorithm is what we follow.
HILBERT_4X4 = [
    (0, 0), (1, 0), (1, 1), (0, 1),
    (0, 2), (0, 3), (1, 3), (1, 2),
    (2, 2), (2, 3), (3, 3), (3, 2),
    (3, 1), (2, 1), (2, 0), (3, 0),
]


@pytest.mark.parametrize("kind", ORDERS)
@pytest.mark.parametrize("size", SIZES)
def test_is_permutation(kind: str, size: tuple[int, int]) -> None:
    w, h = size
    order = pixel_order(kind, w, h, tile=3)
    assert order.dtype == np.int32
    assert order.shape == (w * h, 2)
    assert order[:, 0].min() >= 0 and order[:, 0].max() < w
    assert order[:, 1].min() >= 0 and order[:, 1].max() < h
    idx = order_index(order, w)
    assert idx.dtype == np.int32
    np.testing.assert_array_equal(np.sort(idx), np.arange(w * h))


@pytest.mark.parametrize("n", [1, 2, 4, 8, 16, 32, 64, 128, 256])
def test_hilbert_unit_steps_on_pow2_squares(n: int) -> None:
    order = pixel_order("hilbert", n, n).astype(np.int64)
    steps = np.abs(np.diff(order, axis=0)).sum(axis=1)
    assert np.all(steps == 1)
    assert tuple(order[0]) == (0, 0)


def test_hilbert_4x4_hand_written() -> None:
    assert [tuple(p) for p in pixel_order("hilbert", 4, 4).tolist()] == HILBERT_4X4


def test_hilbert_2x2() -> None:
    assert pixel_order("hilbert", 2, 2).tolist() == [[0, 0], [0, 1], [1, 1], [1, 0]]


@pytest.mark.parametrize("n", [2, 4, 8, 16])
def test_hilbert_matches_wikipedia_reference(n: int) -> None:
    ref = [_wiki_d2xy(n, d) for d in range(n * n)]
    x, y = hilbert_d2xy(n, np.arange(n * n))
    assert list(zip(x.tolist(), y.tolist())) == ref
    assert [tuple(p) for p in pixel_order("hilbert", n, n).tolist()] == ref
    np.testing.assert_array_equal(hilbert_xy2d(n, x, y), np.arange(n * n))


@pytest.mark.parametrize("size", [(5, 3), (3, 5), (13, 9), (1, 6)])
def test_hilbert_non_pow2_is_cropped_square_curve(size: tuple[int, int]) -> None:
    w, h = size
    n = 1
    while n < max(w, h):
        n *= 2
    x, y = hilbert_d2xy(n, np.arange(n * n))
    keep = (x < w) & (y < h)
    expected = np.stack([x[keep], y[keep]], axis=1)
    np.testing.assert_array_equal(pixel_order("hilbert", w, h), expected)


def test_morton_known() -> None:
    assert pixel_order("morton", 2, 2).tolist() == [[0, 0], [1, 0], [0, 1], [1, 1]]
    assert pixel_order("morton", 4, 4).tolist() == [
        [0, 0], [1, 0], [0, 1], [1, 1],
        [2, 0], [3, 0], [2, 1], [3, 1],
        [0, 2], [1, 2], [0, 3], [1, 3],
        [2, 2], [3, 2], [2, 3], [3, 3],
    ]
    # Non-square: 3x2 crops the 4x4 Z-curve.
    assert pixel_order("morton", 3, 2).tolist() == [[0, 0], [1, 0], [0, 1], [1, 1], [2, 0], [2, 1]]


def test_morton_roundtrip() -> None:
    rng = np.random.default_rng(0)
    x = rng.integers(0, 16384, 1000)
    y = rng.integers(0, 16384, 1000)
    key = morton_encode(x, y, bits=14)
    xx, yy = morton_decode(key, bits=14)
    np.testing.assert_array_equal(xx, x)
    np.testing.assert_array_equal(yy, y)
    assert morton_encode(np.array([1]), np.array([0]))[0] == 1  # x bit 0 -> bit 0
    assert morton_encode(np.array([0]), np.array([1]))[0] == 2  # y bit 0 -> bit 1


def test_scanline_known() -> None:
    assert pixel_order("scanline", 3, 2).tolist() == [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]]


def test_serpentine_known() -> None:
    assert pixel_order("serpentine", 3, 3).tolist() == [
        [0, 0], [1, 0], [2, 0],
        [2, 1], [1, 1], [0, 1],
        [0, 2], [1, 2], [2, 2],
    ]
    order = pixel_order("serpentine", 17, 9).astype(np.int64)
    assert np.all(np.abs(np.diff(order, axis=0)).sum(axis=1) == 1)


def test_tiled_known() -> None:
    # 5x3 image, 2x2 tiles: tile row 0 = tiles (0..1,0..1), (2..3,0..1), (4,0..1);
    # tile row 1 = partial tiles of the last image row.
    assert pixel_order("tiled", 5, 3, tile=2).tolist() == [
        [0, 0], [1, 0], [0, 1], [1, 1],
        [2, 0], [3, 0], [2, 1], [3, 1],
        [4, 0], [4, 1],
        [0, 2], [1, 2],
        [2, 2], [3, 2],
        [4, 2],
    ]
    # tile == 1 and tile >= image size both degenerate to scanline.
    np.testing.assert_array_equal(pixel_order("tiled", 7, 5, tile=1), pixel_order("scanline", 7, 5))
    np.testing.assert_array_equal(pixel_order("tiled", 7, 5, tile=64), pixel_order("scanline", 7, 5))


def test_default_tile_is_8() -> None:
    order = pixel_order("tiled", 16, 16)
    assert order[:64, 0].max() == 7 and order[:64, 1].max() == 7


def test_returned_array_is_a_private_copy() -> None:
    a = pixel_order("hilbert", 8, 8)
    a[:] = -1
    b = pixel_order("hilbert", 8, 8)
    assert b.min() == 0


def test_order_index() -> None:
    order = pixel_order("serpentine", 4, 2)
    np.testing.assert_array_equal(order_index(order, 4), [0, 1, 2, 3, 7, 6, 5, 4])
    np.testing.assert_array_equal(order_index(order), [0, 1, 2, 3, 7, 6, 5, 4])
    with pytest.raises(ValueError):
        order_index(np.zeros((3, 3), dtype=np.int32))


@pytest.mark.parametrize("name,args", [
    ("width", (0, 4)),
    ("width", (16385, 4)),
    ("width", (4.0, 4)),
    ("width", (True, 4)),
    ("height", (4, 0)),
    ("height", (4, -3)),
    ("height", (4, "8")),
])
def test_bad_sizes(name: str, args: tuple) -> None:
    with pytest.raises(ValueError, match=name):
        pixel_order("scanline", *args)


def test_numpy_int_sizes_ok() -> None:
    assert pixel_order("scanline", np.int64(3), np.int32(2)).shape == (6, 2)


def test_unknown_kind_lists_valid_names() -> None:
    with pytest.raises(ValueError) as exc:
        pixel_order("zigzag", 4, 4)
    for name in ORDERS:
        assert name in str(exc.value)


@pytest.mark.parametrize("tile", [0, -1, 2.5])
def test_bad_tile(tile) -> None:
    with pytest.raises(ValueError, match="tile"):
        pixel_order("tiled", 4, 4, tile=tile)
