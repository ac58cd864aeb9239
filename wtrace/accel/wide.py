"""Collapse the binary SAH tree into a wide BVH (``WIDE_WIDTH`` children per node) for single rays.

Each wide node takes the two children of a binary node and keeps opening
its largest-area interior child until it holds ``width`` (or only leaves are
left), the usual SAH-friendly collapse.  Leaves keep their slot ranges, so
both trees index the same triangles and give the same hits.  The collapse
runs as Warp kernels (``wtrace.kernels.collapse``).

**The stack.**  A wide node whose k children are all hit leaves k - 1 of
them on the walk's stack (and holds k for a moment), so a path needs its
ancestors' (children - 1) plus its last node's children.  The collapse
measures that need; a tree that would overflow ``WIDE_STACK_SIZE`` is
collapsed again opening fewer children where the stack is short (every tree
the binary walk accepts then fits), and one that still would not fit is
refused with a ``ValueError``: the walk never runs past its stack.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ..base.limits import LEAF_COUNT_BITS, NO_CHILD, WIDE_STACK_SIZE, WIDE_WIDTH, WIDE_WIDTHS
from ..kernels.types import ChildBoxes
from .bvh import Bvh

__all__ = ["WideBvh", "collapse", "leaf_ref", "leaf_of_ref"]

#: Octants of a direction (sign bits of x, y, z): the rows of a wide node's child orders.
OCTANTS = 8
#: Leaves the packed reference can address: first slot below 2**(31 - LEAF_COUNT_BITS - 1).
MAX_SLOTS = 1 << (30 - LEAF_COUNT_BITS)
#: Largest leaf the packed reference holds.
MAX_LEAF = 1 << LEAF_COUNT_BITS


def leaf_ref(first: int, count: int) -> int:
    """The child reference of the leaf of slots ``[first, first + count)`` (the kernels' ``leaf_ref``)."""
    return -2 - ((int(first) << LEAF_COUNT_BITS) | (int(count) - 1))


def leaf_of_ref(ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first slot, count) of leaf references (<= -2)."""
    e = -2 - np.asarray(ref, np.int64)
    return e >> LEAF_COUNT_BITS, (e & (MAX_LEAF - 1)) + 1


@dataclass(repr=False)
class WideBvh:
    """A ``width``-wide BVH over the binary tree's leaf slots.

    Attributes
    ----------
    width : int
        Children per node.
    root : int
        Reference of the root: 0 (a wide node), or a leaf reference when the
        binary tree is a single leaf.
    boxes : (M, 6, width) float32
        Children's boxes per wide node: rows lo x, lo y, lo z, hi x, hi y, hi z
        (the binary tree's padded boxes; zeros in empty slots).
    child : (M, width) int32
        Child references: >= 0 wide node, ``NO_CHILD`` (-1) empty, <= -2 a leaf
        ``-2 - (first << LEAF_COUNT_BITS | count - 1)``.
    order : (M, 8) int32
        Per direction octant, the children nearest first along the octant's
        diagonal, ``log2(width)`` bits per position.
    stack_need : int
        Most stack entries the wide walk holds on this tree.
    rebuilt : bool
        True when the plain collapse overflowed the stack and the tree was
        collapsed again with fewer children where the stack is short.
    """

    width: int
    root: int
    boxes: np.ndarray
    child: np.ndarray
    order: np.ndarray
    stack_need: int
    rebuilt: bool = False

    @property
    def node_count(self) -> int:
        return int(len(self.child))

    def __repr__(self) -> str:
        return f"WideBvh(width={self.width}, nodes={self.node_count}, stack_need={self.stack_need})"


def _empty(width: int, root: int) -> WideBvh:
    return WideBvh(width, root, np.zeros((0, 6, width), np.float32), np.zeros((0, width), np.int32),
                   np.zeros((0, OCTANTS), np.int32), 1)


def collapse(bvh: Bvh, width: int = WIDE_WIDTH, stack_size: int = WIDE_STACK_SIZE) -> WideBvh:
    """The ``width``-wide tree over ``bvh``'s leaves (children in the binary tree's order).

    ``ValueError`` when a leaf or slot cannot be packed in a reference, or when
    even the stack-bounded collapse needs more than ``stack_size`` entries.
    """
    from ..kernels.collapse import fill_kernel, height_kernel, plan_kernel

    if width not in WIDE_WIDTHS:
        raise ValueError(f"width must be one of {WIDE_WIDTHS}, got {width!r}")
    link = np.ascontiguousarray(bvh.node_link)
    n = len(link)
    if len(bvh.prim_idx) > MAX_SLOTS:
        raise ValueError(f"the wide tree addresses at most {MAX_SLOTS} leaf slots, the bvh has {len(bvh.prim_idx)}")
    if link[:, 1].max() > MAX_LEAF:
        raise ValueError(f"the wide tree holds leaves of at most {MAX_LEAF} triangles, the bvh has {int(link[:, 1].max())}")
    if n == 1 or link[0, 1] > 0:
        return _empty(width, leaf_ref(link[0, 0], max(int(link[0, 1]), 1)) if link[0, 1] > 0 else NO_CHILD)
    rows = max(int((link[:, 1] == 0).sum()), 1)  # each wide node roots at its own interior binary node
    wlink: wp.array = wp.array(link, dtype=wp.vec2i, device="cpu", copy=False)
    wbox: wp.array = wp.array(np.ascontiguousarray(bvh.child_box), dtype=ChildBoxes, device="cpu", copy=False)
    height = wp.zeros(0, dtype=wp.int32, device="cpu")
    ref = np.empty((rows, width), np.int32)
    src = np.empty((rows, width), np.int32)
    queue = wp.empty(rows, dtype=wp.int32, device="cpu")
    occ = wp.empty(rows, dtype=wp.int32, device="cpu")
    out = np.zeros(2, np.int32)
    rebuilt = False
    for cap in (0, stack_size):
        if cap:  # the plain collapse overflowed: again, opening children only where the stack allows
            rebuilt = True
            height = wp.empty(n, dtype=wp.int32, device="cpu")
            wp.launch(height_kernel, dim=1, inputs=[wlink], outputs=[height], device="cpu")
        wp.launch(plan_kernel(width), dim=1, inputs=[wlink, wbox, height, cap],
                  outputs=[wp.array(ref, dtype=wp.int32, device="cpu", copy=False),
                           wp.array(src, dtype=wp.int32, device="cpu", copy=False), queue, occ,
                           wp.array(out, dtype=wp.int32, device="cpu", copy=False)], device="cpu")
        if out[1] <= stack_size:
            break
    m, need = int(out[0]), int(out[1])
    if need > stack_size:
        raise ValueError(f"the {width}-wide walk of this bvh needs {need} stack entries, it holds {stack_size} "
                         "(the tree is too deep: build it again with build_bvh)")
    boxes = np.empty((m, 6, width), np.float32)
    order = np.empty((m, OCTANTS), np.int32)
    VecF = wp.types.vector(length=width, dtype=wp.float32)
    wp.launch(fill_kernel(width), dim=m,
              inputs=[wbox, wp.array(ref[:m], dtype=wp.int32, device="cpu", copy=False),
                      wp.array(src[:m], dtype=wp.int32, device="cpu", copy=False)],
              outputs=[wp.array(boxes.reshape(m * 6, width), dtype=VecF, device="cpu", copy=False),
                       wp.array(order, dtype=wp.int32, device="cpu", copy=False)], device="cpu")
    return WideBvh(width, 0, boxes, ref[:m].copy(), order, need, rebuilt)
