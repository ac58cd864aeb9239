"""``secondary_coherence_map``: coherence of the rays spawned at one bounce, in pixel order or sorted.

The renderer traces mirror and glass rays one pixel at a time inside its
shading kernel; here the rays of one bounce ``depth`` are made as a batch
by the renderer's own rule (``kernels/secondary.py`` calls the render
kernel's ``surface_at`` and ``bounce``) and traced in pixel order (the
order the renderer meets them: pixels in ``order``, and within a pixel its
ray tree depth first, the reflected ray of a glass hit before the refracted
one) or reordered by a sort key.  A ray is *coherent* when it hits the same
triangle as the ray traced just before it (a miss is triangle -1), the rule
of :func:`wtrace.coherence_map`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..base.counters import TraversalSteps
from ..accel.device import bvh_arrays, scene_bounds, scene_bvh, scene_structs, shading_struct
from ..base.limits import MAX_DEPTH
from ..base.optimizations import SORT_KEYS, Optimizations, OptimizationsLike
from ..base.parallel import check_strand, resolve_threads
from ..geometry.orders import check_image_size
from ..kernels import secondary as sk
from ..kernels import wavefront as wk
from ..rendering.wavefront import sort_order
from ..tracing.closest import check_device
from .coherence import trace_strands
from .frame import view

__all__ = ["SECONDARY_KINDS", "SORT_KEYS", "SecondaryCoherenceResult", "secondary_coherence_map", "sort_rays"]

SECONDARY_KINDS: tuple[str, ...] = ("all", "reflection", "refraction")
"""Values of ``kind=``: every ray of the bounce, only reflected rays (mirrors, glass, total internal reflection) or only refracted ones."""
#: Values of ``sort=`` besides None (pixel order): the renderer's ``sort_key`` values.
SORT_KEYS = SORT_KEYS


@dataclass(repr=False)
class SecondaryCoherenceResult(TraversalSteps):
    """Coherence of the secondary rays of one bounce, in the order they were traced.

    Every per-ray array has one entry per ray, R rays, in tracing order.

    Attributes
    ----------
    scene, order : names of the scene and pixel traversal order.
    width, height : image size in pixels.
    depth : the bounce (1: rays spawned at the primary hits).
    kind : "all", "reflection" or "refraction".
    sort : the sort key, or None (pixel order).
    strand : rays per strand (coherence restarts at each strand's first ray).
    optimizations : the switches the batch was traced with (``pet`` and ``seed`` apply).
    pixel : (R,) int64 row-major pixel each ray came from.
    triangle : (R,) int32 hit triangle, -1 on a miss.
    same : (R,) bool, the ray hit the triangle of the ray traced before it
        (a strand's first ray is never coherent).
    nodes, leaves, tests : (R,) int32 traversal counters.
    t : (R,) float32 hit distance, ``inf`` on a miss.
    parent : (R,) int32 triangle the parent ray hit (where the ray starts).
    ray_kind : (R,) int8, 0 reflected, 1 refracted.
    origins, directions : (R, 3) float32 the rays.
    trace_order : (R,) int64 index of each traced ray in the pixel-order
        sequence (the identity without ``sort``): ``pixel[argsort(trace_order)]``
        is the pixel order.
    order_xy : (N, 2) int32 (x, y) of the pixel order.
    seconds : wall time of the batch's trace.
    sort_seconds : wall time of the sort (keys, radix sort, reordering the rays); 0 without ``sort``.
    spawn_seconds : wall time of making the batch (tracing its ancestors).
    """

    scene: str
    order: str
    width: int
    height: int
    depth: int
    kind: str
    sort: str | None
    strand: int
    optimizations: str
    pixel: np.ndarray
    triangle: np.ndarray
    same: np.ndarray
    nodes: np.ndarray
    leaves: np.ndarray
    tests: np.ndarray
    t: np.ndarray
    parent: np.ndarray
    ray_kind: np.ndarray
    origins: np.ndarray
    directions: np.ndarray
    trace_order: np.ndarray
    order_xy: np.ndarray
    seconds: float
    sort_seconds: float
    spawn_seconds: float

    def __repr__(self) -> str:
        return (f"SecondaryCoherenceResult({self.scene!r}, {self.width}x{self.height}, order={self.order!r}, "
                f"depth={self.depth}, kind={self.kind!r}, sort={self.sort!r}, rays={self.rays}, "
                f"count={self.count}, fraction={self.fraction:.3f})")

    @property
    def pixels(self) -> int:
        return self.width * self.height

    @property
    def rays(self) -> int:
        """Rays in the batch, R."""
        return int(len(self.triangle))

    @property
    def count(self) -> int:
        """Rays that hit the triangle of the ray traced before them."""
        return int(self.same.sum())

    @property
    def fraction(self) -> float:
        """``count`` / ``rays`` (0 for an empty batch)."""
        return self.count / self.rays if self.rays else 0.0

    @property
    def hit_count(self) -> int:
        """Coherent rays that hit a triangle (a miss after a miss left out)."""
        return int((self.same & (self.triangle >= 0)).sum())


    @property
    def total_seconds(self) -> float:
        """Trace and sort: the cost of the batch once it is made."""
        return self.seconds + self.sort_seconds

    def pixel_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """Rays and coherent rays of each pixel, to draw the batch back on the image.

        Returns
        -------
        rays : (H, W) int32
            Rays of the batch that came from the pixel.
        coherent : (H, W) int32
            Of those, the coherent ones.
        """
        n = self.pixels
        rays = np.bincount(self.pixel, minlength=n).astype(np.int32)
        same = np.bincount(self.pixel, weights=self.same.astype(np.float64), minlength=n).astype(np.int32)
        return rays.reshape(self.height, self.width), same.reshape(self.height, self.width)


def _check_args(depth, max_depth, kind, sort) -> tuple[int, int]:
    def is_int(v) -> bool:
        return not isinstance(v, bool) and isinstance(v, (int, np.integer))

    if not is_int(max_depth) or not 0 <= max_depth <= MAX_DEPTH:
        raise ValueError(f"max_depth must be an int in 0..{MAX_DEPTH}, got {max_depth!r}")
    if not is_int(depth) or depth < 1:
        raise ValueError(f"depth must be an int >= 1 (1: the rays spawned at the primary hits), got {depth!r}")
    if depth > max_depth:
        raise ValueError(f"depth {depth} is beyond the render's max_depth {max_depth}: the renderer spawns no such rays")
    if kind not in SECONDARY_KINDS:
        raise ValueError(f"unknown kind {kind!r}; valid: {', '.join(SECONDARY_KINDS)}")
    if sort is not None and sort not in SORT_KEYS:
        raise ValueError(f"unknown sort key {sort!r}; valid: None, {', '.join(SORT_KEYS)}")
    return int(depth), int(max_depth)


def spawn_rays(scene, camera, order_xy: np.ndarray, width: int, height: int, depth: int, device: str = "cpu"):
    """The rays the renderer spawns at bounce ``depth``, in pixel order.

    Returns (origins (R, 3) float32, directions (R, 3) float32, pixel (R,)
    int64, parent (R,) int32 parent triangle, kind (R,) int8: 0 reflected,
    1 refracted).
    """
    bvh = scene_bvh(scene)
    mats, _ = scene_structs(scene, bvh, device)
    shading = shading_struct(scene, depth)
    arrays = bvh_arrays(bvh, device)
    org, dirs = camera.rays_at(order_xy[:, 0], order_xy[:, 1], width, height)
    pixel = order_xy[:, 1].astype(np.int64) * width + order_xy[:, 0].astype(np.int64)
    parent = np.empty(0, np.int32)
    kind = np.empty(0, np.int8)
    for _ in range(depth):
        n = len(org)
        if n == 0:
            break
        prim = wp.empty(n, dtype=wp.int32, device=device)
        c_org = wp.empty(2 * n, dtype=wp.vec3, device=device)
        c_dir = wp.empty(2 * n, dtype=wp.vec3, device=device)
        c_kind = wp.empty(2 * n, dtype=wp.int32, device=device)
        wp.launch(sk.spawn_kernel, dim=n, inputs=[arrays, mats, shading, wp.array(org, dtype=wp.vec3, device=device),
                                                  wp.array(dirs, dtype=wp.vec3, device=device)],
                  outputs=[prim, c_org, c_dir, c_kind], device=device)
        k = c_kind.numpy()
        keep = np.flatnonzero(k >= 0)  # children stay in their parents' order, each parent's in tracing order
        org = np.ascontiguousarray(c_org.numpy()[keep])
        dirs = np.ascontiguousarray(c_dir.numpy()[keep])
        pixel = pixel[keep // 2]
        parent = prim.numpy()[keep // 2]
        kind = k[keep].astype(np.int8)
    if len(kind) != len(org):  # the frame ran out of rays before ``depth``
        org, dirs = np.empty((0, 3), np.float32), np.empty((0, 3), np.float32)
        pixel, parent, kind = np.empty(0, np.int64), np.empty(0, np.int32), np.empty(0, np.int8)
    return org, dirs, pixel, parent, kind


def sort_rays(origins: np.ndarray, directions: np.ndarray, parent: np.ndarray, key: str, bounds,
              device: str = "cpu") -> np.ndarray:
    """The permutation that orders a batch by ``key`` (a stable Warp radix sort of int64 keys).

    Parameters
    ----------
    origins, directions : (R, 3) float32
        The rays.
    parent : (R,) int32
        Triangle each ray starts on (the ``"parent"`` key).
    key : {"morton", "direction", "parent"}
        ``morton``: Morton code of the origin (20 bits per axis in ``bounds``),
        then direction octant; ``direction``: cell of a 256 x 256 octahedral
        map of directions, then origin Morton code (15 bits per axis);
        ``parent``: parent triangle.  Ties keep pixel order.
    bounds : ((3,), (3,)) float
        Box the origins are quantized in (the scene's bounds).
    device : str
        Warp device.

    Returns
    -------
    (R,) int64
        Index of each sorted ray in the input.
    """
    if key not in SORT_KEYS:
        raise ValueError(f"unknown sort key {key!r}; valid: {', '.join(SORT_KEYS)}")
    n = len(origins)
    if n == 0:
        return np.empty(0, np.int64)
    batch = wk.Batch()
    batch.org = wp.array(origins, dtype=wp.vec3, device=device)
    batch.dir = wp.array(directions, dtype=wp.vec3, device=device)
    parent_ids: wp.array = wp.array(np.ascontiguousarray(parent, np.int32), dtype=wp.int32, device=device)
    return sort_order(batch, parent_ids, n, key, bounds, device).numpy().astype(np.int64)


def secondary_coherence_map(
    scene,
    width: int = 256,
    height: int = 256,
    depth: int = 1,
    *,
    kind: str = "all",
    order: str = "hilbert",
    sort: str | None = None,
    optimizations: OptimizationsLike = "pet,seed",
    threads: int | None = 1,
    strand: int | None = None,
    max_depth: int = 4,
    camera=None,
    tile: int = 8,
    device: str = "cpu",
) -> SecondaryCoherenceResult:
    """Trace the rays spawned at bounce ``depth`` as one batch and mark the coherent ones.

    Parameters
    ----------
    scene : Scene or str
        A loaded scene or anything :func:`wtrace.load_scene` accepts.
    width, height : int
        Image size, 1..16384.
    depth : int
        The bounce, 1..``max_depth`` (1: the mirror and glass rays of the
        primary hits; 2: the rays those hit spawn; ...).
    kind : {"all", "reflection", "refraction"}
        Every ray of the bounce, or only those made by reflection (mirrors,
        glass, total internal reflection) or by refraction at the last
        bounce.  Their ancestors are all of every kind.
    order : str
        Pixel traversal order (:data:`wtrace.ORDERS`), the order the rays
        are met in without ``sort``.
    sort : {None, "morton", "direction", "parent"}
        Reorder the batch before tracing it (see :func:`sort_rays`); the
        sort's time is ``sort_seconds``.
    optimizations : str or Optimizations
        ``pet`` and ``seed`` (the previous ray's triangle tested first)
        apply; no switch changes a result, only the counters and time.
    threads : int or None
        CPU threads to split strands over (None: all cores).
    strand : int, optional
        Rays per Warp thread; default the whole batch (one strand, exactly
        the sequential coherence test).
    max_depth : int
        The render's ``max_depth`` (0..8, default 4 as :func:`wtrace.render`).
    camera, tile, device :
        Overrides the scene's camera; tile side of the ``tiled`` order; Warp device.

    Returns
    -------
    SecondaryCoherenceResult

    Raises
    ------
    ValueError
        ``depth`` < 1 or beyond ``max_depth``, an unknown ``kind`` or ``sort`` key.
    """
    depth, max_depth = _check_args(depth, max_depth, kind, sort)
    opts = Optimizations.parse(optimizations)
    check_device(device)
    threads = resolve_threads(threads)
    scene, cam, xy = view(scene, width, height, order, camera=camera, tile=tile)
    width, height = check_image_size("width", width), check_image_size("height", height)
    if strand is not None:
        check_strand(strand, 1)  # refused before any work
    start = time.perf_counter()
    rays = _spawn_kind(scene, cam, xy, width, height, depth, kind, device)
    spawn_seconds = time.perf_counter() - start
    rays, perm, sort_seconds = _sorted(scene, rays, sort, device)
    strand, hits, seconds = _trace(scene, rays, strand, opts, threads, device)
    return SecondaryCoherenceResult(
        scene=scene.name, order=order, width=width, height=height, depth=depth, kind=kind, sort=sort, strand=strand,
        optimizations=str(opts), pixel=rays["pixel"], parent=rays["parent"], ray_kind=rays["kind"],
        origins=rays["org"], directions=rays["dir"], trace_order=perm, order_xy=xy, seconds=seconds,
        sort_seconds=sort_seconds, spawn_seconds=spawn_seconds, **hits)


def _trace(scene, rays: dict, strand, opts, threads, device) -> tuple[int, dict, float]:
    """The batch traced in strands (one strand by default): strand length, per-ray hits and counters, wall time."""
    n = len(rays["org"])
    strand = check_strand(max(n, 1) if strand is None else strand, max(n, 1))
    start = time.perf_counter()
    if n:
        tri, same, nodes, leaves, tests, t = trace_strands(scene_bvh(scene), rays["org"], rays["dir"], strand,
                                                           pet=opts.pet, seed=opts.seed, threads=threads, device=device)
    else:
        tri, same, nodes, leaves, tests = (np.empty(0, np.int32) for _ in range(5))
        t = np.empty(0, np.float32)
    seconds = time.perf_counter() - start
    hits = dict(triangle=tri, same=same.astype(bool), nodes=nodes, leaves=leaves, tests=tests, t=t)
    return strand, hits, seconds


_RAY_FIELDS = ("org", "dir", "pixel", "parent", "kind")


def _spawn_kind(scene, cam, xy, width, height, depth, kind, device) -> dict:
    """The bounce's rays in pixel order (:func:`spawn_rays`), only those of ``kind`` unless "all"."""
    rays = dict(zip(_RAY_FIELDS, spawn_rays(scene, cam, xy, width, height, depth, device)))
    if kind != "all":
        keep = np.flatnonzero(rays["kind"] == SECONDARY_KINDS.index(kind) - 1)
        rays = {k: np.ascontiguousarray(v[keep]) for k, v in rays.items()}
    return rays


def _sorted(scene, rays: dict, sort, device) -> tuple[dict, np.ndarray, float]:
    """The rays in ``sort`` order, the permutation and the sort's wall time (identity and 0 without ``sort``)."""
    n = len(rays["org"])
    if sort is None or not n:
        return rays, np.arange(n, dtype=np.int64), 0.0
    lo, hi = scene_bounds(scene)
    start = time.perf_counter()
    perm = sort_rays(rays["org"], rays["dir"], rays["parent"], sort, (lo, hi), device)
    org, dirs = rays["org"][perm], rays["dir"][perm]
    seconds = time.perf_counter() - start
    rays = {k: v[perm] for k, v in rays.items()}
    rays["org"], rays["dir"] = org, dirs
    return rays, perm, seconds
