"""Shadow rays: the one rule that makes them (shared with the renderer), and strands of them with OCC / SET.

:func:`shadow_rays` runs the renderer's own ``shadow_ray`` function on given
primary hits, so the rays that peers and benchmarks trace are exactly the
ones a render sends.  :func:`trace_shadow_strands` traces such a batch in
order with the occluder cache carried along each strand; the cache holds the
last occluder's triangle or its whole leaf (``occ_cache``), and the batch is
traced in the order given or sorted in light space (``shadow_order``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..base.counters import TraversalSteps
from ..accel.bvh import Bvh
from ..base import limits
from ..accel.device import (bvh_arrays, leaf_ranges, scene_bvh, scene_structs, shading_struct, slot_of_triangle,
                            switches, triangle_ids)
from ..kernels import render as rk
from ..kernels.shadows import light_key_kernel, shadow_kernel
from ..kernels.occ_keep import OCC_KEEPS
from ..kernels.strands import OCC_CACHES
from ..geometry.orders import hilbert_xy2d
from ..base.optimizations import Optimizations, OptimizationsLike
from ..base.parallel import check_strand, launch_strands, resolve_threads
from .closest import Hits, _rescale_tiny, as_numbers, as_rays, check_bvh, check_device

__all__ = ["OCC_CACHES", "OCC_KEEPS", "SHADOW_ORDERS", "Shadows", "check_light", "check_occ_cache", "check_occ_keep", "check_shadow_order",
           "light_space_key", "light_space_order", "octahedral", "shadow_rays", "trace_shadow_strands"]

#: Orders a batch of shadow rays can be traced in: as given (pixel order) or sorted in light space.
SHADOW_ORDERS = ("pixel", "light")
#: Side of the octahedral grid the light-space Hilbert key is taken on.
LIGHT_GRID = limits.LIGHT_GRID


def check_occ_cache(occ_cache) -> str:
    """``occ_cache`` if it is one of :data:`OCC_CACHES`, else ``ValueError``."""
    if not isinstance(occ_cache, str) or occ_cache not in OCC_CACHES:
        raise ValueError(f"unknown occ_cache {occ_cache!r}; valid: {', '.join(OCC_CACHES)}")
    return occ_cache


def check_occ_keep(occ_keep) -> str:
    """``occ_keep`` if it is one of :data:`OCC_KEEPS`, else ``ValueError``."""
    if not isinstance(occ_keep, str) or occ_keep not in OCC_KEEPS:
        raise ValueError(f"unknown occ_keep {occ_keep!r}; valid: {', '.join(OCC_KEEPS)}")
    return occ_keep


def check_shadow_order(shadow_order) -> str:
    """``shadow_order`` if it is one of :data:`SHADOW_ORDERS`, else ``ValueError``."""
    if not isinstance(shadow_order, str) or shadow_order not in SHADOW_ORDERS:
        raise ValueError(f"unknown shadow_order {shadow_order!r}; valid: {', '.join(SHADOW_ORDERS)}")
    return shadow_order


def octahedral(d: np.ndarray) -> np.ndarray:
    """(N, 2) float64 in [0, 1]^2: the octahedral map of (N, 3) directions (need not be unit length).

    The upper hemisphere (z >= 0) fills the inner diamond, the lower one is
    folded onto the corners, so nearby directions land nearby.
    """
    d = np.asarray(d, np.float64)
    p = d / np.maximum(np.abs(d).sum(axis=1, keepdims=True), 1e-300)
    x, y = p[:, 0].copy(), p[:, 1].copy()
    low = p[:, 2] < 0
    sx = np.where(x[low] >= 0, 1.0, -1.0)
    sy = np.where(y[low] >= 0, 1.0, -1.0)
    x[low], y[low] = (1.0 - np.abs(p[low, 1])) * sx, (1.0 - np.abs(p[low, 0])) * sy
    return np.clip(np.stack([x, y], axis=1) * 0.5 + 0.5, 0.0, 1.0)


def light_space_key(directions: np.ndarray) -> np.ndarray:
    """(N,) int64 Hilbert index of each shadow ray's direction *from* the light (numpy reference).

    ``directions`` point toward the light, so the key is taken of their
    negation, on a :data:`LIGHT_GRID` square over :func:`octahedral`.
    """
    uv = octahedral(-np.asarray(directions, np.float64))
    q = np.minimum((uv * LIGHT_GRID).astype(np.int64), LIGHT_GRID - 1)
    return hilbert_xy2d(LIGHT_GRID, q[:, 0], q[:, 1])


def light_space_order(directions: np.ndarray, device: str = "cpu") -> np.ndarray:
    """(N,) int64 permutation sorting shadow rays by :func:`light_space_key` (computed by a Warp kernel).

    Ties keep the given (pixel) order.
    """
    d = np.ascontiguousarray(directions, np.float32)
    key = wp.empty(len(d), dtype=wp.int32, device=device)
    if len(d):
        wp.launch(light_key_kernel, dim=len(d), inputs=[wp.array(d, dtype=wp.vec3, device=device)], outputs=[key],
                  device=device)
    return np.argsort(key.numpy(), kind="stable")


def check_light(scene, light) -> int:
    """``light`` as an index into ``scene.lights``: ``TypeError`` unless an int, ``ValueError`` out of range."""
    if isinstance(light, bool) or not isinstance(light, (int, np.integer)):
        raise TypeError(f"light must be an int index into scene.lights, got {type(light).__name__} {light!r}")
    n = len(scene.lights)
    if not 0 <= light < n:
        valid = f"0..{n - 1}" if n else "none: the scene has no lights"
        raise ValueError(f"light {light!r} is out of range: scene {scene.name!r} has {n} light(s) (valid: {valid})")
    return int(light)


def shadow_rays(scene, directions: np.ndarray, hits: Hits, light: int = 0, *, device: str = "cpu"):
    """The shadow rays a render sends from the primary hits ``hits`` toward ``scene.lights[light]``.

    Parameters
    ----------
    scene : Scene
    directions : (N, 3) float32
        The primary rays' directions (the hit side of a surface faces them).
    hits : Hits
        Their closest hits, as :func:`wtrace.trace` returns them.
    light : int
        Index into ``scene.lights``.

    Returns
    -------
    origins, directions : (N, 3) float32
        From the hit point lifted off the surface, unit length toward the
        light; NaN rows where no shadow ray is sent (a miss, glass, a light
        behind the surface or on it).
    tmax : (N,) float32
        Distance to the light shortened by ``limits.SHADOW_SHORTEN`` (1e-4) of itself.
    """
    light = check_light(scene, light)
    bvh = scene_bvh(scene)
    d = np.ascontiguousarray(directions, np.float32)
    n = len(d)
    if hits.triangle.shape != (n,):
        raise ValueError(f"hits must have {n} rays, got {hits.triangle.shape}")
    slot = np.where(hits.triangle >= 0, slot_of_triangle(bvh)[np.maximum(hits.triangle, 0)], -1).astype(np.int32)
    mats, _ = scene_structs(scene, bvh, device)
    org, sdir, tmax = (wp.empty(n, dtype=dt, device=device) for dt in (wp.vec3, wp.vec3, float))
    if n:
        lp = np.asarray(scene.lights[light].position, np.float32)
        wp.launch(rk.primary_shadow_rays_kernel, dim=n, device=device,
                  inputs=[bvh_arrays(bvh, device), mats, shading_struct(scene), wp.vec3(*lp.tolist()),
                          wp.array(d, dtype=wp.vec3, device=device), wp.array(slot, dtype=wp.int32, device=device),
                          wp.array(np.ascontiguousarray(hits.u, np.float32), dtype=float, device=device),
                          wp.array(np.ascontiguousarray(hits.v, np.float32), dtype=float, device=device)],
                  outputs=[org, sdir, tmax])
    return org.numpy(), sdir.numpy(), tmax.numpy()


@dataclass(repr=False)
class Shadows(TraversalSteps):
    """Answers and work of a batch of shadow rays, per ray (packets: per pixel, row-major).

    Attributes
    ----------
    blocked : bool, a triangle lies between the point and the light.
    triangle : int32, a blocker's triangle id, -1 where unblocked or no ray
        was sent.  Which blocker depends on the switches and the batch: the
        cache's triangle when OCC answered, the first one the walk met with
        SET (or in a packet), the closest by (t, id) without SET; ``blocked``
        never does.
    cached : bool, answered by the occluder cache.
    nodes, leaves, tests : int32, box tests (packets) or interior nodes (strands),
        leaf visits and triangle tests spent on the ray.
    tile_visits, tile_active : (tiles,) int32 for packets, else None: interior
        nodes each tile visited and the sum of its active rays over those visits.
    order : (N,) int64 (strands) the tracing order: position k traced ray ``order[k]``
        (the identity for ``shadow_order="pixel"``).
    strand : rays per strand, along ``order`` (strands).
    seconds : wall time of the sort (if any) and the trace (strands).
    sort_seconds : the part of ``seconds`` the light-space sort took.
    occ_cache, shadow_order, occ_keep : the switches it was traced with.
    """

    blocked: np.ndarray
    triangle: np.ndarray
    cached: np.ndarray
    nodes: np.ndarray
    leaves: np.ndarray
    tests: np.ndarray
    tile_visits: np.ndarray | None = None
    tile_active: np.ndarray | None = None
    order: np.ndarray | None = None
    strand: int = 0
    seconds: float = 0.0
    sort_seconds: float = 0.0
    occ_cache: str = "triangle"
    shadow_order: str = "pixel"
    occ_keep: str = "first"


    def __repr__(self) -> str:
        return f"Shadows(rays={len(self.blocked)}, blocked={int(self.blocked.sum())}, cached={int(self.cached.sum())})"


def trace_shadow_strands(bvh: Bvh, origins: np.ndarray, directions: np.ndarray, tmax: np.ndarray, *,
                         optimizations: OptimizationsLike = "thesis", strand: int | None = None,
                         threads: int | None = 1, occ_cache: str = "triangle", shadow_order: str = "pixel",
                         occ_keep: str = "first", device: str = "cpu") -> Shadows:
    """Shadow rays in the order given, ``strand`` consecutive rays per Warp thread.

    ``occ`` re-tests each strand's last occluder first (``occ_cache``
    "triangle", the thesis's cache, or "leaf": every triangle of the BVH
    leaf that held it), ``set`` stops a ray at its first blocker (else the
    closest blocker is found), ``pet`` culls boxes beyond the current hit.
    ``shadow_order="light"`` first sorts the batch by
    :func:`light_space_order` (the sort is timed with the trace) and strands
    follow the sorted order.  ``occ_keep`` picks the blocker the cache keeps
    after a traversal: "first" (the one the traversal found: the first with
    ``set``, the closest without), "closest" (to the ray's origin) or
    "light" (closest to the light); the last two walk the segment once more
    when a traversal finds a blocker (its work is counted), to test the
    thesis's hypothesis that the first blocker occludes more of the next
    rays.  ``strand`` defaults to the whole batch over ``threads``; answers
    never depend on any of these, and are returned in the order given
    (``triangle``, the kept blocker, does).
    """
    check_bvh(bvh)
    check_device(device)
    opts = Optimizations.parse(optimizations)
    threads = resolve_threads(threads)
    check_occ_cache(occ_cache)
    check_shadow_order(shadow_order)
    check_occ_keep(occ_keep)
    o, d = as_rays(origins, directions)
    t = np.ascontiguousarray(as_numbers(tmax, "tmax"), np.float32)
    n = len(o)
    if t.shape != (n,):
        raise ValueError(f"origins, directions (N, 3) and tmax (N,) must agree, got {o.shape}, {d.shape}, {t.shape}")
    d, scale = _rescale_tiny(d)  # as trace(): tiny directions traced along the same line, scaled by 2**k
    if scale is not None:
        t = (t.astype(np.float64) / scale).astype(np.float32)
    kernel = shadow_kernel(occ_cache, occ_keep)
    wp.load_module(kernel.module, device=device)  # compile outside the timing
    if shadow_order == "light":
        wp.load_module(light_key_kernel.module, device=device)
    arrays, ranges = bvh_arrays(bvh, device), leaf_ranges(bvh, device)
    blocked = wp.zeros(n, dtype=wp.int32, device=device)
    counters = wp.zeros(n, dtype=wp.vec4i, device=device)
    order = np.arange(n, dtype=np.int64)
    strand = check_strand(max(1, -(-n // threads)) if strand is None else strand, max(n, 1))
    start = time.perf_counter()
    sort_seconds = 0.0
    if n:
        if shadow_order == "light":
            order = light_space_order(d)
            o, d, t = o[order], d[order], t[order]
        sort_seconds = time.perf_counter() - start
        inputs: list[object] = [arrays, ranges, wp.array(o, dtype=wp.vec3, device=device),
                  wp.array(d, dtype=wp.vec3, device=device), wp.array(t, dtype=float, device=device),
                  switches(opts), strand]
        launch_strands(kernel, -(-n // strand), inputs, [blocked, counters], threads, device)
        wp.synchronize_device(device)
    seconds = time.perf_counter() - start
    slot = np.empty(n, np.int32)
    c = np.empty((n, 4), np.int32)
    slot[order] = blocked.numpy()
    c[order] = counters.numpy().reshape(-1, 4)
    return Shadows(blocked=slot >= 0, triangle=triangle_ids(bvh, slot), cached=c[:, 3] != 0,
                   nodes=np.ascontiguousarray(c[:, 0]), leaves=np.ascontiguousarray(c[:, 1]),
                   tests=np.ascontiguousarray(c[:, 2]), order=order, strand=strand, seconds=seconds,
                   sort_seconds=sort_seconds, occ_cache=occ_cache, shadow_order=shadow_order,
                   occ_keep=occ_keep)
