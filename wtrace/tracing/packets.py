"""Tile packets: ``trace_camera`` (closest hits of camera rays) and ``trace_shadows`` (occlusion toward a point light).

One Warp thread traces a ``tile x tile`` block of pixels together
(``kernels/packets.py``); the answers are exactly those of :func:`wtrace.trace`
on the same rays, only the work differs.
"""

from __future__ import annotations

import functools
import math
import numpy as np
import warp as wp

from ..accel.bvh import Bvh
from ..geometry.camera import Camera
from ..accel.device import bvh_arrays, padded_boxes, triangle_ids
from ..kernels.camera import PinholeCamera
from ..kernels.packets import camera_kernel
from ..kernels.render import Materials, PrimaryHits, Shading
from ..kernels.shadow_packets import LIGHT_PAD_REL, TILES_PER_STRAND, shadow_kernel
from ..kernels.tile import TILE_SIZES, PacketNode
from ..base.limits import SHADOW_SHORTEN, T_FAR
from ..geometry.orders import check_image_size
from ..base.parallel import launch_strands, resolve_threads
from .shadows import Shadows
from .closest import Hits, check_bvh, check_device

__all__ = ["Shadows", "trace_camera", "trace_shadows", "TILE_SIZES", "SHADOW_TMAX"]

#: Shadow rays end short of the light: hits count for t in (0, SHADOW_TMAX].
SHADOW_TMAX = float(np.float32(1.0 - SHADOW_SHORTEN))


def check_flag(value, name: str) -> bool:
    """``value`` as a bool if it is one (numpy's too); ``TypeError`` naming ``name`` otherwise."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {value!r}")
    return bool(value)


def check_tile(tile, name: str = "tile") -> int:
    """``tile`` as an int if it is one of :data:`TILE_SIZES`; ``ValueError`` naming ``name`` otherwise."""
    if isinstance(tile, bool) or not isinstance(tile, (int, np.integer)) or int(tile) not in TILE_SIZES:
        raise ValueError(f"{name} must be one of {TILE_SIZES}, got {tile!r}")
    return int(tile)


def pinhole(camera: Camera, width: int, height: int, device: str = "cpu") -> PinholeCamera:
    """The kernel's view of ``camera`` at this image size (rays bit-identical to ``camera.rays``).

    Kept for the last few (camera, size, device) asked for: a render or a
    sweep asks for the same one again and again.
    """
    try:
        hash(camera)
    except TypeError:  # a camera holding unhashable values: made afresh
        return _make_pinhole(camera, int(width), int(height), str(device))
    return _pinhole(camera, int(width), int(height), str(device))


def _make_pinhole(camera: Camera, width: int, height: int, device: str) -> PinholeCamera:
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


_pinhole = functools.lru_cache(maxsize=8)(_make_pinhole)


def packet_nodes(bvh: Bvh, device: str = "cpu") -> wp.array:
    """The tree as the packet kernels read it: one 48-byte ``PacketNode`` per node (uploaded once)."""
    key = (device, "packet_nodes")
    cached = bvh._device_cache.get(key)
    if cached is None:
        lo, hi = padded_boxes(bvh)
        gap = np.zeros_like(lo)
        interior = np.flatnonzero(~bvh.leaf_mask)
        left, right = interior + 1, bvh.node_first[interior]
        gap[interior] = (lo[right] + hi[right]) - (lo[left] + hi[left])
        host: np.ndarray = np.zeros(bvh.node_count_total, PacketNode.numpy_dtype())  # type: ignore[attr-defined]
        host["lo"], host["hi"], host["gap"] = lo, hi, gap
        host["link"] = np.stack([bvh.node_first, bvh.node_count], axis=1)
        cached = bvh._device_cache[key] = wp.array(host, dtype=PacketNode, device=device)
    return cached


def _tile_count(width: int, height: int, tile: int) -> int:
    return -(-width // tile) * -(-height // tile)


def camera_packets(bvh: Bvh, camera: Camera, width: int, height: int, tile: int, *, counters: bool = True,
                   threads: int = 1, device: str = "cpu") -> dict[str, wp.array]:
    """Launch the camera-packet kernel over every tile; Warp arrays ``t``, ``slot``, ``u``, ``v``, ``work``, ``tiles``.

    ``work`` (per pixel) and ``tiles`` (per tile) hold counters only when
    ``counters`` is true (else they are empty).
    """
    n = width * height
    tiles = _tile_count(width, height, tile)
    kernel = camera_kernel(tile, bool(counters))
    out = {
        "t": wp.empty(n, dtype=float, device=device),
        "slot": wp.empty(n, dtype=wp.int32, device=device),
        "u": wp.empty(n, dtype=float, device=device),
        "v": wp.empty(n, dtype=float, device=device),
        "work": wp.empty(n if counters else 0, dtype=wp.vec3i, device=device),
        "tiles": wp.empty(tiles if counters else 0, dtype=wp.vec2i, device=device),
    }
    inputs = [packet_nodes(bvh, device), bvh_arrays(bvh, device), pinhole(camera, width, height, device)]
    wp.load_module(kernel.module, device=device)
    launch_strands(kernel, tiles, inputs, list(out.values()), threads, device)
    return out


@functools.lru_cache(maxsize=None)
def _empty(dtype, device: str) -> wp.array:
    return wp.empty(0, dtype=dtype, device=device)


@functools.lru_cache(maxsize=None)
def _no_hits(device: str) -> PrimaryHits:
    """The empty ``PrimaryHits`` the loaded-rays variant takes in their place."""
    h = PrimaryHits()
    h.cam = _make_pinhole(Camera(eye=(0.0, 0.0, 1.0), target=(0.0, 0.0, 0.0)), 1, 1, device)
    h.slot = wp.empty(0, dtype=wp.int32, device=device)
    h.u = wp.empty(0, dtype=float, device=device)
    h.v = wp.empty(0, dtype=float, device=device)
    h.mats = Materials()
    for name, dtype in (("kind", wp.int32), ("color", wp.vec3), ("params", wp.vec4), ("slot_material", wp.int32)):
        setattr(h.mats, name, wp.empty(0, dtype=dtype, device=device))
    h.shading = Shading()
    return h


def light_pad(bvh: Bvh, light) -> float:
    """Growth of the boxes tested from ``light``: LIGHT_PAD_REL of the largest |coordinate| of the scene and light."""
    scale = max(float(np.abs(bvh.root_box[0]).max()), float(np.abs(bvh.root_box[1]).max()),
                float(np.abs(np.asarray(light, np.float64)).max()))
    return LIGHT_PAD_REL * scale


def shadow_packets(bvh: Bvh, origins, directions, t_max, light, width: int, height: int, tile: int, *,
                   occ: bool = True, counters: bool = True, threads: int = 1, device: str = "cpu",
                   out: dict[str, wp.array] | None = None, hits=None) -> dict[str, wp.array]:
    """Launch the shadow-packet kernel; Warp arrays ``slot``, ``cached``, ``work``, ``tiles``.

    ``origins``, ``directions`` (N, 3) and ``t_max`` (N,) are numpy or Warp
    arrays laid out as the image (row-major); every ray ends at ``light``.
    With ``hits`` (a ``kernels.render.PrimaryHits``) the kernel makes each
    pixel's shadow ray from its primary hit instead (the three arrays are
    then None).  ``out`` may hold preallocated (N,) ``slot``, ``cached``
    and ``work`` arrays (views into a caller's per-light rows) to write into.
    """
    n = width * height
    tiles = _tile_count(width, height, tile)
    kernel = shadow_kernel(tile, bool(occ), bool(counters), hits is not None)
    if hits is not None:
        origins = directions = _empty(wp.vec3, device)
        t_max = _empty(float, device)
    else:
        hits = _no_hits(device)
    if not isinstance(origins, wp.array):
        origins = wp.array(np.ascontiguousarray(origins, np.float32), dtype=wp.vec3, device=device)
        directions = wp.array(np.ascontiguousarray(directions, np.float32), dtype=wp.vec3, device=device)
        t_max = wp.array(np.ascontiguousarray(t_max, np.float32), dtype=float, device=device)
    given = out or {}
    fresh = {
        "slot": lambda: wp.empty(n, dtype=wp.int32, device=device),
        "cached": lambda: wp.empty(n, dtype=wp.int32, device=device),
        "work": lambda: wp.empty(n if counters else 0, dtype=wp.vec3i, device=device),
        "tiles": lambda: wp.empty(tiles if counters else 0, dtype=wp.vec2i, device=device),
    }
    out = {k: given[k] if given.get(k) is not None else make() for k, make in fresh.items()}
    lp = np.asarray(light, np.float32)
    inputs = [packet_nodes(bvh, device), bvh_arrays(bvh, device), origins, directions, t_max, hits,
              wp.vec3(*lp.tolist()), float(light_pad(bvh, lp)), int(width), int(height)]
    wp.load_module(kernel.module, device=device)
    launch_strands(kernel, -(-tiles // TILES_PER_STRAND), inputs, list(out.values()), threads, device)
    return out


def trace_camera(bvh: Bvh, camera: Camera, width: int, height: int, *, tile: int = 8,
                 threads: int | None = 1, counters: bool = True, device: str = "cpu") -> Hits:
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
    counters : bool
        Count the work per ray (the counted kernel variant, about 3-5 %
        slower); with False the counters are all zero.
    device : str
        Warp device.

    Returns
    -------
    Hits
        Exactly ``trace(bvh, *camera.rays(width, height))``'s ``t``,
        ``triangle``, ``u``, ``v`` (row-major, (H*W,)), whatever ``counters``;
        the counters are the packet's work per ray: ``nodes`` interior box
        tests made with that ray, ``leaves`` its leaf box tests, ``tests``
        its triangle tests (a first-active search counts one test for every
        live ray it tried).
    """
    check_bvh(bvh)
    check_device(device)
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a wtrace.Camera, got {type(camera).__name__}")
    width = check_image_size("width", width)
    height = check_image_size("height", height)
    tile = check_tile(tile)
    counters = check_flag(counters, "counters")
    threads = resolve_threads(threads)
    out = camera_packets(bvh, camera, width, height, tile, counters=counters, threads=threads, device=device)
    return hits_from_slots(bvh, out)


def split_work(work: wp.array, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(nodes, leaves, tests) int32 columns of a kernel's counters, zeros when it kept none."""
    if work.shape[0] == 0:
        zero = np.zeros(n, np.int32)
        return zero, zero.copy(), zero.copy()
    w = work.numpy()
    return np.ascontiguousarray(w[:, 0]), np.ascontiguousarray(w[:, 1]), np.ascontiguousarray(w[:, 2])


def hits_from_slots(bvh: Bvh, out: dict) -> Hits:
    """``Hits`` of a camera-packet launch (leaf slots mapped back to the mesh's triangle ids)."""
    slot = out["slot"].numpy()
    t = out["t"].numpy()
    nodes, leaves, tests = split_work(out["work"], len(slot))
    return Hits(t=np.where(slot >= 0, t, np.inf).astype(np.float32), triangle=triangle_ids(bvh, slot),
                u=out["u"].numpy(), v=out["v"].numpy(), nodes=nodes, leaves=leaves, tests=tests)


def trace_shadows(bvh: Bvh, points: np.ndarray, light, width: int, height: int, *, tile: int = 8,
                  occ: bool = True, threads: int | None = 1, counters: bool = True, device: str = "cpu") -> Shadows:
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
    counters : bool
        Count the work per ray and per tile (the counted kernel variant,
        3-7 % slower); with False ``nodes``, ``leaves``, ``tests`` are zero
        and ``tile_visits``, ``tile_active`` are None.
    device : str
        Warp device.

    Returns
    -------
    Shadows
        Pixel ``i`` is blocked when a triangle lies at ``t`` in
        ``(0, SHADOW_TMAX]`` along ``points[i] + t * (light - points[i])``:
        the answers of ``trace(bvh, points, light - points, SHADOW_TMAX, any_hit=True)``.
        Counters: ``nodes`` and ``leaves`` box tests made with the ray (of
        interior nodes, of leaves), ``tests`` its triangle tests, occluder
        cache tests included.
    """
    check_bvh(bvh)
    check_device(device)
    width = check_image_size("width", width)
    height = check_image_size("height", height)
    tile = check_tile(tile)
    occ = check_flag(occ, "occ")
    counters = check_flag(counters, "counters")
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
    return shadows_of(bvh, pts, dirs, tmax, lp.astype(np.float32), width, height, tile, occ, threads, device,
                      counters=counters)


def shadows_of(bvh, origins, directions, tmax, light, width, height, tile, occ, threads, device="cpu", *,
               counters: bool = True) -> Shadows:
    """Packet any-hit of shadow rays toward ``light``, laid out as an image (NaN rows send nothing)."""
    out = shadow_packets(bvh, origins, directions, tmax, light, width, height, tile, occ=occ, counters=counters,
                         threads=threads, device=device)
    slot = out["slot"].numpy()
    nodes, leaves, tests = split_work(out["work"], len(slot))
    tiles = out["tiles"].numpy() if counters else None
    return Shadows(blocked=slot >= 0, triangle=triangle_ids(bvh, slot), cached=out["cached"].numpy().astype(bool),
                   nodes=nodes, leaves=leaves, tests=tests,
                   tile_visits=None if tiles is None else np.ascontiguousarray(tiles[:, 0]),
                   tile_active=None if tiles is None else np.ascontiguousarray(tiles[:, 1]))
