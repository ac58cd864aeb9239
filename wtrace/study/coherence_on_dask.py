"""``coherence_map`` on Dask: a frame's pixel order cut into tiles, each traced on a worker, equal bit for bit.

A tile is a run of consecutive positions of the traversal order.  Its first
ray's answers depend on the ray before it (the previous triangle seeds the
traversal and decides ``same``), which lies in the previous tile: the tile's
task first traces that one ray alone, unseeded (no switch changes a closest
hit), and starts from it, as a streamed frame's chunk starts from the chunk
before (:func:`~.coherence.stream_strands`).  So every pixel, counters
included, equals the single-process map.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..accel.device import bvh_arrays, scene_bvh, wrap
from ..base import cluster
from ..base.held import arrived
from ..base.optimizations import Optimizations, OptimizationsLike
from ..base.parallel import check_strand, launch_strands
from ..geometry.orders import check_image_size
from ..kernels.coherence import coherence_chunk_kernel
from .coherence import CoherenceResult, check_chunk
from .frame import view

__all__ = ["coherence_map", "trace_tile"]

#: What one pixel's answers are, as one record of a tile.
PIXEL_RECORD = np.dtype([("triangle", np.int32), ("same", bool), ("nodes", np.int32), ("leaves", np.int32),
                         ("tests", np.int32), ("t", np.float32)])
_TYPES = [wp.int32, wp.uint8, wp.int32, wp.int32, wp.int32, float]


def trace_tile(bvh, camera, xy: np.ndarray, start: int, width: int, height: int, strand: int, pet: bool,
               seed: bool) -> np.ndarray:
    """The records of order positions ``start .. start + len(xy) - 2``; ``xy[0]`` is the position before (or a copy).

    ``xy`` holds the tile's (x, y) with the previous position's in front
    (``start`` 0: the first pixel twice, and no carry is used).
    """
    bvh = arrived(bvh)
    arrays = bvh_arrays(bvh)
    origins, dirs = camera.rays_at(xy[:, 0], xy[:, 1], width, height)
    o, d = wrap(origins, wp.vec3, "cpu"), wrap(dirs, wp.vec3, "cpu")
    carry = wp.full(2, -1, dtype=wp.int32, device="cpu")
    if start > 0 and start % strand:  # the ray before is in this tile's first strand: trace it, unseeded, first
        scratch = [wp.zeros(1, dtype=t, device="cpu") for t in _TYPES]
        wp.launch(coherence_chunk_kernel, dim=1, inputs=[arrays, o[0:1], d[0:1], strand, int(pet), int(seed),
                                                         start - 1, carry, wp.zeros(1, dtype=wp.int32), 0, 1],
                  outputs=scratch + [carry], device="cpu")
    n = len(xy) - 1
    out = np.zeros(n, PIXEL_RECORD)
    host = [np.empty(n, dt) for dt in (np.int32, np.uint8, np.int32, np.int32, np.int32, np.float32)]
    outs = [wrap(h, t, "cpu") for h, t in zip(host, _TYPES)]
    strands = (start + n - 1) // strand - start // strand + 1
    inputs = [arrays, o[1:], d[1:], strand, int(pet), int(seed), start, carry,
              wrap(np.arange(n, dtype=np.int32), wp.int32, "cpu")]
    launch_strands(coherence_chunk_kernel, strands, inputs, outs + [wp.full(2, -1, dtype=wp.int32)], 1, "cpu")
    for name, h in zip(PIXEL_RECORD.names or (), host):
        out[name] = h
    out["t"][out["triangle"] < 0] = np.inf
    return out


def coherence_map(scene, width: int = 256, height: int = 256, order: str = "hilbert", strand: int | None = None,
                  *, camera=None, optimizations: OptimizationsLike = "pet,seed", tile: int = 8,
                  tile_rays: int = 1 << 20, client=None, progress: bool | None = None) -> CoherenceResult:
    """:func:`wtrace.coherence_map` with the order cut into tiles of ``tile_rays`` positions, traced on Dask.

    Arguments as ``coherence_map`` (``tile`` is the ``tiled`` order's tile);
    every field equals its result bit for bit, ``seconds`` aside.  The
    order is made here and each tile's slice of it travels with its task;
    the per-pixel results come back and are put in place here.
    """
    from ..tracing.on_dask import compute_arrays

    da = cluster.require_dask()
    import dask

    opts = Optimizations.parse(optimizations)
    tile_rays = check_chunk(tile_rays)
    width, height = check_image_size("width", width), check_image_size("height", height)
    scene, cam, xy = view(scene, width, height, order, camera=camera, tile=tile)
    n = width * height
    strand = check_strand(n if strand is None else strand, n)
    bvh = scene_bvh(scene)
    client = cluster.client_or_none(client)
    shipped = cluster.ship(bvh, client)
    task = dask.delayed(trace_tile, pure=True)
    starts = range(0, n, tile_rays)
    parts = [da.from_delayed(task(shipped, cam, xy[max(a - 1, 0):a + tile_rays] if a else
                                  np.vstack([xy[:1], xy[:tile_rays]]), a, width, height, strand, opts.pet,
                                  opts.seed), shape=(min(tile_rays, n - a),), dtype=PIXEL_RECORD)
             for a in starts]
    begin = time.perf_counter()
    [records] = compute_arrays([da.concatenate(parts)], progress, f"coherence {width}x{height}", client)
    seconds = time.perf_counter() - begin
    pixel = xy[:, 1].astype(np.int64) * width + xy[:, 0]
    maps = {}
    for name in PIXEL_RECORD.names or ():
        m = np.empty(n, PIXEL_RECORD[name])
        m[pixel] = records[name]
        maps[name] = m.reshape(height, width)
    return CoherenceResult(scene=scene.name, order=order, width=width, height=height, strand=strand, order_xy=xy,
                           seconds=seconds, switches=str(Optimizations(pet=opts.pet, seed=opts.seed)), **maps)
