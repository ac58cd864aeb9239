"""The ``mesh`` run of the scaling sweep: one mesh size, built and traced by wtrace, ``wp.Mesh`` and Embree.

Per mesh (a scene subdivided to millions of triangles): the BVH build on one
thread and on every core, the bytes the tree holds per triangle
(``Bvh.nbytes``), the process's peak memory growth per triangle for build +
upload + first trace (Linux ``VmHWM``; NaN elsewhere), and the primary-ray
throughput of the three tracers on the same camera rays, each on one thread
(a Warp CPU launch and embreex's ray loop are single-threaded; Embree's scene
commit uses every core).  Agreement with wtrace's triangle ids is recorded, so
a fast wrong answer shows.  Where the Embree 4 library of the embreex wheel is
found, ``embree_native_build_s`` is its default build on every core (shared
buffers, no robust flag; :mod:`wtrace.bench.native_embree`), the build issue
22's target is stated against; it is timed only, not traced.

The peers are built and traced after wtrace's tree is dropped, one at a time,
so the peak memory of the run is the largest single tracer's, not their sum.
"""

from __future__ import annotations

import gc
import math
import time
from functools import partial

import numpy as np

from .rows import median_seconds, mrays

__all__ = ["MESH_COLUMNS", "mesh_row", "peak_growth"]

#: Columns of a ``mesh`` run, in order.
MESH_COLUMNS = [
    "scene", "triangles", "order", "size", "repeat", "primary_rays", "build_threads",
    "wtrace_build_s", "wtrace_build_all_s", "warp_mesh_build_s", "embree_build_s", "embree_native_build_s",
    "wtrace_bytes_per_tri", "wtrace_growth_bytes_per_tri",
    "wtrace_primary_mrays", "wtrace_packet_mrays", "warp_mesh_primary_mrays", "embree_primary_mrays",
    "warp_mesh_primary_agree", "embree_primary_agree",
]


def _status(key: str) -> int | None:
    """A ``/proc/self/status`` size in bytes (``VmRSS``, ``VmHWM``), or None where there is none."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def peak_growth(fn):
    """(result of ``fn()``, the process's peak resident-memory growth in bytes during it, or NaN where unknown).

    Linux: the peak (``VmHWM``) is reset by writing 5 to ``/proc/self/clear_refs``.
    """
    gc.collect()
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        base = _status("VmRSS")
    except OSError:
        base = None
    out = fn()
    peak = _status("VmHWM")
    return out, (float(peak - base) if base is not None and peak is not None else math.nan)


def _timed(fn, repeat: int) -> float:
    """Median seconds of ``repeat`` calls, no warm-up (a build of millions of triangles compiles nothing)."""
    times = []
    for _ in range(max(1, int(repeat))):
        gc.collect()
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
        del out
    return float(np.median(times))


def _agree(face: np.ndarray, ref: np.ndarray) -> float:
    return float(np.mean(face == ref)) if len(ref) else 1.0


def mesh_row(scene, size: int, order: str, repeat: int, threads: int) -> dict:
    """Build and trace ``scene`` (a ``Scene``) with wtrace, ``wp.Mesh`` and Embree (when installed); one row."""
    from ..accel.bvh import build_bvh
    from ..study.frame import Frame
    from ..tracing.closest import trace
    from ..tracing.packets import trace_camera
    from .native_embree import build_times, native_embree_available
    from .peers import EmbreePeer, WarpMeshPeer, embree_available, warm_up

    warm_up()
    build_bvh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]], np.int32))
    v, f, n = scene.vertices, scene.faces, scene.triangle_count
    frame = Frame.of(scene, size, size, order)
    o, d = frame.ordered_origins, frame.ordered_directions
    row: dict = {"scene": scene.name, "triangles": n, "order": order, "size": size, "repeat": repeat,
                 "primary_rays": len(o), "build_threads": threads}

    def first_trace():
        bvh = build_bvh(v, f, threads=threads)
        return bvh, trace(bvh, o, d)

    (bvh, hits), grown = peak_growth(first_trace)
    row["wtrace_growth_bytes_per_tri"] = grown / n
    row["wtrace_bytes_per_tri"] = bvh.nbytes / n
    row["wtrace_primary_mrays"] = mrays(len(o), median_seconds(partial(trace, bvh, o, d), repeat)[0])
    packets = partial(trace_camera, bvh, scene.camera, size, size, counters=False)  # the same rays, 8 x 8 tiles
    row["wtrace_packet_mrays"] = mrays(size * size, median_seconds(packets, repeat)[0])
    ref = hits.triangle
    bvh = hits = None  # the peers are built without wtrace's tree in memory
    row["wtrace_build_s"] = _timed(partial(build_bvh, v, f, threads=1), repeat)
    row["wtrace_build_all_s"] = _timed(partial(build_bvh, v, f, threads=threads), repeat)
    peers = [("warp_mesh", WarpMeshPeer)] + ([("embree", EmbreePeer)] if embree_available() else [])
    for name, make in peers:
        row.update(_peer_figures(name, make, scene, o, d, ref, repeat))
    if native_embree_available():
        row["embree_native_build_s"] = float(np.median(build_times(v, f, repeat)))
    return row


def _peer_figures(name: str, make, scene, o: np.ndarray, d: np.ndarray, ref: np.ndarray, repeat: int) -> dict:
    """Median build seconds, primary Mrays/s and id agreement of one peer; one peer in memory at a time."""
    builds, peer = [], None
    for _ in range(max(1, repeat)):
        peer = None  # the last one goes before the next is built
        gc.collect()
        peer = make(scene.vertices, scene.faces)
        builds.append(peer.build_seconds)
    assert peer is not None
    secs, (_t, face) = median_seconds(partial(peer.closest, o, d), repeat)
    return {f"{name}_build_s": float(np.median(builds)), f"{name}_primary_mrays": mrays(len(o), secs),
            f"{name}_primary_agree": _agree(face, ref)}
