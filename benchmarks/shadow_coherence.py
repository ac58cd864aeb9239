"""Shadow-ray coherence and the OCC design space on the bundled scenes: the tables of docs/shadow_coherence.md.

    python benchmarks/shadow_coherence.py --sizes 256 [1024] [--repeat 3] [--figure docs/shadow_coherence_sponza.png]

Per scene and pixel order (light 0, one strand, one thread, switches "thesis"): primary
coherence, shadow rays, blocked fraction, shadow coherence, OCC hit rate and its misses;
then per occluder-cache granularity and shadow-ray order: OCC hit rate, steps per shadow
ray and the strand kernel's time (median of ``--repeat``; the light-space sort included).
Optionally the renderer (``render(..., occ_cache=...)``, thesis switches) at the first size.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import wtrace
from wtrace.bench.rows import machine_line
from wtrace.study.coherence import coherence_map
from wtrace.study.frame import Frame
from wtrace.rendering.renderer import render
from wtrace.study.shadow_coherence import occ_outcomes, same_answer, shadow_coherence_map
from wtrace.tracing.shadows import shadow_rays, trace_shadow_strands
from wtrace.tracing.closest import trace

SCENES = ("bunny", "conference", "sibenik", "office", "sponza")
ORDERS = ("scanline", "hilbert")
COMBOS = (("triangle", "pixel"), ("leaf", "pixel"), ("triangle", "light"), ("leaf", "light"))


def measure(name: str, size: int, order: str, repeat: int) -> dict:
    sc = wtrace.load_scene(name)
    frame = Frame.of(sc, size, size, order)
    bvh = frame.bvh
    hits = trace(bvh, frame.origins, frame.directions)
    org, sdir, tmax = shadow_rays(sc, frame.directions, hits, 0)
    sends = ~np.isnan(org[:, 0])
    seq = frame.flat[sends[frame.flat]]
    o, d, t = org[seq], sdir[seq], tmax[seq]
    closest = trace(bvh, o, d, t).triangle
    r = len(seq)
    row = {"scene": name, "order": order, "size": size, "rays": r,
           "primary": coherence_map(sc, size, size, order).fraction,
           "blocked": float((closest >= 0).mean()), "coherence": float(same_answer(closest, r).mean()),
           "same_occluder": float((same_answer(closest, r) & (closest >= 0)).mean())}
    runs = {combo: [] for combo in COMBOS}
    for _ in range(repeat):  # interleaved, so a busy moment on the machine hits every variant alike
        for cache, sorder in COMBOS:
            runs[cache, sorder].append(trace_shadow_strands(bvh, o, d, t, optimizations="thesis", strand=r, threads=1,
                                                            occ_cache=cache, shadow_order=sorder))
    for (cache, sorder), ss in runs.items():
        s = ss[0]
        code = occ_outcomes(s.blocked[s.order], s.cached[s.order], r)
        row[f"{cache}/{sorder}"] = {
            "hit": float((code == 1).mean()), "miss_unblocked": float((code == 2).mean()),
            "miss_changed": float((code == 3).mean()), "steps": float(s.steps.mean()), "tests": float(s.tests.mean()),
            "ms": 1e3 * float(np.median([x.seconds for x in ss])), "sort_ms": 1e3 * float(np.median([x.sort_seconds for x in ss]))}
    return row


def pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def tables(rows: list[dict]) -> str:
    out = ["| scene | size | order | primary coherence | shadow rays | blocked | shadow coherence | same occluder "
           "| OCC hit rate | OCC answers of blocked | miss: after unblocked | miss: occluder changed |",
           "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        b = r["triangle/pixel"]
        share = b["hit"] / r["blocked"] if r["blocked"] else 0.0
        out.append(f"| {r['scene']} | {r['size']}² | {r['order']} | {pct(r['primary'])} | {r['rays']:,} | {pct(r['blocked'])} "
                   f"| {pct(r['coherence'])} | {pct(r['same_occluder'])} | {pct(b['hit'])} | {pct(share)} | {pct(b['miss_unblocked'])} "
                   f"| {pct(b['miss_changed'])} |")
    out += ["", "| scene | size | order | " + " | ".join(f"{c}/{o}: OCC hit, steps/ray, ms" for c, o in COMBOS) + " |",
            "|---|---:|---|" + "---:|" * len(COMBOS)]
    for r in rows:
        cells = [f"{pct(r[f'{c}/{o}']['hit'])}, {r[f'{c}/{o}']['steps']:.2f}, {r[f'{c}/{o}']['ms']:.1f}"
                 + (f" ({r[f'{c}/{o}']['sort_ms']:.1f} sort)" if o == "light" else "") for c, o in COMBOS]
        out.append(f"| {r['scene']} | {r['size']}² | {r['order']} | " + " | ".join(cells) + " |")
    out += ["", "| scene | size | order | " + " | ".join(f"{c}/{o}: miss after unblocked, occluder changed" for c, o in COMBOS)
            + " |", "|---|---:|---|" + "---:|" * len(COMBOS)]
    for r in rows:
        cells = [f"{pct(r[f'{c}/{o}']['miss_unblocked'])}, {pct(r[f'{c}/{o}']['miss_changed'])}" for c, o in COMBOS]
        out.append(f"| {r['scene']} | {r['size']}² | {r['order']} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def render_table(size: int, repeat: int) -> str:
    out = ["| scene | order | occ_cache | OCC hit rate | shadow steps/ray | render s (median) |", "|---|---|---|---:|---:|---:|"]
    for name in SCENES:
        for order in ORDERS:
            runs = {"triangle": [], "leaf": []}
            for _ in range(repeat):
                for cache in runs:
                    runs[cache].append(render(name, size, size, order=order, optimizations="thesis", threads=1,
                                              occ_cache=cache))
            for cache, rr in runs.items():
                s = rr[0].stats
                out.append(f"| {name} | {order} | {cache} | {pct(s['occ_hit_rate'])} | "
                           f"{s['shadow_steps'] / max(s['shadow_rays'], 1):.2f} | {np.median([x.seconds for x in rr]):.3f} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[256])
    p.add_argument("--scenes", nargs="+", default=list(SCENES))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--render", action="store_true", help="also time the renderer with occ_cache triangle vs leaf")
    p.add_argument("--figure", default=None, help="write the sponza Hilbert 256² shadow coherence / OCC picture here")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    rows = [measure(n, s, o, args.repeat) for s in args.sizes for n in args.scenes for o in ORDERS]
    print(machine_line() + "\n")
    print(tables(rows))
    if args.render:
        print()
        print(render_table(args.sizes[0], args.repeat))
    if args.figure:
        from wtrace.output import viz
        r = shadow_coherence_map("sponza", 256, 256, "hilbert", 0)
        viz.shadow_coherence_plot(r, "both", screenshot=args.figure).close()
        print(f"wrote {args.figure}")
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
