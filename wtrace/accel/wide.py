"""Collapse the binary SAH tree into a 4-wide BVH for incoherent single rays.

Each wide node takes the two children of a binary node and keeps opening
its largest-area interior child until it holds four (or only leaves are
left), the usual SAH-friendly collapse.  Leaves keep their slot ranges, so
both trees index the same triangles and give the same hits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bvh import Bvh, _half_area, padded_boxes

__all__ = ["WideBvh", "collapse"]

#: Children per wide node.
WIDTH = 4
#: Child reference of an empty slot; leaves are ``-(leaf + 2)``.
NO_CHILD = -1


@dataclass(repr=False)
class WideBvh:
    """A 4-wide BVH.

    Attributes
    ----------
    root : int
        Reference of the root: 0 (a wide node), or a leaf reference when the
        binary tree is a single leaf.
    boxes : (M, 6, 4) float32
        Children's boxes per wide node: rows lo x, lo y, lo z, hi x, hi y, hi z.
    child : (M, 4) int32
        Child references: >= 0 wide node, -1 empty, <= -2 leaf ``-(ref + 2)``.
    leaf : (L, 2) int32
        (first slot, count) of every leaf, as in the binary tree.
    """

    root: int
    boxes: np.ndarray
    child: np.ndarray
    leaf: np.ndarray

    @property
    def node_count(self) -> int:
        return int(len(self.child))

    def __repr__(self) -> str:
        return f"WideBvh(nodes={self.node_count}, leaves={len(self.leaf)})"


def collapse(bvh: Bvh) -> WideBvh:
    """The 4-wide tree over ``bvh``'s leaves (children ordered as in the binary tree)."""
    n = bvh.node_count_total
    is_leaf = bvh.leaf_mask
    leaf_nodes = np.flatnonzero(is_leaf)
    leaf_id = np.full(n, -1, np.int64)
    leaf_id[leaf_nodes] = np.arange(len(leaf_nodes))
    leaf = np.stack([bvh.node_first[leaf_nodes], bvh.node_count[leaf_nodes]], axis=1).astype(np.int32)
    if n == 1 or is_leaf[0]:
        return WideBvh(-2, np.zeros((0, 6, 4), np.float32), np.zeros((0, 4), np.int32), leaf)
    area = _half_area(bvh.node_lo.astype(np.float64), bvh.node_hi.astype(np.float64))
    first = bvh.node_first
    lo, hi = padded_boxes(bvh)  # the boxes the binary walk tests

    binary_of = [0]  # binary node of each wide node, in creation order
    children: list[tuple[list[int], list[int]]] = []  # (binary children, their wide refs) per wide node
    k = 0
    while k < len(binary_of):
        b = binary_of[k]
        kids = [b + 1, int(first[b])]
        while len(kids) < WIDTH:
            inner = [c for c in kids if not is_leaf[c]]
            if not inner:
                break
            c = max(inner, key=lambda x: area[x])
            at = kids.index(c)
            kids[at:at + 1] = [c + 1, int(first[c])]
        refs = []
        for c in kids:
            if is_leaf[c]:
                refs.append(-(int(leaf_id[c]) + 2))
            else:
                refs.append(len(binary_of))
                binary_of.append(c)
        children.append((kids, refs))
        k += 1

    m = len(children)
    boxes = np.zeros((m, 6, WIDTH), np.float32)
    child = np.full((m, WIDTH), NO_CHILD, np.int32)
    for w, (kids, refs) in enumerate(children):
        j = len(kids)
        boxes[w, 0:3, :j] = lo[kids].T
        boxes[w, 3:6, :j] = hi[kids].T
        child[w, :j] = refs
    return WideBvh(0, boxes, child, leaf)
