"""Single rays: ``wtrace.trace`` (binary and 8-/4-wide walks) against embreex, in one run.

    python -m benchmarks.single [--size 512] [--rays 262144] [--rounds 7] [--sets cam:sponza,...] [--big]

Ray sets: ``cam:NAME`` the scene camera's ``size``² primary rays (as arrays,
not tiles), ``rand:NAME`` ``--rays`` random rays (origins uniform in the mesh's
box, directions uniform on the sphere, seed 1), ``sub2:sponza`` (``--big``)
sponza subdivided twice (1.1M triangles), camera rays.  One thread; every
row of a set is timed once per round, rounds interleaved, best of
``--rounds``; Mrays/s and the ratio to embreex.  Each row's whole Python call
is timed (embreex's ``scene.run`` is one ``rtcIntersect1`` per ray), as the
calling thread's CPU time (``time.thread_time``: every row runs on the calling
thread, and other processes sharing the cores then cost it little; ``--wall``
times wall clock instead).  The ids, t, u and v of the wide walks are checked
bit for bit against the binary walk first.  State the load with the numbers.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

import wtrace
from wtrace.accel.device import scene_bvh, wide_arrays
from wtrace.bench.peers import EmbreePeer
from wtrace.bench.rows import machine_line
from wtrace.tracing.closest import ray_batch, trace_batch

DEFAULT_SETS = ("cam:sponza", "cam:sibenik", "cam:conference", "rand:sponza", "rand:conference")


def ray_set(spec: str, size: int, n_rand: int):
    """(bvh, origins, directions, vertices, faces) of a set named ``kind:scene``."""
    from wtrace.bench.runs import subdivided_scene

    kind, name = spec.split(":")
    scene = wtrace.load_scene(name)
    if kind == "sub2":
        scene = subdivided_scene(scene, levels=2)
    bvh = scene_bvh(scene)
    if kind in ("cam", "sub2"):
        o, d = scene.camera.rays(size, size)
    elif kind == "rand":
        rng = np.random.default_rng(1)
        lo, hi = np.asarray(scene.vertices).min(0), np.asarray(scene.vertices).max(0)
        o = rng.uniform(lo, hi, (n_rand, 3))
        d = rng.normal(size=(n_rand, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
    else:
        raise SystemExit(f"unknown ray set {spec!r} (cam:, rand:, sub2:)")
    o = np.ascontiguousarray(np.reshape(o, (-1, 3)), np.float32)
    d = np.ascontiguousarray(np.reshape(d, (-1, 3)), np.float32)
    return bvh, o, d, scene.vertices, scene.faces


def check_same(bvh, o, d) -> str:
    """'same' when every wide width gives the binary walk's ids, t, u, v bit for bit."""
    o, d, t0, t1, _ = ray_batch(o, d, None, None, bvh)
    ref = trace_batch(bvh, o, d, t0, t1, True, False, False)
    for width in (4, 8):
        got = trace_batch(bvh, o, d, t0, t1, True, False, True, width)
        for g, r in zip(got[:4], ref[:4]):
            if not np.array_equal(np.asarray(g).view(np.uint32), np.asarray(r).view(np.uint32)):
                return f"DIFFER (width {width})"
    return "same"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--rays", type=int, default=262144)
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--sets", default=",".join(DEFAULT_SETS))
    p.add_argument("--big", action="store_true", help="add sub2:sponza (1.1M triangles)")
    p.add_argument("--wall", action="store_true", help="wall-clock times instead of the thread's CPU time")
    a = p.parse_args(argv)
    sets = a.sets.split(",") + (["sub2:sponza"] if a.big else [])
    print(f"# {machine_line()}; load {os.getloadavg()[0]:.2f}; one thread; best of {a.rounds}, "
          f"{'wall' if a.wall else 'thread CPU'} time")
    print("| ray set | rays | embreex | trace binary | trace 4-wide | trace 8-wide | 8-wide, counters=False | answers |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    clock = time.perf_counter if a.wall else time.thread_time
    for spec in sets:
        bvh, o, d, v, f = ray_set(spec, a.size, a.rays)
        emb = EmbreePeer(v, f)
        for w in (4, 8):
            wide_arrays(bvh, "cpu", w)
        same = check_same(bvh, o[:65536], d[:65536])
        rows = {
            "embreex": lambda: emb.scene.run(o, d),
            "binary": lambda: wtrace.trace(bvh, o, d, optimizations="pet"),
            "wide4": lambda: _wide(bvh, o, d, 4),
            "wide8": lambda: wtrace.trace(bvh, o, d, optimizations="pet,wide"),
            "quiet": lambda: wtrace.trace(bvh, o, d, optimizations="pet,wide", counters=False),
        }
        best = {k: np.inf for k in rows}
        for fn in rows.values():
            fn()  # warm-up: compile, caches
        for _ in range(a.rounds):
            for k, fn in rows.items():
                start = clock()
                fn()
                best[k] = min(best[k], clock() - start)
        mr = {k: len(o) / s / 1e6 for k, s in best.items()}
        e = mr["embreex"]
        cells = [f"{mr[k]:.2f} ({mr[k] / e:.2f}x)" for k in ("binary", "wide4", "wide8", "quiet")]
        print(f"| {spec} | {len(o)} | {e:.2f} | {' | '.join(cells)} | {same} |", flush=True)
    return 0


def _wide(bvh, o, d, width: int):
    o, d, t0, t1, _ = ray_batch(o, d, None, None, bvh)
    return trace_batch(bvh, o, d, t0, t1, True, False, True, width)


if __name__ == "__main__":
    sys.exit(main())
