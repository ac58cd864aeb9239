"""One frame's rays and the peer measurements on them.

A :class:`PeerFrame` holds a scene's camera rays permuted into a traversal
order (:class:`wtrace.study.frame.Frame`), their closest hits (wtrace), and the
shadow rays a render sends from the hit points toward the scene's first
light (:func:`wtrace.tracing.shadows.shadow_rays`, the renderer's own rule).  Every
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

from ..tracing import closest as tracing
from ..accel.device import scene_bvh
from ..base.optimizations import Optimizations
from ..study.frame import Frame
from ..tracing.packets import TILE_SIZES, shadows_of, trace_camera
from ..tracing.shadows import shadow_rays
from . import strands
from .peers import time_build
from .rows import median_seconds, mrays

__all__ = ["PeerFrame", "PRIMARY_VARIANTS", "SHADOW_VARIANTS", "Variant", "frame_columns", "make_frame",
           "measure_peers", "measure_wtrace", "shadow_rays"]


@dataclass
class PeerFrame:
    """The ordered primary rays of one image (a :class:`wtrace.study.frame.Frame`), their wtrace hits, and the
    shadow rays a render sends from those hits toward the first light (:func:`wtrace.tracing.shadows.shadow_rays`)."""

    scene: object
    width: int
    height: int
    order: str
    origins: np.ndarray  # (N, 3) primary rays in traversal order
    directions: np.ndarray
    triangle: np.ndarray  # (N,) wtrace closest hit id, -1 on a miss
    t: np.ndarray
    shadow_origins: np.ndarray  # (M, 3): the primary hits that send one, same order
    shadow_directions: np.ndarray
    shadow_tmax: np.ndarray
    flat: np.ndarray  # (N,) row-major pixel of each position in the order
    shadow_pixel: np.ndarray  # (M,) row-major pixel of each shadow ray

    @property
    def primary_rays(self) -> int:
        return len(self.origins)

    @property
    def shadow_rays(self) -> int:
        return len(self.shadow_origins)


def make_frame(scene, width: int, height: int, order: str = "hilbert") -> PeerFrame:
    """The frame of ``scene`` (a ``Scene``) at ``width`` x ``height`` in ``order``."""
    frame = Frame.of(scene, width, height, order)
    o, d = frame.ordered_origins, frame.ordered_directions
    hits = tracing.trace(frame.bvh, o, d)
    so, sd, st = shadow_rays(frame.scene, d, hits, 0) if frame.scene.lights else (o[:0], d[:0], hits.t[:0])
    sent = ~np.isnan(so).any(axis=1)
    return PeerFrame(frame.scene, width, height, order, o, d, hits.triangle, hits.t,
                     np.ascontiguousarray(so[sent]), np.ascontiguousarray(sd[sent]), np.ascontiguousarray(st[sent]),
                     frame.flat, frame.flat[sent])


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


def measure_peers(frame: PeerFrame, repeat: int = 3) -> dict:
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
    h = tracing.trace(bvh, frame.origins, frame.directions, optimizations=opts.replace(wide=False))
    return h.triangle, h.steps


def _trace_shadow(frame, bvh, opts, threads):
    h = tracing.trace(bvh, frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax,
                      any_hit=opts.set, optimizations=opts.replace(wide=False))
    return h.hit, h.steps, 0


def _strand_primary(frame, bvh, opts, threads):
    return strands.primary(bvh, frame.origins, frame.directions, opts, threads)


def _strand_shadow(frame, bvh, opts, threads):
    return strands.shadow(bvh, frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax, opts, threads)


def _wide_primary(frame, bvh, opts, threads):
    h = tracing.trace(bvh, frame.origins, frame.directions, optimizations="pet,wide")
    return h.triangle, h.steps


def _wide_shadow(frame, bvh, opts, threads):
    h = tracing.trace(bvh, frame.shadow_origins, frame.shadow_directions, frame.shadow_tmax,
                      any_hit=True, optimizations="pet,wide")
    return h.hit, h.steps, 0


def _packet_primary(tile: int):
    def fn(frame, bvh, opts, threads):
        h = trace_camera(bvh, frame.scene.camera, frame.width, frame.height, tile=tile, threads=threads)
        return h.triangle[frame.flat], h.steps[frame.flat]
    return fn


def _shadow_image(frame) -> tuple:
    """The frame's shadow rays laid out as an image (NaN where a pixel sends none), as packets take them."""
    n = frame.width * frame.height
    o = np.full((n, 3), np.nan, np.float32)
    d = np.full((n, 3), np.nan, np.float32)
    t = np.zeros(n, np.float32)
    o[frame.shadow_pixel] = frame.shadow_origins
    d[frame.shadow_pixel] = frame.shadow_directions
    t[frame.shadow_pixel] = frame.shadow_tmax
    return o, d, t


def _packet_shadow(tile: int):
    def fn(frame, bvh, opts, threads):
        o, d, t = _shadow_image(frame)
        light = np.asarray(frame.scene.lights[0].position, np.float32)
        s = shadows_of(bvh, o, d, t, light, frame.width, frame.height, tile, True, threads)
        px = frame.shadow_pixel
        return s.blocked[px], s.steps[px], int(s.cached[px].sum())
    return fn


#: wtrace on a frame's primary rays: ``wtrace_trace`` = plain ``trace()`` (PET as the row says),
#: ``wtrace`` = the coherence strand kernel with the row's PET / seed, ``wtrace_wide`` =
#: ``trace()`` on the 8-wide BVH, ``wtrace_packetN`` = ``trace_camera`` with N x N tiles.
PRIMARY_VARIANTS: list[Variant] = [
    Variant("wtrace_trace", _trace_primary),
    Variant("wtrace", _strand_primary),
    Variant("wtrace_wide", _wide_primary),
    *(Variant(f"wtrace_packet{t}", _packet_primary(t)) for t in TILE_SIZES),
]
#: wtrace on a frame's shadow rays: ``wtrace_trace`` = ``trace()`` (any-hit with SET),
#: ``wtrace`` = the OCC / SET shadow strand kernel, ``wtrace_wide`` = any-hit ``trace()`` on
#: the 8-wide BVH, ``wtrace_packetN`` = shadow packets with the tile occluder cache.
SHADOW_VARIANTS: list[Variant] = [
    Variant("wtrace_trace", _trace_shadow),
    Variant("wtrace", _strand_shadow),
    Variant("wtrace_wide", _wide_shadow),
    *(Variant(f"wtrace_packet{t}", _packet_shadow(t)) for t in TILE_SIZES),
]


def measure_wtrace(frame: PeerFrame, repeat: int = 3, opts=Optimizations.parse("thesis"), threads: int = 1) -> dict:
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
             "wtrace_build_s", "wtrace_build2_s", "warp_mesh_build_s", "embree_build_s", "embree_native_build_s"]
    return cols
