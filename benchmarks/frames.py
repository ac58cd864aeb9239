"""One frame's rays and the peer measurements on them.

A :class:`Frame` holds a scene's camera rays permuted into a traversal order,
their closest hits (wtrace), and the shadow rays of the hit points toward the
scene's first light: origin = hit point + 1e-4 * scene diagonal along the
normal facing the ray, tmax = distance to the light * (1 - 1e-4).  Every
method of :func:`measure_frame` traces exactly these arrays.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np

import wtrace
from wtrace.device import scene_bvh
from wtrace.orders import pixel_order

from . import peers_embree, peers_warp, wtrace_strands


@dataclass
class Frame:
    scene: object
    width: int
    height: int
    order: str
    origins: np.ndarray  # (N, 3) primary rays in traversal order
    directions: np.ndarray
    triangle: np.ndarray  # (N,) wtrace closest hit id, -1 on a miss
    t: np.ndarray
    shadow_origins: np.ndarray  # (M, 3), M = primary hits, same order
    shadow_directions: np.ndarray
    shadow_tmax: np.ndarray

    @property
    def primary_rays(self) -> int:
        return len(self.origins)

    @property
    def shadow_rays(self) -> int:
        return len(self.shadow_origins)


def make_frame(scene, width: int, height: int, order: str = "hilbert") -> Frame:
    if isinstance(scene, str):
        scene = wtrace.load_scene(scene)
    o, d = scene.camera.rays(width, height)
    xy = pixel_order(order, width, height)
    flat = xy[:, 1].astype(np.int64) * width + xy[:, 0]
    o, d = np.ascontiguousarray(o[flat]), np.ascontiguousarray(d[flat])
    bvh = scene_bvh(scene)
    hits = wtrace.trace(bvh, o, d)
    so, sd, st = shadow_rays(scene, o, d, hits.t, hits.triangle)
    return Frame(scene, width, height, order, o, d, hits.triangle, hits.t, so, sd, st)


def shadow_rays(scene, origins, directions, t, triangle, light: int = 0):
    """Shadow rays of the hit primary rays toward ``scene.lights[light]``: (origins, unit dirs, tmax)."""
    hit = np.flatnonzero(triangle >= 0)
    lo, hi = scene.bounds
    eps = 1e-4 * max(float(np.linalg.norm(np.asarray(hi, np.float64) - lo)), 1e-6)
    o = origins[hit].astype(np.float64)
    d = directions[hit].astype(np.float64)
    p = o + t[hit, None].astype(np.float64) * d
    tri = scene.vertices[scene.faces[triangle[hit]]].astype(np.float64)  # (M, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    n = np.where((np.einsum("ij,ij->i", n, d) > 0)[:, None], -n, n)  # face the incoming ray
    so = p + eps * n
    to_light = np.asarray(scene.lights[light].position, np.float64)[None, :] - so
    dist = np.linalg.norm(to_light, axis=1)
    sd = to_light / np.maximum(dist, 1e-30)[:, None]
    tmax = dist * (1.0 - 1e-4)
    return so.astype(np.float32), sd.astype(np.float32), tmax.astype(np.float32)


def median_seconds(fn, repeat: int):
    """Warm-up call, then the median wall time of ``repeat`` calls; returns (seconds, last result)."""
    out = fn()
    times = []
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def mrays(n: int, seconds: float) -> float:
    return n / seconds / 1e6 if seconds > 0 else float("nan")


_PEER_CACHE: dict = {}


def peers_for(scene, repeat: int = 3):
    """(WarpMeshPeer, EmbreePeer or None, build seconds dict) of a scene, cached per scene object."""
    key = id(scene)
    if key in _PEER_CACHE and _PEER_CACHE[key][0] is scene:
        return _PEER_CACHE[key][1:]
    v, f = scene.vertices, scene.faces
    peers_warp.warm_up()
    builds = {}
    builds["wtrace_build_s"], _ = median_seconds(lambda: wtrace.build_bvh(v, f, threads=1), repeat)
    builds["wtrace_build2_s"], _ = median_seconds(lambda: wtrace.build_bvh(v, f, threads=2), repeat)
    builds["warp_mesh_build_s"], warp = median_seconds(lambda: peers_warp.WarpMeshPeer(v, f), repeat)
    embree = None
    if peers_embree.available():
        builds["embree_build_s"], embree = median_seconds(lambda: peers_embree.EmbreePeer(v, f), repeat)
    _PEER_CACHE[key] = (scene, warp, embree, builds)
    return warp, embree, builds


def measure_peers(frame: Frame, repeat: int = 3) -> dict:
    """Mrays/s and agreement of Warp's mesh BVH and Embree on the frame's primary and shadow rays.

    Agreement is against wtrace's answers: primary = same triangle id (miss = -1),
    primary_hit = same hit/miss, shadow = same occluded/free.
    """
    warp, embree, builds = peers_for(frame.scene, repeat)
    bvh = scene_bvh(frame.scene)
    o, d = frame.origins, frame.directions
    so, sd, st = frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax
    out: dict = dict(builds)
    wt_blocked = wtrace.trace(bvh, so, sd, st, any_hit=True).hit

    def measure(prefix: str, closest, occluded) -> None:
        secs, (_t, face) = median_seconds(lambda: closest(o, d), repeat)
        out[f"{prefix}_primary_mrays"] = mrays(len(o), secs)
        out[f"{prefix}_primary_agree"] = float(np.mean(face == frame.triangle))
        out[f"{prefix}_primary_hit_agree"] = float(np.mean((face >= 0) == (frame.triangle >= 0)))
        secs, blocked = median_seconds(lambda: occluded(so, sd, st), repeat)
        out[f"{prefix}_shadow_mrays"] = mrays(len(so), secs)
        out[f"{prefix}_shadow_agree"] = float(np.mean(blocked == wt_blocked)) if len(so) else 1.0

    measure("warp_mesh", warp.closest, warp.anyhit)
    if embree is not None:
        measure("embree", embree.closest, embree.occluded)
    out["shadow_blocked_fraction"] = float(np.mean(wt_blocked)) if len(so) else 0.0
    return out


def measure_wtrace(frame: Frame, repeat: int = 3, *, pet=True, seed=True, occ=True, set_=True, threads=1) -> dict:
    """wtrace on the frame: plain ``trace`` closest / any-hit and the strand kernels with the given switches."""
    bvh = scene_bvh(frame.scene)
    wtrace_strands.warm_up(bvh)
    o, d = frame.origins, frame.directions
    so, sd, st = frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax
    out: dict = {}
    secs, h = median_seconds(lambda: wtrace.trace(bvh, o, d, pet=pet), repeat)
    out["wtrace_trace_primary_mrays"] = mrays(len(o), secs)
    out["wtrace_trace_primary_steps"] = float(h.steps.mean())
    secs, h = median_seconds(lambda: wtrace.trace(bvh, so, sd, st, any_hit=set_, pet=pet), repeat)
    out["wtrace_trace_shadow_mrays"] = mrays(len(so), secs)
    out["wtrace_trace_shadow_steps"] = float(h.steps.mean()) if len(so) else 0.0
    secs, (tri, steps) = median_seconds(
        lambda: wtrace_strands.primary(bvh, o, d, pet=pet, seed=seed, threads=threads), repeat
    )
    out["wtrace_primary_mrays"] = mrays(len(o), secs)
    out["wtrace_primary_steps"] = float(steps.mean())
    out["wtrace_primary_agree"] = float(np.mean(tri == frame.triangle))
    secs, (blocked, steps, occ_hits) = median_seconds(
        lambda: wtrace_strands.shadow(bvh, so, sd, st, pet=pet, occ=occ, set_=set_, threads=threads), repeat
    )
    out["wtrace_shadow_mrays"] = mrays(len(so), secs)
    out["wtrace_shadow_steps"] = float(steps.mean()) if len(so) else 0.0
    out["wtrace_shadow_occ_hit_rate"] = occ_hits / len(so) if len(so) else 0.0
    return out
