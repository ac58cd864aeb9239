"""Shadow rays: the one rule that makes them (shared with the renderer), and strands of them with OCC / SET.

:func:`shadow_rays` runs the renderer's own ``shadow_ray`` function on given
primary hits, so the rays that peers and benchmarks trace are exactly the
ones a render sends.  :func:`trace_shadow_strands` traces such a batch in
order with the occluder cache carried along each strand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .bvh import Bvh
from .device import bvh_arrays, scene_bvh, slot_of_triangle, switches
from .kernels import render as rk
from .kernels.shadows import shadow_strand_kernel
from .optimizations import Optimizations, OptimizationsLike
from .parallel import check_strand, launch_strands, resolve_threads
from .tracing import Hits, _rescale_tiny, as_numbers, as_rays, check_bvh, check_device

__all__ = ["ShadowStrands", "shadow_rays", "trace_shadow_strands"]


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
        Distance to the light shortened by 1e-4 of itself.
    """
    from .renderer import scene_structs, shading_struct

    if isinstance(light, bool) or not isinstance(light, (int, np.integer)) or not 0 <= light < len(scene.lights):
        raise ValueError(f"light must be an index in 0..{len(scene.lights) - 1}, got {light!r}")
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
class ShadowStrands:
    """Answers and work of :func:`trace_shadow_strands`, per ray in the order given.

    Attributes
    ----------
    blocked : (N,) bool
    triangle : (N,) int32, the blocker found (-1 when free).
    cached : (N,) bool, answered by the occluder cache.
    nodes, leaves, tests : (N,) int32 traversal counters.
    """

    blocked: np.ndarray
    triangle: np.ndarray
    cached: np.ndarray
    nodes: np.ndarray
    leaves: np.ndarray
    tests: np.ndarray

    @property
    def steps(self) -> np.ndarray:
        return self.nodes + self.leaves + self.tests

    def __repr__(self) -> str:
        return f"ShadowStrands(rays={len(self.blocked)}, blocked={int(self.blocked.sum())}, cached={int(self.cached.sum())})"


def trace_shadow_strands(bvh: Bvh, origins: np.ndarray, directions: np.ndarray, tmax: np.ndarray, *,
                         optimizations: OptimizationsLike = "thesis", strand: int | None = None,
                         threads: int | None = 1, device: str = "cpu") -> ShadowStrands:
    """Shadow rays in the order given, ``strand`` consecutive rays per Warp thread.

    ``occ`` re-tests each strand's last occluder first, ``set`` stops a ray
    at its first blocker (else the closest blocker is found), ``pet`` culls
    boxes beyond the current hit.  ``strand`` defaults to the whole batch
    over ``threads``; answers never depend on any of these.
    """
    check_bvh(bvh)
    check_device(device)
    opts = Optimizations.parse(optimizations)
    threads = resolve_threads(threads)
    o, d = as_rays(origins, directions)
    t = np.ascontiguousarray(as_numbers(tmax, "tmax"), np.float32)
    n = len(o)
    if t.shape != (n,):
        raise ValueError(f"origins, directions (N, 3) and tmax (N,) must agree, got {o.shape}, {d.shape}, {t.shape}")
    d, scale = _rescale_tiny(d)  # as trace(): tiny directions traced along the same line, scaled by 2**k
    if scale is not None:
        t = (t.astype(np.float64) / scale).astype(np.float32)
    blocked = wp.zeros(n, dtype=wp.int32, device=device)
    counters = wp.zeros(n, dtype=wp.vec4i, device=device)
    if n:
        strand = check_strand(-(-n // threads) if strand is None else strand, n)
        inputs = [bvh_arrays(bvh, device), wp.array(o, dtype=wp.vec3, device=device),
                  wp.array(d, dtype=wp.vec3, device=device), wp.array(t, dtype=float, device=device),
                  switches(opts), strand]
        launch_strands(shadow_strand_kernel, -(-n // strand), inputs, [blocked, counters], threads, device)
    slot = blocked.numpy()
    c = counters.numpy().reshape(-1, 4)
    tri = np.where(slot >= 0, bvh.prim_idx[np.maximum(slot, 0)] if len(bvh.prim_idx) else -1, -1).astype(np.int32)
    return ShadowStrands(blocked=slot >= 0, triangle=tri, cached=c[:, 3] != 0,
                         nodes=np.ascontiguousarray(c[:, 0]), leaves=np.ascontiguousarray(c[:, 1]),
                         tests=np.ascontiguousarray(c[:, 2]))
