"""Secondary-ray coherence per bounce, in pixel order and sorted: the tables of docs/secondary_coherence.md.

    python benchmarks/secondary_coherence.py [--size 512] [--depths 1 2] [--repeat 5] [--order hilbert]

Per bundled scene and bounce: the batch of rays the renderer spawns at that depth
(``wtrace.secondary_coherence_map``), its coherence (same triangle as the ray traced before
it) in pixel order and under each sort key, and the time to trace the batch (one strand,
one thread, switches pet+seed) with and without sorting, the sort included.  Times are the
best of ``--repeat`` runs (the first through ``secondary_coherence_map``, the others re-sorting and
re-tracing the same batch), the variants interleaved so that a busy moment hits all alike.
"""

from __future__ import annotations

import argparse
import platform
import sys

import time

import wtrace
from wtrace.bench.rows import machine_line
from wtrace.study.coherence import trace_strands
from wtrace.accel.device import scene_bvh
from wtrace.accel.device import scene_bounds
from wtrace.study.secondary import SORT_KEYS, secondary_coherence_map, sort_rays

SCENES = ("bunny", "conference", "office", "sibenik", "sponza")
VARIANTS = (None, *SORT_KEYS)


def _timed(bvh, base, key, bounds) -> tuple[float, float]:
    """Sort (when ``key``) and trace ``base``'s rays as ``secondary_coherence_map`` does: (sort s, trace s)."""
    org, dirs, sort_s = base.origins, base.directions, 0.0
    if key is not None:
        t0 = time.perf_counter()
        perm = sort_rays(org, dirs, base.parent, key, bounds)
        org, dirs = org[perm], dirs[perm]
        sort_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    trace_strands(bvh, org, dirs, len(org), pet=True, seed=True)
    return sort_s, time.perf_counter() - t0


def measure(name: str, size: int, order: str, depth: int, repeat: int) -> dict:
    sc = wtrace.load_scene(name)
    res = {v: secondary_coherence_map(sc, size, size, depth, order=order, sort=v) for v in VARIANTS}
    base = res[None]
    apart = [secondary_coherence_map(sc, size, size, depth, order=order, kind=k) for k in ("reflection", "refraction")]
    row: dict = {"scene": name, "depth": depth, "rays": base.rays,
                 "apart": sum(a.count for a in apart) / base.rays if base.rays else 0.0}
    times: dict = {v: [(r.sort_seconds, r.seconds)] for v, r in res.items()}
    bvh, bounds = scene_bvh(sc), scene_bounds(sc)
    for _ in range(repeat - 1):  # interleaved, so that a busy moment hits every variant alike
        for v in VARIANTS:
            if base.rays:
                times[v].append(_timed(bvh, base, v, bounds))
    for v, r in res.items():
        sort_s = min(t[0] for t in times[v])
        trace_s = min(t[1] for t in times[v])
        total = min(t[0] + t[1] for t in times[v])
        row[v] = {"fraction": r.fraction, "hits": r.hit_count / r.rays if r.rays else 0.0,
                  "steps": float(r.steps.mean()) if r.rays else 0.0, "trace_ms": 1e3 * trace_s,
                  "sort_ms": 1e3 * sort_s, "total_ms": 1e3 * total,
                  "mrays": r.rays / total / 1e6 if total > 0 and r.rays else 0.0}
    return row


def pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def name(v) -> str:
    return "pixel order" if v is None else v


def tables(rows: list[dict]) -> str:
    head = "| scene | depth | rays | " + " | ".join(name(v) for v in VARIANTS) + " |"
    out = ["Coherence (same triangle as the previous traced ray; in brackets: both hits; last column: pixel order "
           "with reflected and refracted rays as two sequences):", "",
           head[:-1] + "| kinds apart |", "|---|---:|---:|" + "---:|" * (len(VARIANTS) + 1)]
    for r in rows:
        out.append(f"| {r['scene']} | {r['depth']} | {r['rays']:,} | "
                   + " | ".join(f"{pct(r[v]['fraction'])} ({pct(r[v]['hits'])})" for v in VARIANTS)
                   + f" | {pct(r['apart'])} |")
    out += ["", "Trace of the batch, sort included: ms total (sort ms), steps per ray, Mrays/s:", "", head,
            "|---|---:|---:|" + "---:|" * len(VARIANTS)]
    for r in rows:
        out.append(f"| {r['scene']} | {r['depth']} | {r['rays']:,} | "
                   + " | ".join(f"{r[v]['total_ms']:.2f} ({r[v]['sort_ms']:.2f}), {r[v]['steps']:.1f}, "
                                f"{r[v]['mrays']:.2f}" for v in VARIANTS) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--depths", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--order", default="hilbert")
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    args = ap.parse_args(argv)
    rows = [measure(s, args.size, args.order, d, args.repeat) for s in args.scenes for d in args.depths]
    print(f"{args.size}x{args.size}, {args.order} order, best of {args.repeat}; {machine_line()}, "
          f"Python {platform.python_version()}, wtrace {wtrace.__version__}\n")
    print(tables(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
