"""One frame's rays and the peer measurements on them.

A :class:`Frame` holds a scene's camera rays permuted into a traversal order,
their closest hits (wtrace), and the shadow rays of the hit points toward the
scene's first light: origin = hit point + 1e-4 * scene diagonal along the
normal facing the ray, tmax = distance to the light * (1 - 1e-4).  Every
measurement below traces exactly these arrays.

The wtrace ways of tracing a frame are listed in :data:`PRIMARY_VARIANTS` and
:data:`SHADOW_VARIANTS`; each gives the columns ``<name>_primary_mrays``,
``_steps``, ``_agree`` (resp. ``<name>_shadow_mrays``, ``_steps``,
``_occ_hit_rate``, ``_agree``) of the peers and trace sweeps.  Append a
:class:`Variant` to add a row of figures (tile packets, the BVH4, ...).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import tracing
from ..device import scene_bvh
from ..optimizations import Optimizations
from ..orders import order_index, pixel_order
from . import strands
from .rows import median_seconds, mrays, time_build

__all__ = ["Frame", "PRIMARY_VARIANTS", "SHADOW_VARIANTS", "Variant", "frame_columns", "make_frame",
           "measure_peers", "measure_wtrace", "shadow_rays"]


@dataclass
class Frame:
    """The ordered primary rays of one image, their wtrace hits, and the shadow rays of those hits."""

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
    """The frame of ``scene`` (a ``Scene``) at ``width`` x ``height`` in ``order``."""
    o, d = scene.camera.rays(width, height)
    flat = order_index(pixel_order(order, width, height), width)
    o, d = np.ascontiguousarray(o[flat]), np.ascontiguousarray(d[flat])
    hits = tracing.trace(scene_bvh(scene), o, d)
    so, sd, st = shadow_rays(scene, o, d, hits.t, hits.triangle)
    return Frame(scene, width, height, order, o, d, hits.triangle, hits.t, so, sd, st)


# TODO(lead): use wtrace.shadows -- the same rule as the render kernel's shadow rays, in numpy.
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


# ------------------------------------------------------------------- peers
PEER_NAMES = ("warp_mesh", "embree")
_PEER_CACHE: dict = {}


def peers_for(scene, repeat: int = 3):
    """(WarpMeshPeer, EmbreePeer or None, build seconds dict) of a scene, cached per scene object."""
    key = id(scene)
    if key in _PEER_CACHE and _PEER_CACHE[key][0] is scene:
        return _PEER_CACHE[key][1:]
    builds, warp, embree = time_build(scene.vertices, scene.faces, repeat)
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
    wt_blocked = tracing.trace(bvh, so, sd, st, any_hit=True).hit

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
    out["peer_primary_rays"] = frame.primary_rays
    out["peer_shadow_rays"] = frame.shadow_rays
    return out


# ----------------------------------------------------------------- wtrace
@dataclass(frozen=True)
class Variant:
    """One wtrace way of tracing a frame's primary or shadow rays.

    ``fn(frame, bvh, opts, threads)`` returns ``(triangle (N,), steps (N,))`` for
    primary rays and ``(blocked (M,) bool, steps (M,), occ_hits int)`` for shadow rays.
    """

    name: str
    fn: Callable


def _trace_primary(frame, bvh, opts, threads):
    h = tracing.trace(bvh, frame.origins, frame.directions, pet=opts.pet)
    return h.triangle, h.steps


def _trace_shadow(frame, bvh, opts, threads):
    h = tracing.trace(bvh, frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax,
                      any_hit=opts.set, pet=opts.pet)
    return h.hit, h.steps, 0


def _strand_primary(frame, bvh, opts, threads):
    return strands.primary(bvh, frame.origins, frame.directions, pet=opts.pet, seed=opts.seed, threads=threads)


def _strand_shadow(frame, bvh, opts, threads):
    return strands.shadow(bvh, frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax,
                          pet=opts.pet, occ=opts.occ, set_=opts.set, threads=threads)


#: wtrace on a frame's primary rays: ``wtrace_trace`` = plain ``trace()`` (PET as the row says),
#: ``wtrace`` = the coherence strand kernel with the row's PET / seed.
#: Hook: the lead appends ``trace_camera(tile=4/8/16)`` and BVH4 variants here.
PRIMARY_VARIANTS: list[Variant] = [
    Variant("wtrace_trace", _trace_primary),
    Variant("wtrace", _strand_primary),
]
#: wtrace on a frame's shadow rays: ``wtrace_trace`` = ``trace()`` (any-hit with SET),
#: ``wtrace`` = the OCC / SET shadow strand kernel.
SHADOW_VARIANTS: list[Variant] = [
    Variant("wtrace_trace", _trace_shadow),
    Variant("wtrace", _strand_shadow),
]


def measure_wtrace(frame: Frame, repeat: int = 3, opts=Optimizations.parse("thesis"), threads: int = 1) -> dict:
    """Every variant of :data:`PRIMARY_VARIANTS` / :data:`SHADOW_VARIANTS` on the frame, with ``opts``."""
    opts = Optimizations.parse(opts)
    bvh = scene_bvh(frame.scene)
    strands.warm_up(bvh)
    n, m = frame.primary_rays, frame.shadow_rays
    wt_blocked = None
    out: dict = {}
    for v in PRIMARY_VARIANTS:
        secs, (tri, steps) = median_seconds(lambda: v.fn(frame, bvh, opts, threads), repeat)
        out[f"{v.name}_primary_mrays"] = mrays(n, secs)
        out[f"{v.name}_primary_steps"] = float(np.mean(steps)) if n else 0.0
        out[f"{v.name}_primary_agree"] = float(np.mean(np.asarray(tri) == frame.triangle)) if n else 1.0
    for v in SHADOW_VARIANTS:
        secs, (blocked, steps, occ_hits) = median_seconds(lambda: v.fn(frame, bvh, opts, threads), repeat)
        if wt_blocked is None:
            wt_blocked = tracing.trace(bvh, frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax,
                                       any_hit=True).hit
        out[f"{v.name}_shadow_mrays"] = mrays(m, secs)
        out[f"{v.name}_shadow_steps"] = float(np.mean(steps)) if m else 0.0
        out[f"{v.name}_shadow_occ_hit_rate"] = occ_hits / m if m else 0.0
        out[f"{v.name}_shadow_agree"] = float(np.mean(np.asarray(blocked) == wt_blocked)) if m else 1.0
    return out


def frame_columns() -> list[str]:
    """Every column :func:`measure_wtrace` and :func:`measure_peers` fill, in order."""
    cols = []
    for v in PRIMARY_VARIANTS:
        cols += [f"{v.name}_primary_{c}" for c in ("mrays", "steps", "agree")]
    for v in SHADOW_VARIANTS:
        cols += [f"{v.name}_shadow_{c}" for c in ("mrays", "steps", "occ_hit_rate", "agree")]
    for p in PEER_NAMES:
        cols += [f"{p}_primary_mrays", f"{p}_primary_agree", f"{p}_primary_hit_agree",
                 f"{p}_shadow_mrays", f"{p}_shadow_agree"]
    cols += ["shadow_blocked_fraction", "peer_primary_rays", "peer_shadow_rays",
             "wtrace_build_s", "wtrace_build2_s", "warp_mesh_build_s", "embree_build_s"]
    return cols
