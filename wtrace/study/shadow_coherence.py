"""``shadow_coherence_map``: which shadow rays have the same answer as the shadow ray before them.

For one light, the pixels whose primary ray finds a lit surface send a
shadow ray toward it (the renderer's rule, :func:`wtrace.tracing.shadows.shadow_rays`).
In tracing order, a shadow ray is *coherent* when its answer equals the
previous shadow ray's: blocked by the same occluder triangle, or both
unblocked.  Pixels that send no shadow ray are left out of the sequence.
The occluder is the closest blocker (found without SET), so "same occluder"
depends on the rays alone, never on the switches.

Beside the coherence it records how much of it the occluder cache (OCC)
captures: the shadow strand kernel runs with the given switches, occluder
cache granularity and shadow-ray order, and every blocked ray that OCC did
not answer is put down to the cache being empty (the ray before was
unblocked, or the strand had just begun) or to the occluder having changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from .frame import Frame
from ..base.counters import TraversalSteps
from ..base.optimizations import Optimizations, OptimizationsLike
from ..base.parallel import check_strand, resolve_threads
from ..base.progress import bar, check_progress
from ..tracing.shadows import (check_light, check_occ_cache, check_occ_keep, check_shadow_order, shadow_rays,
                              trace_shadow_strands)
from ..tracing.closest import trace

__all__ = ["OCC_CODES", "ShadowCoherenceResult", "shadow_coherence_map"]

#: Per-pixel codes of :attr:`ShadowCoherenceResult.occ`.
OCC_CODES = {
    "no shadow ray": -1,
    "unblocked": 0,
    "answered by OCC": 1,
    "missed: previous ray unblocked": 2,
    "missed: occluder changed": 3,
}
NO_RAY, UNBLOCKED, OCC_HIT, MISS_AFTER_UNBLOCKED, MISS_CHANGED = OCC_CODES.values()


@dataclass(repr=False)
class ShadowCoherenceResult(TraversalSteps):
    """Shadow-ray coherence toward one light of one image in one traversal order.

    Attributes
    ----------
    scene, order : names of the scene and pixel traversal order.
    light : index of the light in ``scene.lights``.
    width, height : image size.
    strand : shadow rays per strand (along the shadow-ray sequence, which
        skips pixels that send none); coherence and the occluder cache
        restart at each strand's first ray.
    optimizations, occ_cache, shadow_order : how the strand kernel traced them.
    sends : (H, W) bool, the pixel sends a shadow ray to the light.
    same : (H, W) bool, its shadow ray has the previous one's answer (same
        occluder, or both unblocked); False where ``sends`` is False and at
        each strand's first ray.
    occluder : (H, W) int32 closest blocking triangle, -1 when unblocked or
        when no ray is sent.
    blocked : (H, W) bool.
    occ : (H, W) int8, one of :data:`OCC_CODES` per pixel, in the strand
        kernel's tracing order (``shadow_order``).
    nodes, leaves, tests : (H, W) int32 the strand kernel's counters (0
        where no ray is sent).
    order_xy : (N, 2) int32 (x, y) of the pixel order.
    sequence : (R,) int64 row-major pixel of each shadow ray, in pixel
        order (the sequence ``same`` is taken along).
    trace_order : (R,) int64 the strand kernel's tracing order, as indices
        into ``sequence`` (the identity for ``shadow_order="pixel"``).
    seconds : wall time of the strand kernel's trace (the light-space sort
        included).
    occ_keep : the blocker the occluder cache kept after a traversal
        ("first", "closest" or "light"; see :func:`wtrace.shadows.trace_shadow_strands`).
    """

    scene: str
    order: str
    light: int
    width: int
    height: int
    strand: int
    optimizations: str
    occ_cache: str
    shadow_order: str
    sends: np.ndarray
    same: np.ndarray
    occluder: np.ndarray
    blocked: np.ndarray
    occ: np.ndarray
    nodes: np.ndarray
    leaves: np.ndarray
    tests: np.ndarray
    order_xy: np.ndarray
    sequence: np.ndarray
    trace_order: np.ndarray
    seconds: float
    occ_keep: str = "first"

    def __repr__(self) -> str:
        return (f"ShadowCoherenceResult({self.scene!r}, {self.width}x{self.height}, order={self.order!r}, "
                f"light={self.light}, rays={self.rays}, count={self.count}, fraction={self.fraction:.3f}, "
                f"occ_hit_rate={self.occ_hit_rate:.3f})")

    @property
    def pixels(self) -> int:
        return self.width * self.height

    @property
    def rays(self) -> int:
        """Shadow rays sent (pixels with ``sends``)."""
        return int(self.sends.sum())

    @property
    def count(self) -> int:
        """Shadow rays with the previous shadow ray's answer."""
        return int(self.same.sum())

    @property
    def fraction(self) -> float:
        """``count`` / ``rays`` (0 when no ray is sent)."""
        return self.count / self.rays if self.rays else 0.0

    @property
    def blocked_count(self) -> int:
        return int(self.blocked.sum())

    @property
    def blocked_fraction(self) -> float:
        """Blocked rays / rays: the most the occluder cache could answer."""
        return self.blocked_count / self.rays if self.rays else 0.0

    @property
    def same_occluder_count(self) -> int:
        """Coherent rays that are blocked (by the previous ray's occluder)."""
        return int((self.same & self.blocked).sum())

    @property
    def occ_hits(self) -> int:
        return int((self.occ == OCC_HIT).sum())

    @property
    def occ_hit_rate(self) -> float:
        """Rays answered by OCC / rays."""
        return self.occ_hits / self.rays if self.rays else 0.0

    @property
    def miss_after_unblocked(self) -> int:
        """Blocked rays OCC could not answer because the ray before was unblocked (or a strand began)."""
        return int((self.occ == MISS_AFTER_UNBLOCKED).sum())

    @property
    def miss_changed(self) -> int:
        """Blocked rays whose cached occluder did not block them."""
        return int((self.occ == MISS_CHANGED).sum())


    @property
    def steps_per_ray(self) -> float:
        return float(self.steps.sum()) / self.rays if self.rays else 0.0

    def summary(self) -> dict:
        """The headline numbers as one flat dict (a table row)."""
        return {
            "scene": self.scene, "order": self.order, "light": self.light, "size": f"{self.width}x{self.height}",
            "occ_cache": self.occ_cache, "shadow_order": self.shadow_order, "rays": self.rays,
            "blocked_fraction": self.blocked_fraction, "coherence": self.fraction,
            "occ_hit_rate": self.occ_hit_rate, "miss_after_unblocked": self.miss_after_unblocked,
            "miss_changed": self.miss_changed, "steps_per_ray": self.steps_per_ray, "seconds": self.seconds,
        }


def occ_outcomes(blocked: np.ndarray, cached: np.ndarray, strand: int) -> np.ndarray:
    """(R,) int8 :data:`OCC_CODES` of shadow rays given in tracing order.

    The cache is empty at a strand's first ray and after an unblocked ray
    (the kernel keeps the blocker found, -1 when none); a blocked ray not
    answered by OCC is a miss of the one kind or the other.
    """
    r = len(blocked)
    empty = np.ones(r, bool)
    if r:
        empty[1:] = ~blocked[:-1]
        empty[np.arange(0, r, strand)] = True
    code = np.full(r, UNBLOCKED, np.int8)
    code[blocked & cached] = OCC_HIT
    code[blocked & ~cached & empty] = MISS_AFTER_UNBLOCKED
    code[blocked & ~cached & ~empty] = MISS_CHANGED
    return code


def same_answer(occluder: np.ndarray, strand: int) -> np.ndarray:
    """(R,) bool: the shadow ray's occluder (-1: unblocked) equals the previous one's in its strand."""
    same = np.zeros(len(occluder), bool)
    same[1:] = occluder[1:] == occluder[:-1]
    same[:: max(strand, 1)] = False
    return same


def shadow_coherence_map(scene, width: int = 256, height: int = 256, order: str = "hilbert", light: int = 0, *,
                         strand: int | None = None, optimizations: OptimizationsLike = "thesis", camera=None,
                         threads: int | None = 1, occ_cache: str = "triangle", shadow_order: str = "pixel",
                         tile: int = 8, device: str = "cpu", occ_keep: str = "first",
                         progress: bool | None = None) -> ShadowCoherenceResult:
    """Trace the shadow rays of a scene's primary hits toward one light and mark the coherent ones.

    Parameters
    ----------
    scene : Scene or str
        A loaded scene or anything :func:`wtrace.load_scene` accepts.
    width, height : int
        Image size, 1..16384.
    order : str
        Pixel traversal order (:data:`wtrace.ORDERS`): the order shadow
        rays are compared in (and traced in, with ``shadow_order="pixel"``).
    light : int
        Index into ``scene.lights``.
    strand : int, optional
        Shadow rays per strand; default all of them (one strand: exactly the
        sequential comparison).
    optimizations : str or Optimizations
        Switches of the strand kernel (``occ``, ``set``, ``pet`` apply);
        they change its counters and OCC outcomes, never the answers or
        the coherence.
    camera : Camera, optional
        Overrides the scene's camera.
    threads : int or None
        CPU threads to share the strands (None: all cores).
    occ_cache : {"triangle", "leaf"}
        The occluder cache re-tests the last occluder, or its whole leaf.
    shadow_order : {"pixel", "light"}
        Trace the shadow rays in pixel order, or sorted by a Hilbert key of
        their direction from the light (octahedral map).  Coherence is
        always taken in pixel order; OCC outcomes in the tracing order.
    tile : int
        Tile side of the ``tiled`` order.
    device : str
        Warp device (default "cpu"); the kernels run unchanged on "cuda" where one exists.
    occ_keep : {"first", "closest", "light"}
        The blocker the occluder cache keeps after a traversal: the one it
        found (with ``set`` the first, the thesis's design), the one
        closest to the ray's origin, or the one closest to the light.  It
        changes the OCC outcomes (``occ_hit_rate``) and counters only.
    progress : bool or None
        A bar over the steps (shadow rays, blockers and strands) on stderr
        (:mod:`wtrace.base.progress`); None (auto): on a terminal, after a few seconds.

    Returns
    -------
    ShadowCoherenceResult

    Raises
    ------
    ValueError
        A light index out of range, an unknown ``occ_cache``,
        ``shadow_order``, order or switch, a bad size, strand or thread count.
    """
    opts = Optimizations.parse(optimizations)
    check_occ_cache(occ_cache)
    check_shadow_order(shadow_order)
    check_occ_keep(occ_keep)
    frame = Frame.of(scene, width, height, order, camera=camera, tile=tile)
    light = check_light(frame.scene, light)
    threads = resolve_threads(threads)
    if strand is not None:
        check_strand(strand, 1 << 62)
    check_progress(progress)
    bvh = frame.bvh
    with bar(2, f"shadow coherence {frame.width}x{frame.height}", progress, unit="step") as steps:
        sends, seq, rays = _shadow_rays_in_pixel_order(frame, bvh, light, device)
        steps.update()
        strand = check_strand(max(len(seq), 1) if strand is None else strand, max(len(seq), 1))
        closest, s, code = _trace_both_ways(bvh, rays, strand, opts, threads=threads, occ_cache=occ_cache,
                                            shadow_order=shadow_order, occ_keep=occ_keep, device=device)
        steps.update()
    return _result(frame, sends, seq, closest, code, s, order=order, light=light, strand=strand,
                   optimizations=str(opts), occ_cache=occ_cache, shadow_order=shadow_order, occ_keep=occ_keep)


def _shadow_rays_in_pixel_order(frame: Frame, bvh, light: int, device: str):
    """The shadow rays of the frame's primary hits toward ``light``, in pixel order.

    Returns (sends (H, W) bool, sequence (R,) int64 row-major pixel of each ray, (origins, directions, tmax)).
    """
    hits = trace(bvh, frame.origins, frame.directions, device=device)
    org, sdir, tmax = shadow_rays(frame.scene, frame.directions, hits, light, device=device)
    sends_flat = ~np.isnan(org[:, 0])
    seq = frame.flat[sends_flat[frame.flat]].astype(np.int64)  # row-major pixel of each shadow ray, pixel order
    return sends_flat.reshape(frame.height, frame.width), seq, (org[seq], sdir[seq], tmax[seq])


def _trace_both_ways(bvh, rays: tuple, strand: int, opts: Optimizations, **settings):
    """The rays' closest blockers (the answers, whatever the switches) and the strand kernel's run of them.

    ``settings``: the kernel's threads, occ_cache, shadow_order, occ_keep and device.  Returns (closest
    (R,) int32, the kernel's :class:`~wtrace.tracing.shadows.Shadows`, OCC codes (R,) int8, rays in pixel order).
    """
    r = len(rays[0])
    closest = trace(bvh, *rays, device=settings["device"]).triangle if r else np.zeros(0, np.int32)
    s = trace_shadow_strands(bvh, *rays, optimizations=opts, strand=strand, **settings)
    if not np.array_equal(s.blocked, closest >= 0):  # pragma: no cover - the kernels' contract
        raise RuntimeError("the shadow strand kernel and the closest-hit trace disagree on a blocked ray")
    code = np.empty(r, np.int8)
    code[s.order] = occ_outcomes(s.blocked[s.order], s.cached[s.order], strand)
    return closest, s, code


def _result(frame: Frame, sends, seq, closest, code, s, **run) -> ShadowCoherenceResult:
    """The per-ray answers (rays in pixel order, ``seq`` their pixels) as images, with the run's settings."""

    def image(values: np.ndarray, fill) -> np.ndarray:
        out = np.full(frame.pixels, fill, values.dtype)
        out[seq] = values
        return out.reshape(frame.height, frame.width)

    return ShadowCoherenceResult(
        scene=frame.scene.name, width=frame.width, height=frame.height, **run,
        sends=sends, same=image(same_answer(closest, run["strand"]), False),
        occluder=image(closest.astype(np.int32), -1), blocked=image(closest >= 0, False),
        occ=image(code, np.int8(NO_RAY)), nodes=image(s.nodes, 0), leaves=image(s.leaves, 0),
        tests=image(s.tests, 0), order_xy=frame.order_xy, sequence=seq, trace_order=cast(np.ndarray, s.order),  # strands always set it
        seconds=s.seconds,
    )
