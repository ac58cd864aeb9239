"""Binned-SAH BVH: the ``Bvh`` container, its statistics and invariant checks.

The build runs as Warp kernels (``kernels/build.py``) driven over several
threads by ``builder.py``: no per-triangle Python loop.  Nodes are laid out
depth-first: an interior node's left child is the next node, its right child
is stored explicitly; a leaf stores a contiguous range of ``prim_idx``.  They
are stored once, in the layout the traversal kernels read (``layout.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..base.limits import STACK_SIZE  # the kernels' traversal stack; trees must be shallower
from ..base.checks import INTEGER, REAL, as_array, check_instance, check_int, is_number
from ..base.memory import held_bytes, release_free_memory
from ..base.readonly import ReadOnlyState, frozen
from .layout import node_layout, node_rows
from .mesh import check_mesh, range_problem, referenced  # noqa: F401  (their home before; still offered here)

__all__ = ["BuildConfig", "Bvh", "BvhError", "build_bvh", "check_mesh", "STACK_SIZE"]

#: Meshes this large get a build progress bar by default (on a terminal).
PROGRESS_TRIANGLES = 1_000_000
#: With several threads, nodes of at least this many triangles are split with bins gathered by all
#: threads; the subtrees below them build concurrently.  The tree does not depend on it.
PARALLEL_BUILD_MIN = 65_536
_ARRAY_FIELDS = {
    "node_link": np.int32, "child_box": np.float32, "root_box": np.float32,
    "prim_idx": np.int32, "vertices": np.float32, "faces": np.int32,
}  # fmt: skip
#: The per-node arrays, made from the stored ones on access (:mod:`wtrace.accel.layout`).
_NODE_VIEWS = {"node_lo": np.float32, "node_hi": np.float32, "node_first": np.int32, "node_count": np.int32}
_INT32 = np.iinfo(np.int32)
#: Shape of each stored array given the node count N (None: any length).
_SHAPES = {
    "node_link": lambda n: (n, 2), "child_box": lambda n: (n, 4, 3), "root_box": lambda n: (2, 3),
    "prim_idx": lambda n: (None,), "vertices": lambda n: (None, 3), "faces": lambda n: (None, 3),
}  # fmt: skip


class BvhError(ValueError):
    """A ``Bvh`` breaks an invariant of the tree (raised by :meth:`Bvh.validate`, also under ``python -O``)."""


def _check_cost(name: str, value: object) -> None:
    ok = is_number(value) and np.isfinite(float(value)) and float(value) > 0  # type: ignore[arg-type]
    if not ok:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class BuildConfig:
    """Parameters of the binned SAH builder.

    Attributes
    ----------
    leaf_size:
        Largest leaf the SAH may choose to keep; bigger nodes are always split.
    bins:
        Centroid bins per axis (16-32 is the usual range).
    traversal_cost, intersection_cost:
        SAH constants: cost of one box test and of one triangle test.
    """

    leaf_size: int = 4
    bins: int = 32
    traversal_cost: float = 1.0
    intersection_cost: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "leaf_size", check_int(self.leaf_size, "leaf_size", 1, 64))
        object.__setattr__(self, "bins", check_int(self.bins, "bins", 2, 256))
        _check_cost("traversal_cost", self.traversal_cost)
        _check_cost("intersection_cost", self.intersection_cost)


class Bvh(ReadOnlyState):
    """A flattened BVH over a triangle mesh; immutable.

    An array that nothing can write to (read-only all the way down, as a
    ``Scene``'s) is shared, not copied; any other is copied.

    The tree and its device copies and wide tree (cached on first trace)
    describe the mesh at build time, so the arrays are read-only and
    assigning an attribute raises ``dataclasses.FrozenInstanceError``: build
    a new tree instead.  The constructor checks each field's type and shape
    (naming it); :meth:`validate` checks that the tree is a valid one.
    Pickle and ``copy.deepcopy`` work at any time: the device cache stays
    behind (rebuilt on first use) and the copy's arrays are read-only too.

    The nodes are stored once, in the layout the traversal kernels read
    (``node_link``, ``child_box``, ``root_box``; see :mod:`wtrace.accel.layout`);
    the per-node arrays below are views made from it on each access (the
    boxes are gathered: read them once per use, not per node).
    ``Bvh(node_lo, node_hi, node_first, node_count, ...)`` builds a tree from
    per-node arrays (a changed copy of a tree among them).

    Attributes
    ----------
    node_lo, node_hi:
        (N, 3) float32 node boxes; node 0 is the root.
    node_first:
        (N,) int32: right child index for interior nodes (the left child is
        the next node), first position in ``prim_idx`` for leaves.
    node_count:
        (N,) int32: triangles in a leaf, 0 for interior nodes.
    node_link, child_box, root_box:
        The stored nodes: (N, 2) int32 (first, count), (N, 4, 3) float32
        children's boxes padded one float outward (zeros for leaves) and the
        (2, 3) float32 root box.
    prim_idx:
        (P,) int32 original triangle id of each leaf slot.  Zero-area
        triangles are left out: they can never be hit.
    vertices, faces:
        The mesh the tree was built over, (V, 3) float32 and (F, 3) int32.
    config:
        The :class:`BuildConfig` the tree was built with.
    build_seconds:
        Wall time of :func:`build_bvh`.
    """

    node_link: np.ndarray
    child_box: np.ndarray
    root_box: np.ndarray
    prim_idx: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    config: BuildConfig
    build_seconds: float
    _device_cache: dict

    _TRANSIENT = {"_device_cache": dict}  # Warp arrays cannot travel; rebuilt on demand
    _INSTEAD = ("a tree's device copies and wide tree are cached from its arrays; build a new tree "
                "(build_bvh, or Bvh(...) from per-node arrays)")

    def __init__(self, node_lo: np.ndarray, node_hi: np.ndarray, node_first: np.ndarray, node_count: np.ndarray,
                 prim_idx: np.ndarray, vertices: np.ndarray, faces: np.ndarray, config: BuildConfig,
                 build_seconds: float = 0.0) -> None:
        given = {"node_lo": node_lo, "node_hi": node_hi, "node_first": node_first, "node_count": node_count}
        nodes = [_stored(a, k, _NODE_VIEWS[k]) for k, a in given.items()]
        link, child_box, root_box = node_layout(*nodes)
        self._store(link, child_box, root_box, prim_idx, vertices, faces, config, build_seconds)

    @classmethod
    def from_layout(cls, node_link: np.ndarray, child_box: np.ndarray, root_box: np.ndarray, prim_idx: np.ndarray,
                    vertices: np.ndarray, faces: np.ndarray, config: BuildConfig, build_seconds: float = 0.0) -> "Bvh":
        """A tree from its stored arrays (as the builder writes them), kept without a copy when read-only."""
        bvh = cls.__new__(cls)
        bvh._store(node_link, child_box, root_box, prim_idx, vertices, faces, config, build_seconds)
        return bvh

    def _store(self, node_link, child_box, root_box, prim_idx, vertices, faces, config, build_seconds) -> None:
        """Check the fields' types and shapes (``Bvh.validate`` checks the tree), keep them read-only, seal."""
        given = {"node_link": node_link, "child_box": child_box, "root_box": root_box, "prim_idx": prim_idx,
                 "vertices": vertices, "faces": faces}
        arrays = {key: _stored(value, key, _ARRAY_FIELDS[key]) for key, value in given.items()}
        n = len(arrays["node_link"]) if arrays["node_link"].ndim else None  # 0-d: fails its shape below
        for key, arr in arrays.items():
            shape = _SHAPES[key](n)
            if arr.ndim != len(shape) or any(want is not None and got != want for got, want in zip(arr.shape, shape)):
                shown = ", ".join("N" if x is None else str(x) for x in shape)  # N: any length
                raise ValueError(f"{key} must have shape ({shown}{',' if len(shape) == 1 else ''}), got {arr.shape}")
            self.__dict__[key] = arr
        check_instance(config, "config", BuildConfig, "a BuildConfig")
        if not is_number(build_seconds) or not float(build_seconds) >= 0:  # NaN refused too
            raise ValueError(f"build_seconds must be a number >= 0, got {build_seconds!r:.80}")
        self.__dict__.update(config=config, build_seconds=float(build_seconds), _device_cache={})
        self._seal()

    # ------------------------------------------------------ per-node views
    @property
    def node_first(self) -> np.ndarray:
        """(N,) int32 right child (interior) or first slot (leaf): a view of ``node_link``."""
        return self.node_link[:, 0]

    @property
    def node_count(self) -> np.ndarray:
        """(N,) int32 triangles of a leaf, 0 for interior nodes: a view of ``node_link``."""
        return self.node_link[:, 1]

    @property
    def node_lo(self) -> np.ndarray:
        """(N, 3) float32 exact lower corner of every node's box (gathered from ``child_box``)."""
        return node_rows(self.node_link, self.child_box, self.root_box, 0, padded=False)

    @property
    def node_hi(self) -> np.ndarray:
        """(N, 3) float32 exact upper corner of every node's box (gathered from ``child_box``)."""
        return node_rows(self.node_link, self.child_box, self.root_box, 1, padded=False)

    def __repr__(self) -> str:
        return (
            f"Bvh(triangles={self.triangle_count}, indexed={len(self.prim_idx)}, nodes={self.node_count_total}, "
            f"leaves={int(self.leaf_mask.sum())}, depth={self.depth}, leaf_size={self.config.leaf_size}, "
            f"bins={self.config.bins}, build_seconds={self.build_seconds:.3g})"
        )

    # ----------------------------------------------------------------- stats
    @property
    def node_count_total(self) -> int:
        """Number of nodes (interior + leaves)."""
        return int(len(self.node_count))

    @property
    def triangle_count(self) -> int:
        """Triangles of the mesh, including zero-area ones."""
        return int(len(self.faces))

    @property
    def nbytes(self) -> int:
        """Bytes this tree holds now: its arrays plus every device copy and table cached on it.

        Memory shared between them (a CPU Warp array wrapping a host array) is
        counted once; it grows on first trace, when the traversal arrays are made.
        """
        return held_bytes(self.__dict__)

    @property
    def leaf_mask(self) -> np.ndarray:
        """(N,) bool, True for leaves."""
        return self.node_count > 0 if len(self.node_count) > 1 else np.ones(1, bool)

    def depths(self) -> np.ndarray:
        """(N,) int32 depth of every node (root = 0)."""
        n = self.node_count_total
        depth = np.zeros(n, np.int32)
        if n == 1:
            return depth
        interior = self.node_count == 0
        # One level per round, from the root down: O(N) work, memory of one level at a time.
        level = np.zeros(1, np.int64)
        for d in range(1, n):
            kids = np.concatenate([level + 1, self.node_first[level].astype(np.int64)])
            depth[kids] = d
            level = kids[interior[kids]]
            if len(level) == 0:
                return depth
        raise BvhError("invalid BVH: tree is not a tree (a node is its own descendant)")

    @property
    def depth(self) -> int:
        """Longest root-to-leaf path in edges (worked out once; the builder hands it over)."""
        depth = self._device_cache.get("depth")
        if depth is None:
            depth = self._device_cache["depth"] = int(self.depths().max())
        return depth

    def leaf_size_histogram(self) -> dict[int, int]:
        """Map leaf size -> number of leaves of that size."""
        sizes = self.node_count[self.leaf_mask]
        values, counts = np.unique(sizes, return_counts=True)
        return {int(v): int(c) for v, c in zip(values, counts)}

    def sah_cost(self) -> float:
        """SAH cost of the tree: sum over nodes of area/root area times node cost."""
        cfg = self.config
        area = _half_area(self.node_lo.astype(np.float64), self.node_hi.astype(np.float64))
        root = area[0] if area[0] > 0 else 1.0
        leaf = self.leaf_mask
        cost = np.where(leaf, self.node_count * cfg.intersection_cost, cfg.traversal_cost)
        if len(self.node_count) == 1:
            cost = np.array([self.node_count[0] * cfg.intersection_cost])
        return float(np.sum(area / root * cost))

    def stats(self) -> dict[str, Any]:
        """Summary numbers: nodes, leaves, depth, SAH cost, leaf histogram."""
        return {
            "triangles": self.triangle_count,
            "indexed_triangles": int(len(self.prim_idx)),
            "nodes": self.node_count_total,
            "leaves": int(self.leaf_mask.sum()),
            "depth": self.depth,
            "sah_cost": self.sah_cost(),
            "leaf_sizes": self.leaf_size_histogram(),
            "build_seconds": self.build_seconds,
        }

    # -------------------------------------------------------------- validate
    def validate(self) -> None:
        """Check the tree's invariants; raise :class:`BvhError` naming the first broken one.

        Every non-degenerate triangle lies in exactly one leaf and inside that
        leaf's box, every child box lies inside its parent's, and the depth
        fits the kernels' traversal stack.
        """
        n = self.node_count_total
        lo, hi = self.node_lo, self.node_hi
        count, first = self.node_count, self.node_first
        leaf = self.leaf_mask
        if n == 1:
            leaf = np.ones(1, bool)
        interior = np.flatnonzero(~leaf)
        # Children: left = i + 1, right = first[i]; both in range and after i.
        right = first[interior]
        _require(np.all((right > interior + 1) & (right < n)), "right child index out of range")
        for child in (interior + 1, right):
            _require(np.all(lo[child] >= lo[interior]) and np.all(hi[child] <= hi[interior]),
                     "child box outside its parent's box")
        # Each node except the root is the child of exactly one interior node.
        parents = np.zeros(n, np.int64)
        np.add.at(parents, interior + 1, 1)
        np.add.at(parents, right, 1)
        _require(parents[0] == 0 and np.all(parents[1:] == 1), "tree is not a tree")
        # Leaves partition prim_idx.
        lf = np.flatnonzero(leaf)
        covered = np.zeros(len(self.prim_idx), np.int64)
        starts, sizes = first[lf], count[lf]
        _require(np.all(starts >= 0) and np.all(starts + sizes <= len(self.prim_idx)), "leaf range out of bounds")
        slots = _ranges(starts, sizes)
        np.add.at(covered, slots, 1)
        _require(np.all(covered == 1), "a leaf slot is covered zero or several times")
        ids = self.prim_idx
        _require(len(np.unique(ids)) == len(ids), "a triangle appears in two leaves")
        expected = np.flatnonzero(_triangle_areas(self.vertices, self.faces) > 0)
        _require(np.array_equal(np.sort(ids), expected), "indexed triangles differ from the non-degenerate ones")
        # Triangles inside their leaf's box.
        owner = np.repeat(lf, sizes)
        tri = self.vertices[self.faces[ids[slots]]]  # (P, 3, 3)
        _require(np.all(tri.min(axis=1) >= lo[owner]) and np.all(tri.max(axis=1) <= hi[owner]),
                 "triangle outside its leaf's box")
        depth = int(self.depths().max())  # worked out again: the check trusts nothing kept
        _require(depth < STACK_SIZE, f"depth {depth} exceeds the traversal stack ({STACK_SIZE})")


def _stored(value: object, name: str, dtype) -> np.ndarray:
    """A field of a tree as the read-only ``dtype`` array it keeps; ``ValueError`` naming it on the wrong kind.

    Integers are range-checked before their cast to int32, which would wrap.
    """
    if dtype == np.float32:
        return frozen(as_array(value, name, REAL), dtype)
    arr = as_array(value, name, INTEGER)
    if not np.can_cast(arr.dtype, dtype) and arr.size and not _INT32.min <= arr.min() <= arr.max() <= _INT32.max:
        raise ValueError(f"{name} must be int32 values (a cast would wrap), got {arr.min()}..{arr.max()}")
    return frozen(arr, dtype)


def _require(ok: object, what: str) -> None:
    if not ok:
        raise BvhError(f"invalid BVH: {what}")


def _ranges(starts: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Concatenate ``arange(s, s + n)`` for each (s, n), vectorised."""
    sizes = np.asarray(sizes, np.int64)
    total = int(sizes.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    offsets = np.repeat(np.cumsum(sizes) - sizes, sizes)
    return np.repeat(np.asarray(starts, np.int64), sizes) + (np.arange(total) - offsets)


def _half_area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    d = np.maximum(hi - lo, 0.0)
    return d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0]


def _triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    v = vertices.astype(np.float64)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def build_bvh(
    vertices: np.ndarray,
    faces: np.ndarray,
    leaf_size: int = 4,
    bins: int = 32,
    config: BuildConfig | None = None,
    threads: int | None = 1,
    *,
    progress: bool | None = None,
) -> Bvh:
    """Build a binned-SAH BVH over a triangle mesh.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array
        Triangle vertex indices; ids in every result are row numbers here.
    leaf_size, bins : int
        Shorthand for ``BuildConfig(leaf_size, bins)``; ignored if ``config`` is given.
    config : BuildConfig or None
        All the builder's parameters (SAH costs included).
    threads : int or None
        CPU threads (default 1, as every wtrace function; None: all cores).  Every pass over the
        triangles is split over them: the top levels' binning (nodes of ``PARALLEL_BUILD_MIN``
        triangles or more), then the subtrees below.  The tree is the same whatever ``threads`` is.
    progress : bool or None
        A progress bar on stderr (:mod:`wtrace.base.progress`); None (auto): only for meshes of
        ``PROGRESS_TRIANGLES`` or more and only on a terminal.

    Returns
    -------
    Bvh
        Zero-area triangles are not indexed (they can never be hit) but keep
        their ids. Its arrays are read-only; the caller's are never written to (and are
        shared only when they are read-only all the way down).

    Raises
    ------
    ValueError
        Naming the argument: bad shapes, non-real or complex vertices, values
        that are not finite in float32, non-integer or out-of-range faces, a
        bool or out-of-range ``leaf_size`` / ``bins``; vertices outside the
        range the float32 tracer keeps every hit in (see :func:`range_problem`).
        Only vertices that faces reference are checked; others are ignored.
    """
    start = time.perf_counter()
    if config is not None and not isinstance(config, BuildConfig):
        raise TypeError(f"config must be a BuildConfig or None, got {type(config).__name__}")
    cfg = config or BuildConfig(leaf_size=leaf_size, bins=bins)
    given = (vertices, faces)
    vertices, faces = check_mesh(vertices, faces)
    for arr, src in zip((vertices, faces), given):
        if not np.may_share_memory(arr, src):
            arr.flags.writeable = False  # a fresh cast: the tree keeps it instead of a second copy
    from .builder import build_tree
    from ..base.parallel import resolve_threads

    from ..base.progress import bar

    auto = None if len(faces) >= PROGRESS_TRIANGLES else False
    with bar(len(faces), "BVH build", auto if progress is None else progress, unit="tri", unit_scale=True,
             delay=0.0) as steps:
        tree = build_tree(vertices, faces, cfg, resolve_threads(threads), PARALLEL_BUILD_MIN)
        steps.update(len(faces))
    for arr in tree[:4]:
        arr.flags.writeable = False  # the builder's own arrays: kept, not copied
    release_free_memory()  # the build's temporaries go back to the OS, not to holes in the heap
    bvh = Bvh.from_layout(*tree[:4], vertices, faces, cfg, build_seconds=time.perf_counter() - start)
    bvh._device_cache["depth"] = tree.depth  # what Bvh.depth would find, known to the builder already
    return bvh


def padded_boxes(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Every node's box grown by one float32 ulp outward: the boxes every kernel tests, (N, 3) lo and hi.

    A ray lying in a box face's plane, with a zero direction component there,
    would get ``(hi - o) * inf = NaN`` from the slab test.  One ulp out puts
    such a ray strictly inside the slab, so it gets ``+-inf`` (inside for every
    t; the slab test's inverse of a zero component is ``inf``, since a finite
    one gives a face at coordinate 0 the exit ``1.4e-45 * 1e30`` ~ 0 and the
    ray would miss the triangles whose edges it runs along).  Boxes only grow,
    so no hit is lost.  The tree stores them padded (``child_box``); these are gathered
    from it on each call (read-only, not cached).
    """
    lo, hi = (node_rows(bvh.node_link, bvh.child_box, bvh.root_box, side, padded=True) for side in (0, 1))
    return lo, hi
