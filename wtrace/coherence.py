"""``coherence_map``: which primary rays hit the same triangle as the ray before them."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from .device import bvh_arrays, scene_bvh
from .kernels.coherence import coherence_kernel
from .orders import order_index, pixel_order
from .parallel import check_strand, launch_strands, resolve_threads
from .optimizations import Optimizations, OptimizationsLike
from .scene import as_scene


@dataclass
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

    @property
    def steps(self) -> np.ndarray:
        """(H, W) int32 primary traversal steps: nodes + leaves + triangle tests."""
        return self.nodes + self.leaves + self.tests


def trace_strands(bvh, origins, directions, strand, *, pet=True, seed=True, threads=1, device="cpu"):
    """Run the coherence kernel on rays already in traversal order.

    Returns (triangle, same, nodes, leaves, tests), each (N,) int32 in that order.
    """
    n = len(origins)
    outs = [wp.zeros(n, dtype=wp.int32, device=device) for _ in range(5)]
    inputs = [
        bvh_arrays(bvh, device),
        wp.array(origins, dtype=wp.vec3, device=device),
        wp.array(directions, dtype=wp.vec3, device=device),
        int(strand),
        int(pet),
        int(seed),
    ]
    launch_strands(coherence_kernel, -(-n // strand), inputs, outs, threads, device)
    return [a.numpy() for a in outs]


def coherence_map(
    scene,
    width: int = 256,
    height: int = 256,
    order: str = "scanline",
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
        One of :data:`wtrace.ORDERS`.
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

    Returns
    -------
    CoherenceResult
    """
    scene = as_scene(scene)
    opts = Optimizations.parse(optimizations)
    xy = pixel_order(order, width, height, tile=tile)
    n = width * height
    strand = check_strand(n if strand is None else strand, n)
    threads = resolve_threads(threads)
    cam = camera if camera is not None else scene.camera
    origins, directions = cam.rays(width, height)
    flat = order_index(xy, width)
    bvh = scene_bvh(scene)
    start = time.perf_counter()
    tri, same, nodes, leaves, tests = trace_strands(
        bvh, origins[flat], directions[flat], strand, pet=opts.pet, seed=opts.seed, threads=threads, device=device
    )
    seconds = time.perf_counter() - start

    def to_image(a: np.ndarray, dtype) -> np.ndarray:
        img = np.empty(n, dtype)
        img[flat] = a
        return img.reshape(height, width)

    return CoherenceResult(
        scene=scene.name,
        order=order,
        width=width,
        height=height,
        strand=strand,
        same=to_image(same, np.int32).astype(bool),
        triangle=to_image(tri, np.int32),
        nodes=to_image(nodes, np.int32),
        leaves=to_image(leaves, np.int32),
        tests=to_image(tests, np.int32),
        order_xy=xy,
        seconds=seconds,
    )


def save_maps(result: CoherenceResult, out_dir, *, png: bool = True) -> list:
    """Moved to :func:`wtrace.io.write_coherence` (computing and drawing stay apart); kept as a forwarder."""
    from .io import write_coherence

    return write_coherence(result, out_dir, png=png)
