"""A tree's nodes stored once, in the layout the traversal kernels read, and the per-node views made from it.

The stored arrays (``BvhArrays`` wraps them on the CPU without a copy):

- ``node_link`` (N, 2) int32: (right child, 0) for interior nodes (the left
  child is the next node), (first slot, count) for leaves;
- ``child_box`` (N, 4, 3) float32: an interior node's children's boxes,
  rows left lo, left hi, right lo, right hi, each padded one float outward
  (``np.nextafter``; see :func:`wtrace.accel.bvh.padded_boxes`), zeros for leaves;
- ``root_box`` (2, 3) float32: the root's exact box, lo and hi.

A node's own box is then its parent's row, so the per-node views (``Bvh.node_lo``,
``node_hi``) are gathered on demand instead of being stored a second time.
Un-padding is exact except for the sign of a zero face, which padding erases
(``nextafter(0.0)`` and ``nextafter(-0.0)`` are the same float): such a face comes
back as 0.0 or -0.0, equal as numbers.
"""

from __future__ import annotations

import numpy as np

__all__ = ["interior_nodes", "node_layout", "node_rows"]

_DOWN, _UP = np.float32(-np.inf), np.float32(np.inf)


def interior_nodes(link: np.ndarray) -> np.ndarray:
    """Indices of the interior nodes (count 0); a one-node tree is a leaf whatever its count."""
    if len(link) <= 1:
        return np.zeros(0, np.int64)
    return np.flatnonzero(link[:, 1] == 0)


def _children(link: np.ndarray, interior: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(parents, children) for left then right children, leaving out indices outside the tree.

    A hand-made tree may point outside itself; ``Bvh.validate`` names that, so
    the views just leave such children out.
    """
    n = len(link)
    out = []
    for child in (interior + 1, link[interior, 0].astype(np.int64)):
        ok = (child >= 0) & (child < n)
        out.append((interior[ok], child[ok]))
    return out


def node_rows(link: np.ndarray, child_box: np.ndarray, root_box: np.ndarray, side: int, padded: bool) -> np.ndarray:
    """(N, 3) float32 lo (``side`` 0) or hi (``side`` 1) face of every node's box, read-only.

    ``padded``: the boxes as the kernels test them; else the exact boxes.  A
    node that is no node's child (only in a broken hand-made tree) gets NaN.
    """
    toward = _UP if side == 0 else _DOWN  # un-padding moves back inward
    out = np.full((len(link), 3), np.nan, np.float32)
    root = root_box[side]
    out[0] = np.nextafter(root, -toward) if padded else root
    for row, (parents, children) in enumerate(_children(link, interior_nodes(link))):
        face = child_box[parents, 2 * row + side]
        out[children] = face if padded else np.nextafter(face, toward)
    out.flags.writeable = False
    return out.view()  # a view of a read-only array stays read-only (as the tree's own arrays)


def node_layout(lo: np.ndarray, hi: np.ndarray, first: np.ndarray, count: np.ndarray):
    """``(node_link, child_box, root_box)`` of a tree given per node (boxes (N, 3), first and count (N,))."""
    n = len(count)
    for name, arr, shape in (("node_lo", lo, (n, 3)), ("node_hi", hi, (n, 3)), ("node_first", first, (n,)),
                             ("node_count", count, (n,))):
        if arr.shape != shape or n == 0:
            raise ValueError(f"{name} must have shape {shape} with N >= 1 (N = len(node_count)), got {arr.shape}")
    link = np.ascontiguousarray(np.stack([first, count], axis=1), np.int32)
    child_box = np.zeros((n, 4, 3), np.float32)
    for row, (parents, children) in enumerate(_children(link, interior_nodes(link))):
        child_box[parents, 2 * row] = np.nextafter(lo[children], _DOWN)
        child_box[parents, 2 * row + 1] = np.nextafter(hi[children], _UP)
    root_box = np.stack([lo[0], hi[0]]).astype(np.float32)
    return link, child_box, root_box
