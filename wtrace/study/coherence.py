"""``coherence_map``: which primary rays hit the same triangle as the ray before them."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..base.counters import TraversalSteps
from ..accel.device import bvh_arrays, scene_bvh
from .frame import view
from ..kernels.coherence import coherence_chunk_kernel, coherence_kernel
from ..base.memory import COHERENCE_BYTES_PER_PIXEL, COHERENCE_BYTES_PER_CHUNK_RAY, check_fits
from ..base.optimizations import Optimizations, OptimizationsLike
from ..geometry.orders import check_image_size
from ..base.parallel import check_strand, launch_strands, resolve_threads
from ..base.progress import bar, check_progress
from ..tracing.closest import check_device


#: Rays a streamed frame makes and traces at a time.
CHUNK_RAYS = 1 << 17


@dataclass(repr=False)
class CoherenceResult(TraversalSteps):
    """Primary-ray coherence of one image in one traversal order.

    Attributes
    ----------
    scene, order : names of the scene and traversal order.
    width, height, strand : image size and rays per strand.
    same : (H, W) bool, True where the pixel's triangle id equals the previous
        pixel's in its strand (a miss is id -1, so miss after miss counts; a
        strand's first pixel is never coherent).
    triangle : (H, W) int32 hit triangle id, -1 on a miss.
    nodes, leaves, tests : (H, W) int32 traversal counters of each primary ray.
    t : (H, W) float32 hit distance, ``inf`` on a miss.
    order_xy : (N, 2) int32 (x, y) of the traversal order.
    count : pixels with ``same``; hit_count: those where both rays hit.
    seconds : wall time of the trace.
    switches : canonical name of the optimization switches the rays were
        traced with (of ``pet`` and ``seed``, the ones that apply;
        ``coherence_map``'s default is both, "pet+seed"); the ``.npz`` records
        it as ``optimizations``.
    """

    scene: str
    order: str
    width: int
    height: int
    strand: int
    same: np.ndarray
    triangle: np.ndarray
    nodes: np.ndarray
    leaves: np.ndarray
    tests: np.ndarray
    order_xy: np.ndarray
    seconds: float
    t: np.ndarray
    switches: str = "pet+seed"

    def __repr__(self) -> str:
        return (f"CoherenceResult({self.scene!r}, {self.width}x{self.height}, order={self.order!r}, "
                f"count={self.count}, fraction={self.fraction:.3f})")

    @property
    def pixels(self) -> int:
        return self.width * self.height

    @property
    def count(self) -> int:
        return int(self.same.sum())

    @property
    def hit_count(self) -> int:
        return int((self.same & (self.triangle >= 0)).sum())

    @property
    def fraction(self) -> float:
        """``count`` / pixels."""
        return self.count / self.pixels

    @property
    def hit_fraction(self) -> float:
        return self.hit_count / self.pixels

    def step_map(self, kind: str = "primary") -> np.ndarray:
        """(H, W) int32 steps of one ray kind: only primary rays here ("total" is the same)."""
        if kind in ("primary", "total"):
            return self.steps
        raise ValueError(f"a CoherenceResult has primary steps only, not {kind!r}; valid: primary, total")



def trace_strands(bvh, origins, directions, strand, *, pet=True, seed=True, threads=1, device="cpu"):
    """Run the coherence kernel on rays already in traversal order.

    Returns (triangle, same, nodes, leaves, tests, t), each (N,) in that order
    (int32, t float32 with ``inf`` on a miss).
    """
    n = len(origins)
    outs = [wp.zeros(n, dtype=wp.int32, device=device) for _ in range(5)] + [wp.zeros(n, dtype=float, device=device)]
    inputs = [
        bvh_arrays(bvh, device),
        wp.array(origins, dtype=wp.vec3, device=device),
        wp.array(directions, dtype=wp.vec3, device=device),
        int(strand),
        int(pet),
        int(seed),
    ]
    launch_strands(coherence_kernel, -(-n // strand), inputs, outs, threads, device)
    tri, same, nodes, leaves, tests, t = (a.numpy() for a in outs)
    return tri, same, nodes, leaves, tests, np.where(tri >= 0, t, np.inf).astype(np.float32)


def memory_estimate(width: int, height: int, chunk: int = CHUNK_RAYS) -> int:
    """Bytes a ``width x height`` :func:`coherence_map` grows the process by, at most: what the refusal checks.

    The outputs (:data:`~wtrace.base.memory.COHERENCE_BYTES_PER_PIXEL`: the
    per-pixel results and the order) plus one chunk's rays and their making.
    """
    n = int(width) * int(height)
    return n * COHERENCE_BYTES_PER_PIXEL + min(int(chunk), n) * COHERENCE_BYTES_PER_CHUNK_RAY


def check_chunk(chunk) -> int:
    """Rays per chunk of a streamed frame, a positive int (``ValueError`` otherwise)."""
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(f"chunk must be a positive int, got {chunk!r}")
    return int(chunk)


def _outputs(n: int, device: str) -> tuple[list[np.ndarray], list[wp.array]]:
    """Per-pixel outputs (triangle, same, nodes, leaves, tests, t) on the host, and the kernel's view of them."""
    host = [np.empty(n, np.int32), np.zeros(n, bool)] + [np.empty(n, np.int32) for _ in range(3)] + [np.empty(n, np.float32)]
    types = [wp.int32, wp.uint8, wp.int32, wp.int32, wp.int32, float]
    if str(device).startswith("cpu"):  # the kernel writes straight into the caller's arrays
        return host, [wp.array(h.view(np.uint8) if h.dtype == bool else h, dtype=t, device=device, copy=False)
                      for h, t in zip(host, types)]
    return host, [wp.zeros(n, dtype=t, device=device) for t in types]


def stream_strands(bvh, camera, order_xy: np.ndarray, width: int, height: int, strand: int, *, pet: bool = True,
                   seed: bool = True, threads: int = 1, chunk: int = CHUNK_RAYS, device: str = "cpu",
                   progress: bool | None = None) -> list[np.ndarray]:
    """Trace a frame's primary rays in traversal order, ``chunk`` rays at a time, into per-pixel outputs.

    The rays of one chunk are made, traced and dropped before the next; a
    strand cut by a chunk edge carries its previous ray on, so every result
    equals :func:`trace_strands` on the whole frame.  Returns (triangle, same,
    nodes, leaves, tests, t), each (width * height,) row-major (``same`` bool,
    ``t`` float32 with ``inf`` on a miss).
    """
    from ..accel.device import wrap

    n = len(order_xy)
    host, outs = _outputs(n, device)
    carry = [wp.full(2, -1, dtype=wp.int32, device=device) for _ in range(2)]
    arrays = bvh_arrays(bvh, device)
    rays = bar(n, f"coherence {width}x{height}", progress, unit="ray", unit_scale=True)
    for a in range(0, n, chunk):
        xy = order_xy[a:a + chunk]
        origins, dirs = camera.rays_at(xy[:, 0], xy[:, 1], width, height)
        pixel = xy[:, 1].astype(np.int32) * np.int32(width) + xy[:, 0].astype(np.int32)
        inputs = [arrays, wrap(origins, wp.vec3, device), wrap(dirs, wp.vec3, device), int(strand), int(pet),
                  int(seed), a, carry[0], wrap(pixel, wp.int32, device)]
        strands = (a + len(xy) - 1) // strand - a // strand + 1
        if strands < threads and len(xy) > 1 and str(device).startswith("cpu"):
            _launch_pieces(inputs, outs, carry, min(threads, len(xy)), device)
        else:
            launch_strands(coherence_chunk_kernel, strands, inputs, outs + [carry[1]], threads, device)
        carry.reverse()
        rays.update(len(xy))
    rays.close()
    if not str(device).startswith("cpu"):
        for h, d in zip(host, outs):
            h[:] = d.numpy().view(bool) if h.dtype == bool else d.numpy()
    for a in range(0, n, chunk):  # inf on a miss, a chunk at a time (no full-size mask)
        t = host[5][a:a + chunk]
        t[host[0][a:a + chunk] < 0] = np.inf
    return host


def _launch_pieces(inputs: list, outs: list, carry: list, pieces: int, device: str) -> None:
    """Run one chunk that holds fewer strands than threads as ``pieces`` equal runs of rays, one per thread.

    A piece that starts inside a strand needs what the sequential trace would
    carry into it: the slot and triangle of the ray before it.  That ray's
    closest hit does not depend on the seed or PET (no switch changes a hit),
    so each thread first traces it alone, unseeded, into scratch outputs, then
    its piece seeded from it: every output and counter equals the one-thread
    trace's, and the strands stay those of ``strand``.
    """
    arrays, origins, dirs, strand, pet, seed, a, carry_in, pixel = inputs

    def run(j: int) -> None:
        lo, hi = int(cuts[j]), int(cuts[j + 1])
        base = a + lo
        if j == 0:
            seeded = carry_in
        else:
            seeded = wp.full(2, -1, dtype=wp.int32, device=device)
            scratch = [wp.zeros(1, dtype=t, device=device) for t in (wp.int32, wp.uint8, wp.int32, wp.int32, wp.int32, float)]
            wp.launch(coherence_chunk_kernel, dim=1, inputs=[arrays, origins[lo - 1:lo], dirs[lo - 1:lo], strand, pet,
                                                              seed, base - 1, seeded, zero, 0, 1],
                      outputs=scratch + [seeded], device=device)
        last = j == pieces - 1
        out = carry[1] if last else wp.full(2, -1, dtype=wp.int32, device=device)
        n = (base + hi - lo - 1) // strand - base // strand + 1
        wp.launch(coherence_chunk_kernel, dim=n, inputs=[arrays, origins[lo:hi], dirs[lo:hi], strand, pet, seed, base,
                                                         seeded, pixel[lo:hi], 0, 1], outputs=outs + [out], device=device)

    cuts = np.linspace(0, origins.shape[0], pieces + 1).astype(int)
    zero = wp.zeros(1, dtype=wp.int32, device=device)
    wp.load_module(coherence_chunk_kernel.module, device=device)  # compile before threads start
    with ThreadPoolExecutor(max_workers=pieces) as pool:
        list(pool.map(run, range(pieces)))


def coherence_map(
    scene,
    width: int = 256,
    height: int = 256,
    order: str = "hilbert",
    strand: int | None = None,
    *,
    camera=None,
    threads: int | None = 1,
    optimizations: OptimizationsLike = "pet,seed",
    tile: int = 8,
    device: str = "cpu",
    chunk: int | None = None,
    progress: bool | None = None,
) -> CoherenceResult:
    """Trace a scene's primary rays in ``order`` and mark the coherent pixels.

    Parameters
    ----------
    scene : Scene or str
        A loaded scene or anything :func:`wtrace.load_scene` accepts.
    width, height : int
        Image size, 1..16384.
    order : str
        One of :data:`wtrace.ORDERS` (default "hilbert", as `render`).
    strand : int, optional
        Consecutive rays per Warp thread; default the whole image (one strand:
        exactly the sequential coherence test).
    camera : Camera, optional
        Overrides the scene's camera (camera-pose studies).
    threads : int or None
        CPU threads to share the rays (None: all cores): they split the
        strands, or a strand itself when there are fewer strands than
        threads (the default single strand included).  No result, counter
        included, depends on it.
    optimizations : str or Optimizations
        Of the switches, ``pet`` (cull boxes beyond the hit) and ``seed``
        (test the previous ray's triangle first) apply: this is the
        thesis's strand instrument.  Neither changes any result, only the
        counters.
    tile : int
        Tile size of the ``tiled`` order.
    chunk : int
        Rays made and traced at a time (default :data:`CHUNK_RAYS`): the frame
        is streamed, so memory grows with the per-pixel outputs only
        (:func:`memory_estimate`, the up-front refusal).  No result depends on it.
    progress : bool or None
        A progress bar over the rays (:mod:`wtrace.base.progress`): None
        (auto) on a terminal once the frame has run a few seconds.
    device : str
        Warp device (default "cpu"); the kernels run unchanged on "cuda" where one exists.

    Returns
    -------
    CoherenceResult
    """
    opts = Optimizations.parse(optimizations)
    check_device(device)
    check_progress(progress)
    chunk = CHUNK_RAYS if chunk is None else check_chunk(chunk)
    width, height = check_image_size("width", width), check_image_size("height", height)
    check_fits("coherence_map", width, height, COHERENCE_BYTES_PER_PIXEL,
               extra=min(chunk, width * height) * COHERENCE_BYTES_PER_CHUNK_RAY)
    scene, cam, xy = view(scene, width, height, order, camera=camera, tile=tile)
    n = width * height
    strand = check_strand(n if strand is None else strand, n)
    threads = resolve_threads(threads)
    bvh = scene_bvh(scene)
    start = time.perf_counter()
    tri, same, nodes, leaves, tests, t = (a.reshape(height, width) for a in stream_strands(
        bvh, cam, xy, width, height, strand, pet=opts.pet, seed=opts.seed, threads=threads, chunk=chunk,
        device=device, progress=progress))
    seconds = time.perf_counter() - start
    return CoherenceResult(scene=scene.name, order=order, width=width, height=height, strand=strand, same=same,
                           triangle=tri, nodes=nodes, leaves=leaves, tests=tests, order_xy=xy, seconds=seconds, t=t,
                           switches=str(Optimizations(pet=opts.pet, seed=opts.seed)))
