"""Temporal coherence: the same pixel hitting the same triangle as in the previous frame of a camera path.

:func:`camera_path` moves a scene's camera (orbit, dolly, flythrough);
:func:`frame_coherence_map` traces every frame of a path (the coherence
strand kernel, as :func:`wtrace.coherence_map`) and compares each frame's
triangle ids with the previous frame's, pixel by pixel, beside the frame's own
spatial coherence in one traversal order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

import warp as wp

from ..accel.device import bvh_arrays, scene_bvh
from ..base.memory import check_bytes
from ..base.optimizations import Optimizations, OptimizationsLike
from ..base.parallel import check_strand, launch_strands, resolve_threads
from ..geometry.camera import Camera
from ..geometry.orders import check_image_size, order_index, pixel_order
from ..geometry.path import KINDS, CameraPath, CameraPathError, moved
from ..kernels.frame_seed import frame_seed_kernel
from ..scene import as_scene
from ..tracing.closest import check_device
from .coherence import coherence_map

__all__ = ["TemporalCoherenceResult", "camera_path", "frame_coherence_map", "temporal_same"]


def camera_path(scene, kind: str = "orbit", frames: int = 30, step: float | None = None, *,
                camera: Camera | None = None) -> CameraPath:
    """A camera path from the scene's camera (or ``camera``): one of :data:`wtrace.geometry.path.KINDS`.

    Parameters
    ----------
    scene : Scene or str
        A loaded scene or anything :func:`wtrace.load_scene` accepts.
    kind : str
        ``"orbit"`` (about the target, ``step`` degrees per frame, default 1),
        ``"dolly"`` (along the view, ``step`` view distances per frame, default
        0.01) or ``"flythrough"`` (a level circle looking ahead, ``step``
        degrees of turn per frame, default 1).
    frames : int
        Frames of the path, at least 1; frame 0 is the camera itself.
    step : float, optional
        How far the camera moves each frame (units by kind, above).
    camera : Camera, optional
        Start here instead of at the scene's camera.

    Returns
    -------
    CameraPath
        ``frames`` cameras, frame 0 the start camera.

    Raises
    ------
    CameraPathError
        Zero frames, an unknown kind, a non-finite step (a ``ValueError``).
    """
    if kind not in KINDS:
        raise CameraPathError(f"unknown camera path kind {kind!r}; valid: {', '.join(KINDS)}")
    start = as_scene(scene).camera if camera is None else camera
    return moved(start, kind, frames, step)


def temporal_same(triangles: np.ndarray) -> np.ndarray:
    """(F, H, W) bool: pixel equal to the same pixel's triangle id in the frame before (frame 0 never; a miss is -1)."""
    same = np.zeros(triangles.shape, bool)
    same[1:] = triangles[1:] == triangles[:-1]
    return same


@dataclass(repr=False)
class TemporalCoherenceResult:
    """Temporal and spatial coherence along a camera path.

    Attributes
    ----------
    scene, order : str
        The scene's name and the traversal order of the spatial coherence.
    width, height, frames : int
    path : CameraPath
    triangle : (F, H, W) int32
        Hit triangle id of each frame's primary rays, -1 on a miss.
    same : (F, H, W) bool
        Temporal map: the pixel hit the same triangle as the same pixel in the
        previous frame (miss after miss counts; frame 0 has no previous frame,
        so none of its pixels is coherent, as a strand's first ray).
    temporal : (F,) float64
        ``same[f].mean()``: the temporal coherence of each frame (0 for frame 0).
    spatial : (F,) float64
        Spatial coherence of each frame in ``order`` (:func:`wtrace.coherence_map`'s fraction).
    steps : (F,) float64
        Mean traversal steps (nodes + leaves + tests) per primary ray of each frame.
    seconds : float
        Wall time of all the frames' traces.
    switches : str
        The switches the frames were traced with.
    seeding : str
        Which triangle each ray tested first: ``"spatial"`` (the previous ray's
        in the order: the ``seed`` switch), ``"frame"`` (its pixel's in the
        previous frame: ``frame_seed=True``) or ``"none"``.
    """

    scene: str
    order: str
    width: int
    height: int
    path: CameraPath
    triangle: np.ndarray
    same: np.ndarray
    spatial: np.ndarray
    steps: np.ndarray
    seconds: float
    switches: str
    seeding: str = "spatial"

    @property
    def frames(self) -> int:
        return len(self.path)

    @property
    def pixels(self) -> int:
        return self.width * self.height

    @property
    def temporal(self) -> np.ndarray:
        """(F,) float64 fraction of each frame's pixels that are temporally coherent."""
        return self.same.reshape(len(self.same), -1).mean(axis=1) if self.pixels else np.zeros(len(self.same))

    @property
    def temporal_mean(self) -> float:
        """Mean temporal coherence over the frames after the first (0 for a one-frame path)."""
        return float(self.temporal[1:].mean()) if self.frames > 1 else 0.0

    @property
    def spatial_mean(self) -> float:
        return float(self.spatial.mean())

    def __repr__(self) -> str:
        return (f"TemporalCoherenceResult({self.scene!r}, {self.width}x{self.height}, frames={self.frames}, "
                f"temporal={self.temporal_mean:.3f}, spatial={self.spatial_mean:.3f} ({self.order}))")


def frame_coherence_map(scene, path: CameraPath, width: int = 64, height: int = 64, order: str = "hilbert", *,
                        strand: int | None = None, threads: int | None = 1,
                        optimizations: OptimizationsLike = "pet,seed", tile: int = 8,
                        device: str = "cpu", frame_seed: bool = False) -> TemporalCoherenceResult:
    """Trace every frame of ``path`` and compare each pixel's triangle with the previous frame's.

    Parameters
    ----------
    scene : Scene or str
    path : CameraPath
        The frames' cameras (:func:`camera_path`, :meth:`CameraPath.from_poses`, :meth:`CameraPath.load`).
    width, height : int
        Image size of every frame.
    order, strand, threads, optimizations, tile, device
        As :func:`wtrace.coherence_map`, for each frame (the spatial coherence
        is taken in ``order``, restarting at each strand; no switch changes a
        triangle id).
    frame_seed : bool
        Seed each pixel's ray with the triangle its pixel hit in the previous
        frame (:mod:`wtrace.kernels.frame_seed`) instead of the previous ray's
        (the ``seed`` switch then means this seed); frame 0 is unseeded.  Hits
        are unchanged, only ``steps``.

    Returns
    -------
    TemporalCoherenceResult
    """
    if not isinstance(path, CameraPath):
        raise TypeError(f"path must be a wtrace.CameraPath, got {type(path).__name__}")
    if not isinstance(frame_seed, (bool, np.bool_)):
        raise TypeError(f"frame_seed must be a bool, got {frame_seed!r}")
    if frame_seed:
        return _frame_seeded(scene, path, width, height, order, strand, threads, optimizations, tile, device)
    scene = as_scene(scene)
    width, height = check_image_size("width", width), check_image_size("height", height)
    frames = len(path)
    check_bytes(f"frame_coherence_map of {frames} frames at {width}x{height}", frames * width * height * 5,
                "5 B per pixel and frame: its triangle id and temporal map")
    triangle = np.empty((frames, height, width), np.int32)
    spatial = np.empty(frames)
    steps = np.empty(frames)
    switches = ""
    start = time.perf_counter()
    for f, cam in enumerate(path):
        c = coherence_map(scene, width, height, order, strand, camera=cam, threads=threads,
                          optimizations=optimizations, tile=tile, device=device, progress=False)
        triangle[f] = c.triangle
        spatial[f] = c.fraction
        steps[f] = float(c.steps.mean())
        switches = c.switches
    seconds = time.perf_counter() - start
    return TemporalCoherenceResult(scene=scene.name, order=order, width=width, height=height, path=path,
                                   triangle=triangle, same=temporal_same(triangle), spatial=spatial, steps=steps,
                                   seconds=seconds, switches=switches,
                                   seeding="spatial" if Optimizations.parse(optimizations).seed else "none")


#: Rays a thread of the frame-seed kernel traces in one run (they do not depend on each other).
FRAME_SEED_STRAND = 4096


def spatial_fraction(triangle: np.ndarray, flat: np.ndarray, strand: int) -> float:
    """Spatial coherence of one (H, W) id map along the order ``flat`` (row-major pixel per position),
    each strand of ``strand`` positions starting afresh: :func:`wtrace.coherence_map`'s fraction."""
    seq = triangle.reshape(-1)[flat]
    same = seq[1:] == seq[:-1]
    same[np.arange(1, len(seq)) % strand == 0] = False
    return float(same.sum()) / len(seq) if len(seq) else 0.0


def _frame_seeded(scene, path: CameraPath, width, height, order, strand, threads, optimizations, tile,
                  device) -> TemporalCoherenceResult:
    """:func:`frame_coherence_map` with the frame seed: every frame by :data:`frame_seed_kernel`."""
    opts = Optimizations.parse(optimizations)
    check_device(device)
    scene = as_scene(scene)
    width, height = check_image_size("width", width), check_image_size("height", height)
    n, frames = width * height, len(path)
    check_bytes(f"frame_coherence_map of {frames} frames at {width}x{height}", frames * n * 5 + n * 64,
                "5 B per pixel and frame, and one frame's rays and results")
    strand = check_strand(n if strand is None else strand, n)
    threads = resolve_threads(threads)
    flat = order_index(pixel_order(order, width, height, tile=tile), width)
    arrays = bvh_arrays(scene_bvh(scene), device)
    triangle = np.empty((frames, height, width), np.int32)
    spatial, steps = np.empty(frames), np.empty(frames)
    slots = wp.full(n, -1, dtype=wp.int32, device=device)
    start = time.perf_counter()
    for f, cam in enumerate(path):
        origins, directions = cam.rays(width, height)
        outs = [wp.empty(n, dtype=wp.int32, device=device) for _ in range(5)] + [wp.empty(n, dtype=float, device=device)]
        inputs = [arrays, wp.array(origins, dtype=wp.vec3, device=device),
                  wp.array(directions, dtype=wp.vec3, device=device), slots, FRAME_SEED_STRAND, int(opts.pet)]
        launch_strands(frame_seed_kernel, -(-n // FRAME_SEED_STRAND), inputs, outs, threads, device)
        slots = outs[0] if opts.seed else slots  # without the seed switch every frame stays unseeded
        ids = outs[1].numpy().reshape(height, width)
        triangle[f] = ids
        steps[f] = float(sum(a.numpy().astype(np.int64).sum() for a in outs[2:5])) / n
        spatial[f] = spatial_fraction(ids, flat, strand)
    seconds = time.perf_counter() - start
    return TemporalCoherenceResult(scene=scene.name, order=order, width=width, height=height, path=path,
                                   triangle=triangle, same=temporal_same(triangle), spatial=spatial, steps=steps,
                                   seconds=seconds, switches=str(Optimizations(pet=opts.pet, seed=opts.seed)),
                                   seeding="frame" if opts.seed else "none")
