"""Run the binned-SAH builder kernels over several threads; the tree is the same for any thread count.

Three phases, each split over the threads asked for:

1. *Prep*: every slice of the faces writes the ids and boxes of its
   triangles of nonzero area, in id order from its own first face on, and
   its bounds; the gaps left by zero-area triangles are closed after.
2. *Top*: nodes of at least ``parallel_min`` triangles are split one at a
   time; their centroid bins are gathered by all threads over slices of the
   node and merged (min, max and counts are exact in any order), so the
   split is the one the sequential kernel would choose.
3. *Bottom*: the smaller subtrees left by the top phase build concurrently,
   largest first, each as one launch of the sequential kernel into its own
   nodes; the pool copies them into one depth-first array.

Partitions run in the same kernel code whatever the phase, so the tree is
node for node the one-thread tree.
"""

from __future__ import annotations

import mmap
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import warp as wp

from ..base.limits import STACK_SIZE, T_FAR
from ..base.memory import release_unwritten
from ..kernels.types import BinBox, ChildBoxes

__all__ = ["Tree", "build_tree"]

_DEVICE = "cpu"


class _Job:
    """One launch of the builder kernel over a triangle range, with its own scratch and output."""

    def __init__(self, start: int, count: int, depth: int, bounds: np.ndarray, cfg, cap: int | None = None,
                 scratch_out: bool = False):
        nb, dev = cfg.bins, _DEVICE
        cap = max(2 * count - 1, 1) if cap is None else cap
        stack = np.zeros((2 * STACK_SIZE + 4, 4), np.int32)
        stack[0] = (start, count, -1, depth)
        box = np.zeros((2 * STACK_SIZE + 4, 4, 3), np.float32)
        box[0] = bounds
        self.count = count
        bin_box: wp.array = wp.array(np.full((3 * nb, 8), T_FAR, np.float32), dtype=BinBox, device=dev)
        self.scratch = [  # bins start clear (empty boxes, zero counts); the kernel leaves them so
            bin_box, bin_box,  # written through one handle, read through the other (``bin_centroids``)
            wp.zeros(3 * nb, dtype=wp.int32, device=dev),
            wp.empty(3 * nb, dtype=float, device=dev),
            wp.array(stack, dtype=wp.int32, device=dev),
            wp.array(box, dtype=wp.vec3, device=dev),
        ]
        # Node outputs (links and children's boxes, the kernels' layout) live in numpy memory the kernel
        # writes through: pages past the nodes written are never touched (``nodes`` hands them back to the
        # OS), so the tree can keep views of them.
        # A subtree that is copied into the stitched tree (``scratch_out``) writes into memory of its own
        # mapping instead, which goes back to the OS the moment the copy is done.
        empty = _mapped_empty if scratch_out else np.empty
        self.host = [empty((cap, 2), np.int32), empty((cap, 4, 3), np.float32)]
        types = (wp.vec2i, ChildBoxes)
        self.out: list = [wp.array(h, dtype=t, device=dev, copy=False) for h, t in zip(self.host, types)]
        self.out.append(wp.zeros(3, dtype=wp.int32, device=dev))

    def run(self, cfg, shared: list, max_nodes: int = 2**31 - 1, prebinned: bool = False) -> None:
        from ..kernels.build import build_kernel

        params = [cfg.bins, cfg.leaf_size, float(cfg.traversal_cost), float(cfg.intersection_cost)]
        wp.launch(build_kernel, dim=1, inputs=params + shared + self.scratch + self.out + [max_nodes, int(prebinned)],
                  device=_DEVICE)

    def size(self) -> int:
        """Nodes written by the last launch."""
        return int(self.out[2].numpy()[0])

    def depth(self) -> int:
        """Depth (in the whole tree) of the deepest node the last launch wrote."""
        return int(self.out[2].numpy()[2])

    def nodes(self) -> list[np.ndarray]:
        """(links, children's boxes) of the nodes written, numbered from 0: read-only views, not copies."""
        n = self.size()
        for h in self.host:
            h.flags.writeable = False  # the job is done: nothing writes here any more
            release_unwritten(h, n * h.strides[0])  # the tree keeps the front only
        return [h[:n] for h in self.host]

    def pending(self) -> list[tuple[int, int, int, np.ndarray]]:
        """(start, count, depth, bounds) of the children left on the stack by a one-node launch: left, right."""
        left = int(self.out[2].numpy()[1])
        stack, box = self.scratch[4].numpy(), self.scratch[5].numpy()
        return [(int(stack[k, 0]), int(stack[k, 1]), int(stack[k, 3]), box[k].copy()) for k in range(left)][::-1]


def _mapped_empty(shape: tuple, dtype) -> np.ndarray:
    """An uninitialised array in an anonymous mapping of its own: unmapped (not kept by malloc) once unused."""
    nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    return np.frombuffer(mmap.mmap(-1, max(nbytes, 1)), dtype, int(np.prod(shape))).reshape(shape)


@dataclass
class _Top:
    """A node split in the top phase: its one row of node arrays, its two subtrees (none for a leaf), its depth."""

    row: list[np.ndarray]
    children: list
    depth: int


def _prep(vertices: np.ndarray, faces: np.ndarray, threads: int):
    """Ids (in id order), boxes and bounds of the triangles of nonzero area, computed by slices of the faces.

    Each slice writes its triangles from its own first face on, in one pass;
    where zero-area triangles were left out (rare) the gaps are closed after.
    Returns the kernels' ``[ids, lo, hi]``, the (4, 3) box and centroid box of the
    root, and the ids' numpy memory.
    """
    from ..kernels.build import gather_boxes_kernel

    v: wp.array = wp.array(vertices, dtype=wp.vec3, device=_DEVICE, copy=False)
    f: wp.array = wp.array(faces, dtype=wp.vec3i, device=_DEVICE, copy=False)
    n = len(faces)
    slices = max(1, min(threads, n))
    cuts = np.linspace(0, n, slices + 1).astype(int)
    counts = wp.zeros(slices, dtype=wp.int32, device=_DEVICE)
    ids = np.empty(n, np.int32)  # permuted into leaf order by the build, then kept by the tree as it is
    lo = wp.empty(n, dtype=wp.vec3, device=_DEVICE)
    hi = wp.empty(n, dtype=wp.vec3, device=_DEVICE)
    bounds = wp.empty((slices, 4), dtype=wp.vec3, device=_DEVICE)
    order: wp.array = wp.array(ids, dtype=wp.int32, device=_DEVICE, copy=False)

    def gather(j: int) -> None:
        wp.launch(gather_boxes_kernel, dim=1, inputs=[v, f, int(cuts[j]), int(cuts[j + 1])],
                  outputs=[order, lo, hi, bounds, counts, j], device=_DEVICE)

    _each(gather, slices)
    kept = counts.numpy().astype(int)
    if kept.sum() < n:  # zero-area triangles left out: move each slice's rows down to close the gaps
        ids = _close_gaps(ids, [lo.numpy(), hi.numpy()], cuts, kept)
        order = wp.array(ids, dtype=wp.int32, device=_DEVICE, copy=False)  # lo, hi: the first rows are used
    b = bounds.numpy()
    root = np.stack([b[:, 0].min(0), b[:, 1].max(0), b[:, 2].min(0), b[:, 3].max(0)]).astype(np.float32)
    return [order, lo, hi], root, ids


def _close_gaps(ids: np.ndarray, boxes: list[np.ndarray], cuts: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Pack slice j's ``kept[j]`` rows (written from ``cuts[j]`` on) one after another; the packed ids, copied."""
    at = 0
    for j, k in enumerate(kept):
        if at < cuts[j]:  # dst starts before src (never after); numpy copies overlapping rows correctly
            src, dst = slice(int(cuts[j]), int(cuts[j]) + k), slice(at, at + k)
            for a in [ids, *boxes]:
                a[dst] = a[src]
        at += k
    return ids[:at].copy()


def _each(fn, n: int) -> None:
    """``fn(j)`` for j in 0..n-1, each on its own thread when n > 1."""
    if n == 1:
        fn(0)
        return
    with ThreadPoolExecutor(max_workers=n) as pool:
        list(pool.map(fn, range(n)))


class _Binner:
    """Gathers one node's centroid bins over ``threads`` slices and merges them into a job's scratch."""

    def __init__(self, cfg, threads: int):
        nb = cfg.bins
        self.threads = threads
        self.bins = [[wp.empty(3 * nb, dtype=t, device=_DEVICE) for t in (BinBox, wp.int32)] for _ in range(threads)]

    def __call__(self, job: _Job, start: int, count: int, bounds: np.ndarray, cfg, shared: list) -> None:
        from ..kernels.build import bin_slice_kernel

        nb = min(max(count // 2, 2), cfg.bins)  # as the kernel's clamp
        clo, chi = wp.vec3(*bounds[2].tolist()), wp.vec3(*bounds[3].tolist())

        slices = min(self.threads, count)
        cuts = np.linspace(start, start + count, slices + 1).astype(int)

        def run(j: int) -> None:
            wp.launch(bin_slice_kernel, dim=1, inputs=[int(cuts[j]), int(cuts[j + 1]), nb, clo, chi, shared[1],
                                                       shared[2], self.bins[j][0]], outputs=self.bins[j], device=_DEVICE)

        _each(run, slices)
        used = range(slices)
        k = 3 * nb
        box = np.min([self.bins[j][0].numpy()[:k] for j in used], axis=0)  # lo and negated hi: min of both
        n = np.sum([self.bins[j][1].numpy()[:k] for j in used], axis=0, dtype=np.int64)
        job.scratch[0].numpy()[:k] = box
        job.scratch[2].numpy()[:k] = n.astype(np.int32)


def _split_one(item: tuple, cfg, shared: list, binner: _Binner | None = None) -> _Top:
    """Split one node (bins gathered by all threads when a ``binner`` is given); its children are still items."""
    start, count, depth, bounds = item
    job = _Job(start, count, depth, bounds, cfg, cap=1)
    prebinned = binner is not None and count > 1
    if prebinned and binner is not None:
        binner(job, start, count, bounds, cfg, shared)
    job.run(cfg, shared, max_nodes=1, prebinned=prebinned)
    return _Top(job.nodes(), job.pending(), job.depth())


def _subtree(item: tuple, cfg, shared: list, parallel_min: int, pool: ThreadPoolExecutor):
    """A pool task: split a large node and queue its children as tasks, or build a small subtree whole."""
    if item[1] < parallel_min:
        start, count, depth, bounds = item
        job = _Job(start, count, depth, bounds, cfg, scratch_out=True)
        job.run(cfg, shared)
        return job
    top = _split_one(item, cfg, shared)
    top.children = [pool.submit(_subtree, child, cfg, shared, parallel_min, pool) for child in top.children]
    return top


def _split_wide(item: tuple, cfg, shared: list, binner: _Binner, parallel_min: int) -> _Top:
    """Split the first levels with every thread binning, until there are as many subtrees as threads."""
    top = _split_one(item, cfg, shared, binner)
    level = [top]
    while level and sum(len(t.children) for t in level) < binner.threads:
        below = []
        for t in level:
            for k, child in enumerate(t.children):
                if child[1] >= parallel_min:
                    t.children[k] = _split_one(child, cfg, shared, binner)
                    below.append(t.children[k])
        level = below
    return top


def _submit(part, cfg, shared: list, parallel_min: int, pool: ThreadPoolExecutor):
    """Queue every subtree still to build below ``part`` (an item or a split node) as a pool task."""
    if isinstance(part, tuple):
        return pool.submit(_subtree, part, cfg, shared, parallel_min, pool)
    part.children = [_submit(c, cfg, shared, parallel_min, pool) for c in part.children]
    return part


def _resolve(part):
    """``part`` with every future replaced by its result (raising the first failure)."""
    part = part.result() if isinstance(part, Future) else part
    if isinstance(part, _Top):
        part.children = [_resolve(c) for c in part.children]
    return part


def _size(part) -> int:
    return part.size() if isinstance(part, _Job) else 1 + sum(_size(c) for c in part.children)


def _depth(part) -> int:
    return part.depth() if isinstance(part, _Job) else max([part.depth] + [_depth(c) for c in part.children])


def _lay_out(part, offset: int, rows: list, jobs: list) -> int:
    """Place ``part`` in depth-first order from ``offset`` on; return its node count.

    Lists each split node's (offset, row, right child's id) in ``rows`` and
    each subtree job with its offset in ``jobs``; nothing is written yet.
    """
    if isinstance(part, _Job):
        jobs.append((part, offset))
        return part.size()
    size = 1
    right = -1
    for k, child in enumerate(part.children):
        if k == 1:
            right = offset + size  # the right child follows the left subtree
        size += _lay_out(child, offset + size, rows, jobs)
    rows.append((offset, part.row, right))
    return size


def _copy_job(job: _Job, offset: int, out: list[np.ndarray]) -> None:
    """Move a subtree job's nodes into ``out`` at ``offset`` and let its buffers go."""
    n = job.size()
    for dst, src in zip(out, job.host):
        dst[offset:offset + n] = src[:n]
    job.host = job.out = []
    link = out[0][offset:offset + n]
    link[link[:, 1] == 0, 0] += offset  # right-child ids shift; leaf starts are absolute


def _stitch(part, out: list[np.ndarray], pool: ThreadPoolExecutor) -> int:
    """Move ``part``'s nodes into ``out`` in depth-first order, the subtrees copied by the pool; return the count.

    Each job's buffers are let go as it is copied, and ``out`` is written only
    where a job goes (the split nodes' few rows last): numpy backs large arrays
    with 2 MiB pages, so one early write anywhere would make a whole page
    resident while the jobs still hold their nodes.
    """
    rows: list = []
    jobs: list[tuple[_Job, int]] = []
    size = _lay_out(part, 0, rows, jobs)
    list(pool.map(lambda placed: _copy_job(placed[0], placed[1], out), jobs))
    for offset, row, right in rows:
        for dst, src in zip(out, row):
            dst[offset] = src[0]  # a one-node job's row
        if right >= 0:
            out[0][offset, 0] = right
    return size


class Tree(NamedTuple):
    """What the builder hands the ``Bvh``: its stored arrays, in the kernels' layout, and the tree's depth."""

    node_link: np.ndarray  # (N, 2) int32
    child_box: np.ndarray  # (N, 4, 3) float32, padded
    root_box: np.ndarray  # (2, 3) float32, exact
    prim_idx: np.ndarray  # (P,) int32, leaf order
    depth: int


def build_tree(vertices: np.ndarray, faces: np.ndarray, cfg, threads: int, parallel_min: int) -> Tree:
    """The tree over the triangles of nonzero area: one empty leaf when there are none.

    With ``threads > 1``, nodes of ``parallel_min`` triangles or more are split
    one at a time (the first levels with bins gathered by all threads) and
    the subtrees below build concurrently; the tree depends on neither.
    """
    from ..kernels import build as kernels

    wp.load_module(kernels.build_kernel.module, device=_DEVICE)  # every build kernel, compiled before threads start
    shared, root, ids = _prep(vertices, faces, threads)
    m = len(ids)
    if m == 0:
        return Tree(np.zeros((1, 2), np.int32), np.zeros((1, 4, 3), np.float32), np.zeros((2, 3), np.float32), ids, 0)
    item = (0, m, 0, root)
    if threads <= 1 or m < parallel_min:
        job = _Job(*item, cfg)
        job.run(cfg, shared)
        link, child_box = job.nodes()
        return Tree(link, child_box, root[:2].copy(), ids, job.depth())
    top = _split_wide(item, cfg, shared, _Binner(cfg, threads), parallel_min)
    with ThreadPoolExecutor(max_workers=threads) as pool:
        top = _resolve(_submit(top, cfg, shared, parallel_min, pool))
        depth = _depth(top)
        out = [np.empty((_size(top),) + a.shape[1:], a.dtype) for a in top.row]
        _stitch(top, out, pool)
    return Tree(out[0], out[1], root[:2].copy(), ids, depth)
