"""The renderer's wavefront pass (the ``sort`` switch): secondary rays as a batch per bounce, optionally sorted.

The render kernel's wavefront variant shades the primary hits and leaves
their bounce rays, two slots per pixel.  Here each bounce is packed into a
batch (a prefix sum over the live slots), optionally ordered by a sort key
(``kernels/secondary.py``'s keys, a stable radix sort), traced and shaded
in strands of that order, and its own bounce rays packed into the next
batch.  Last, every pixel sums its ray tree's terms in the depth-first
order of the render kernel, so the image is the same bit for bit.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..base.memory import WAVEFRONT_BYTES_PER_RAY, WAVEFRONT_BYTES_PER_SLOT, check_bytes
from ..base.optimizations import SORT_KEYS
from ..base.parallel import launch_strands
from ..kernels import render as rk
from ..kernels import secondary as sk
from ..kernels import wavefront as wk

__all__ = ["children", "no_children", "secondary_passes", "sort_order"]

_MODES = {"morton": sk.SORT_MORTON, "direction": sk.SORT_DIRECTION, "parent": sk.SORT_PARENT}


def children(parents: int, device: str) -> rk.Children:
    """Two bounce-ray slots for each of ``parents`` rays, none live yet."""
    check_bytes(f"render's wavefront pass (sort), {2 * parents:,} bounce-ray slots",
                2 * parents * WAVEFRONT_BYTES_PER_SLOT, f"{WAVEFRONT_BYTES_PER_SLOT} B per slot")
    kids = rk.Children()
    kids.org, kids.dir, kids.w = (wp.empty(2 * parents, dtype=wp.vec3, device=device) for _ in range(3))
    kids.parent = wp.empty(2 * parents, dtype=wp.int32, device=device)
    kids.live = wp.zeros(2 * parents, dtype=wp.int32, device=device)
    return kids


def no_children(device: str) -> rk.Children:
    """The empty slots the depth-first render kernel takes (and never writes)."""
    return children(0, device)


def _batch(rays: int, device: str) -> wk.Batch:
    b = wk.Batch()
    b.org, b.dir, b.w = (wp.empty(rays, dtype=wp.vec3, device=device) for _ in range(3))
    return b


def _ray_out(rays: int, device: str) -> wk.RayOut:
    r = wk.RayOut()
    r.color = wp.empty(rays, dtype=wp.vec3, device=device)
    r.adds = wp.empty(rays, dtype=wp.int32, device=device)
    r.work = wp.empty(rays, dtype=wp.vec4i, device=device)
    r.shadow = wp.empty(rays, dtype=wp.vec4i, device=device)
    r.occ = wp.empty(rays, dtype=wp.int32, device=device)
    r.prim = wp.empty(rays, dtype=wp.int32, device=device)
    r.t = wp.empty(rays, dtype=float, device=device)
    return r


def _pack(kids: rk.Children, parents: int, base: int, links: wp.array, device: str):
    """The live slots of ``kids`` as the next batch (slot order), linking each parent to them; (batch, parent, rays)."""
    index = wp.empty(2 * parents, dtype=wp.int32, device=device)
    if parents:
        wp.utils.array_scan(kids.live, index, inclusive=False)
    rays = int(index.numpy()[-1] + kids.live.numpy()[-1]) if parents else 0
    batch = _batch(rays, device)
    parent = wp.empty(rays, dtype=wp.int32, device=device)
    wp.launch(wk.compact_kernel, dim=parents, inputs=[kids, index, base], outputs=[batch, parent, links], device=device)
    return batch, parent, rays


def sort_order(batch: wk.Batch, parent: wp.array, rays: int, key: str | None, bounds, device: str) -> wp.array:
    """(R,) int32 order to trace the batch in: pixel order without ``key``, else a stable radix sort by the key."""
    if key is None:
        return wp.array(np.arange(rays, dtype=np.int32), dtype=wp.int32, device=device)
    if key not in _MODES:
        raise ValueError(f"unknown sort key {key!r}; valid: {', '.join(SORT_KEYS)}")
    lo = np.asarray(bounds[0], np.float64)
    inv = 1.0 / np.maximum(np.asarray(bounds[1], np.float64) - lo, 1e-30)
    keys = wp.empty(2 * rays, dtype=wp.int64, device=device)
    values = wp.empty(2 * rays, dtype=wp.int32, device=device)
    wp.launch(sk.sort_keys_kernel, dim=rays, inputs=[batch.org, batch.dir, parent, wp.vec3(*lo), wp.vec3(*inv),
                                                     int(_MODES[key])], outputs=[keys, values], device=device)
    if rays:
        wp.utils.radix_sort_pairs(keys, values, rays)
    return values[:rays]


def _concat(parts: list, device: str) -> wp.array:
    """One array of the (non-empty list of) parts end to end."""
    out = wp.empty(sum(p.shape[0] for p in parts), dtype=parts[0].dtype, device=device)
    at = 0
    for p in parts:
        if p.shape[0]:
            wp.copy(out, p, dest_offset=at, src_offset=0, count=p.shape[0])
        at += p.shape[0]
    return out


def _gather(roots: wp.array, rounds: list, out: rk.PixelOut, device: str) -> None:
    """Each pixel's terms summed over its ray tree, depth first (``kernels/wavefront.gather_kernel``)."""
    rays, links = _ray_out(0, device), wp.empty(0, dtype=wp.vec2i, device=device)
    if rounds:
        for name in ("color", "adds", "work", "shadow", "occ", "prim", "t"):  # the RayOut fields
            setattr(rays, name, _concat([getattr(r, name) for r, _ in rounds], device))
        links = _concat([l for _, l in rounds], device)
    wp.launch(wk.gather_kernel, dim=roots.shape[0], inputs=[roots, links, rays], outputs=[out], device=device)


def secondary_passes(common: list, shading, kids: rk.Children, out: rk.PixelOut, *, max_depth: int,
                     sort_key: str | None, bounds, occ_cache: str, strands: int, min_strand: int, threads: int,
                     device: str, keep_rays: bool = False) -> dict:
    """Trace every bounce as a batch from the primary kernel's ``kids``, then complete ``out`` per pixel.

    ``common`` are the bounce kernel's first inputs (bvh, wide, mats,
    lights, switches, leaf ranges).  Each batch runs in strands of
    ``max(min_strand, R / strands)`` rays, whatever the thread count.
    Returns the pass's record: rays per bounce, sort and trace seconds;
    with ``keep_rays`` (for tests) also each bounce's rays (pixel order),
    hit triangles and distances and the order they were traced in.
    """
    kernel = wk.bounce_kernel(occ_cache)
    wp.load_module(kernel.module, device=device)
    n = out.image.shape[0]
    roots = wp.empty(n, dtype=wp.vec2i, device=device)
    parents, links, base, rounds = n, roots, 0, []
    counts: list[int] = []
    kept: list[dict] = []
    sort_seconds = trace_seconds = 0.0
    for depth in range(1, max_depth + 2):
        batch, parent, rays = _pack(kids, parents, base, links, device)
        if rays == 0 or depth > max_depth:
            break
        check_bytes(f"render's bounce-{depth} batch (sort) of {rays:,} rays", rays * WAVEFRONT_BYTES_PER_RAY,
                    f"{WAVEFRONT_BYTES_PER_RAY} B per ray")
        start = time.perf_counter()
        batch.order = sort_order(batch, parent, rays, sort_key, bounds, device)
        sort_seconds += time.perf_counter() - start
        ray_out, kids, links = _ray_out(rays, device), children(rays, device), wp.empty(rays, dtype=wp.vec2i,
                                                                                          device=device)
        strand = max(min_strand, -(-rays // strands))
        start = time.perf_counter()
        launch_strands(kernel, -(-rays // strand), common + [shading, batch, depth, ray_out, kids, strand], [],
                       threads, device)
        trace_seconds += time.perf_counter() - start
        rounds.append((ray_out, links))
        counts.append(rays)
        if keep_rays:
            kept.append({"org": batch.org.numpy(), "dir": batch.dir.numpy(), "triangle": ray_out.prim.numpy(),
                         "t": ray_out.t.numpy(), "order": batch.order.numpy()})
        parents, base = rays, base + rays
    _gather(roots, rounds, out, device)
    record: dict = {"rays": counts, "sort_seconds": sort_seconds, "trace_seconds": trace_seconds}
    if keep_rays:
        record["batches"] = kept
    return record
