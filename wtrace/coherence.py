"""``coherence_map``: which primary rays hit the same triangle as the ray before them."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from .device import bvh_arrays
from .frame import Frame
from .kernels.coherence import coherence_kernel
from .memory import COHERENCE_BYTES_PER_PIXEL, check_fits
from .optimizations import Optimizations, OptimizationsLike
from .orders import check_image_size
from .parallel import check_strand, launch_strands, resolve_threads
from .tracing import check_device


@dataclass(repr=False)
class CoherenceResult:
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

    @property
    def steps(self) -> np.ndarray:
        """(H, W) int32 primary traversal steps: nodes + leaves + triangle tests."""
        return self.nodes + self.leaves + self.tests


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
        CPU threads to split strands over (None: all cores).
    optimizations : str or Optimizations
        Of the switches, ``pet`` (cull boxes beyond the hit) and ``seed``
        (test the previous ray's triangle first) apply: this is the
        thesis's strand instrument.  Neither changes any result, only the
        counters.
    tile : int
        Tile size of the ``tiled`` order.
    device : str
        Warp device (default "cpu"); the kernels run unchanged on "cuda" where one exists.

    Returns
    -------
    CoherenceResult
    """
    opts = Optimizations.parse(optimizations)
    check_device(device)
    check_fits("coherence_map", check_image_size("width", width), check_image_size("height", height),
               COHERENCE_BYTES_PER_PIXEL)
    frame = Frame.of(scene, width, height, order, camera=camera, tile=tile)
    n = frame.pixels
    strand = check_strand(n if strand is None else strand, n)
    threads = resolve_threads(threads)
    bvh = frame.bvh
    start = time.perf_counter()
    tri, same, nodes, leaves, tests, t = trace_strands(
        bvh, frame.ordered_origins, frame.ordered_directions, strand,
        pet=opts.pet, seed=opts.seed, threads=threads, device=device,
    )
    seconds = time.perf_counter() - start
    return CoherenceResult(
        scene=frame.scene.name,
        order=order,
        width=frame.width,
        height=frame.height,
        strand=strand,
        same=frame.to_image(same).astype(bool),
        triangle=frame.to_image(tri),
        nodes=frame.to_image(nodes),
        leaves=frame.to_image(leaves),
        tests=frame.to_image(tests),
        order_xy=frame.order_xy,
        seconds=seconds,
        t=frame.to_image(t),
    )
