"""Tile packets: ``trace_camera`` (closest hits of camera rays) and ``trace_shadows`` (occlusion toward a point light).

One Warp thread traces a ``tile x tile`` block of pixels together
(``kernels/packets.py``); the answers are exactly those of :func:`wtrace.trace`
on the same rays, only the work differs.
"""

from __future__ import annotations

import math
import numpy as np
import warp as wp

from .bvh import Bvh
from .camera import Camera
from .device import bvh_arrays, node_boxes
from .kernels.camera import PinholeCamera
from .kernels.packets import LIGHT_PAD_REL, TILE_SIZES, TILES_PER_STRAND, packet_kernel
from .kernels.types import Ray
from .limits import T_FAR
from .orders import check_image_size
from .parallel import launch_chunked, resolve_threads
from .shadows import Shadows
from .tracing import Hits, check_bvh, check_device

__all__ = ["Shadows", "trace_camera", "trace_shadows", "TILE_SIZES", "SHADOW_TMAX"]

#: Shadow rays end short of the light: hits count for t in (0, SHADOW_TMAX].
SHADOW_TMAX = float(np.float32(1.0 - 1.0e-4))


def check_tile(tile, name: str = "tile") -> int:
    """``tile`` as an int if it is one of :data:`TILE_SIZES`; ``ValueError`` naming ``name`` otherwise."""
    if isinstance(tile, bool) or not isinstance(tile, (int, np.integer)) or int(tile) not in TILE_SIZES:
        raise ValueError(f"{name} must be one of {TILE_SIZES}, got {tile!r}")
    return int(tile)


def pinhole(camera: Camera, width: int, height: int, device: str = "cpu") -> PinholeCamera:
    """The kernel's view of ``camera`` at this image size (rays bit-identical to ``camera.rays``)."""
    right, up, forward = camera.basis()
    tan_half = math.tan(math.radians(camera.fov) * 0.5)
    c = PinholeCamera()
    c.eye = wp.vec3(*np.asarray(camera.eye, np.float32).tolist())
    c.right = wp.vec3d(*right.tolist())
    c.up = wp.vec3d(*up.tolist())
    c.forward = wp.vec3d(*forward.tolist())
    # The screen coordinates exactly as Camera._directions computes them.
    xs = np.arange(width, dtype=np.float64)
    ys = np.arange(height, dtype=np.float64)
    c.u = wp.array(((xs + 0.5) / width * 2.0 - 1.0) * (tan_half * (width / height)), dtype=wp.float64, device=device)
    c.v = wp.array((1.0 - (ys + 0.5) / height * 2.0) * tan_half, dtype=wp.float64, device=device)
    c.width = int(width)
    c.height = int(height)
    return c


def _no_camera(device: str) -> PinholeCamera:
    c = PinholeCamera()
    c.u = wp.empty(0, dtype=wp.float64, device=device)
    c.v = wp.empty(0, dtype=wp.float64, device=device)
    return c


def run_packets(bvh: Bvh, width: int, height: int, tile: int, *, camera: Camera | None = None,
                origins=None, directions=None, t_max=None, light=None, any_hit: bool = False, pet: bool = True,
                occ: bool = False, threads: int = 1, device: str = "cpu"):
    """Launch the packet kernel over every tile; returns (t, slot, u, v, work, cached, tile) numpy arrays."""
    n = width * height
    tiles = -(-width // tile) * -(-height // tile)
    strands = -(-tiles // TILES_PER_STRAND)
    kernel = packet_kernel(tile, camera is not None, bool(any_hit), bool(pet), bool(occ), light is not None)
    cam = pinhole(camera, width, height, device) if camera is not None else _no_camera(device)
    empty3 = wp.empty(0, dtype=wp.vec3, device=device)
    if camera is None:
        if not isinstance(origins, wp.array):
            origins = wp.array(origins, dtype=wp.vec3, device=device)
            directions = wp.array(directions, dtype=wp.vec3, device=device)
            t_max = wp.array(t_max, dtype=float, device=device)
    else:
        origins, directions, t_max = empty3, empty3, wp.empty(0, dtype=float, device=device)
    lo, hi = node_boxes(bvh, device)
    pad = 0.0
    if light is not None:
        scale = max(float(np.abs(bvh.node_lo[0]).max()), float(np.abs(bvh.node_hi[0]).max()), float(np.abs(light).max()))
        pad = LIGHT_PAD_REL * scale
    lw = wp.vec3(*np.asarray(light if light is not None else (0.0, 0.0, 0.0), np.float32).tolist())
    inputs = [bvh_arrays(bvh, device), lo, hi, cam, origins, directions, t_max, lw, float(pad), int(width), int(height)]
    outs = [
        wp.empty(n, dtype=float, device=device),
        wp.empty(n, dtype=wp.int32, device=device),
        wp.empty(n, dtype=float, device=device),
        wp.empty(n, dtype=float, device=device),
        wp.empty(n, dtype=wp.vec3i, device=device),
        wp.empty(n, dtype=wp.int32, device=device),
        wp.empty(tiles, dtype=wp.vec2i, device=device),
    ]
    tt = tile * tile

    def scratch(dim: int) -> list:
        m = dim * tt
        return [wp.empty(m, dtype=Ray, device=device), wp.empty(m, dtype=float, device=device),
                wp.empty(m, dtype=wp.int32, device=device), wp.empty(m, dtype=float, device=device),
                wp.empty(m, dtype=float, device=device), wp.empty(m, dtype=wp.vec3i, device=device),
                wp.empty(m, dtype=wp.vec3, device=device), wp.empty(m, dtype=wp.vec2, device=device)]

    launch_chunked(kernel, strands, scratch, inputs, outs, threads, device=device)
    return [a.numpy() for a in outs]


def trace_camera(bvh: Bvh, camera: Camera, width: int, height: int, *, tile: int = 8,
                 threads: int | None = 1, device: str = "cpu") -> Hits:
    """Closest hits of the camera's primary rays, traced a ``tile x tile`` packet at a time.

    Parameters
    ----------
    bvh : Bvh
    camera : Camera
    width, height : int
        Image size, 1..16384; partial tiles at the right and bottom edges are fine.
    tile : int
        Rays per tile side, one of :data:`TILE_SIZES`.
    threads : int or None
        CPU threads (None: all cores); results do not depend on it.
    device : str
        Warp device.

    Returns
    -------
    Hits
        Exactly ``trace(bvh, *camera.rays(width, height))``'s ``t``,
        ``triangle``, ``u``, ``v`` (row-major, (H*W,)); the counters are the
        packet's work per ray: ``nodes`` box tests made with that ray,
        ``leaves`` its leaf box tests, ``tests`` its triangle tests.
    """
    check_bvh(bvh)
    check_device(device)
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a wtrace.Camera, got {type(camera).__name__}")
    width = check_image_size("width", width)
    height = check_image_size("height", height)
    tile = check_tile(tile)
    threads = resolve_threads(threads)
    t, slot, u, v, work, _, _ = run_packets(bvh, width, height, tile, camera=camera, threads=threads, device=device)
    return hits_from_slots(bvh, t, slot, u, v, work)


def hits_from_slots(bvh: Bvh, t, slot, u, v, work) -> Hits:
    """``Hits`` from leaf slots (ids mapped back to the mesh's triangle ids)."""
    hit = slot >= 0
    tri = np.where(hit, bvh.prim_idx[np.maximum(slot, 0)] if len(bvh.prim_idx) else -1, -1).astype(np.int32)
    return Hits(t=np.where(hit, t, np.inf).astype(np.float32), triangle=tri, u=u, v=v,
                nodes=np.ascontiguousarray(work[:, 0]), leaves=np.ascontiguousarray(work[:, 1]),
                tests=np.ascontiguousarray(work[:, 2]))


def trace_shadows(bvh: Bvh, points: np.ndarray, light, width: int, height: int, *, tile: int = 8,
                  occ: bool = True, threads: int | None = 1, device: str = "cpu") -> Shadows:
    """Is each surface point in shadow from a point light?  Traced a ``tile x tile`` packet at a time.

    Parameters
    ----------
    bvh : Bvh
    points : (H*W, 3) float32 array
        Surface points, row-major pixels; a row with a NaN sends no ray (``blocked`` False).
    light : 3 floats
        Point light position, finite.
    width, height : int
        Image size the points are laid out in.
    tile : int
        Rays per tile side, one of :data:`TILE_SIZES`.
    occ : bool
        Test each strand of tiles' last occluders first (answers unchanged).
    threads : int or None
        CPU threads (None: all cores); results do not depend on it.

    Returns
    -------
    Shadows
        Pixel ``i`` is blocked when a triangle lies at ``t`` in
        ``(0, SHADOW_TMAX]`` along ``points[i] + t * (light - points[i])``:
        the answers of ``trace(bvh, points, light - points, SHADOW_TMAX, any_hit=True)``.
    """
    check_bvh(bvh)
    check_device(device)
    width = check_image_size("width", width)
    height = check_image_size("height", height)
    tile = check_tile(tile)
    if isinstance(occ, (bool, np.bool_)) is False:
        raise TypeError(f"occ must be a bool, got {occ!r}")
    threads = resolve_threads(threads)
    try:
        lp = np.asarray(light, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"light must be 3 finite numbers, got {light!r}") from exc
    if lp.shape != (3,) or not np.all(np.isfinite(lp)) or np.any(np.abs(lp) > T_FAR):
        raise ValueError(f"light must be 3 finite numbers, got {light!r}")
    pts = np.asarray(points)
    if pts.shape != (width * height, 3):
        raise ValueError(f"points must have shape ({width * height}, 3) for a {width}x{height} image, got {pts.shape}")
    if not np.issubdtype(pts.dtype, np.floating):
        raise ValueError(f"points must be a float array, got dtype {pts.dtype}")
    pts = np.ascontiguousarray(pts, np.float32)
    dirs = lp.astype(np.float32)[None, :] - pts
    tmax = np.full(len(pts), SHADOW_TMAX, np.float32)
    return shadows_of(bvh, pts, dirs, tmax, lp.astype(np.float32), width, height, tile, occ, threads, device)


def shadows_of(bvh, origins, directions, tmax, light, width, height, tile, occ, threads, device="cpu") -> Shadows:
    """Packet any-hit of shadow rays toward ``light``, laid out as an image (NaN rows send nothing)."""
    t, slot, _, _, work, cached, tiles = run_packets(
        bvh, width, height, tile, origins=origins, directions=directions, t_max=tmax, light=light,
        any_hit=True, occ=occ, threads=threads, device=device)
    blocked = slot >= 0
    tri = np.where(blocked, bvh.prim_idx[np.maximum(slot, 0)] if len(bvh.prim_idx) else -1, -1).astype(np.int32)
    return Shadows(blocked=blocked, triangle=tri, cached=cached.astype(bool),
                   nodes=np.ascontiguousarray(work[:, 0]), leaves=np.ascontiguousarray(work[:, 1]),
                   tests=np.ascontiguousarray(work[:, 2]), tile_visits=np.ascontiguousarray(tiles[:, 0]),
                   tile_active=np.ascontiguousarray(tiles[:, 1]))
