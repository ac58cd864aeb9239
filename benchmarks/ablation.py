"""Ablation of the coherence optimisations: steps per ray kind and time, per traversal order.

    python -m benchmarks.ablation [--scenes conference sponza] [--sizes 512] [--repeat 3]

Settings none, pet, pet+seed, occ, set, occ+set, all; orders scanline,
hilbert, morton.  No setting changes the image or the ray tree, only the
traversal work.
"""

from __future__ import annotations

import sys

from wtrace.bench import markdown_table, run_sweep

from .common import merged, parse, write_outputs

OPTS = ["none", "pet", "pet+seed", "occ", "set", "occ+set", "all"]
DEFAULTS = dict(scenes=["conference", "sponza"], orders=["scanline", "hilbert", "morton"], opts=OPTS,
                sizes=[512], threads=[1], repeat=3, out="bench-out/ablation")


def table(rows: list[dict]) -> str:
    base = {(r["scene"], r["order"], r["size"], r["threads"]): r for r in rows if r["optimizations"] == "none"}
    body = []
    for r in rows:
        b = base.get((r["scene"], r["order"], r["size"], r["threads"]))
        speed = b["seconds"] / r["seconds"] if b else float("nan")
        body.append([r["scene"], r["order"], r["optimizations"], float(r["primary_steps_per_ray"]),
                     float(r["shadow_steps_per_ray"]), float(r["secondary_steps_per_ray"]), float(r["occ_hit_rate"]),
                     float(r["seconds"]), speed, float(r["mrays_per_s"])])
    return markdown_table(["scene", "order", "opts", "primary steps/ray", "shadow steps/ray", "secondary steps/ray",
                           "OCC hit", "s", "speed-up vs none", "Mrays/s"], body)


def main_from(overrides: dict, progress: bool = True) -> int:
    cfg = merged(DEFAULTS, overrides)
    rows = run_sweep(cfg["scenes"], cfg["orders"], cfg["opts"], cfg["sizes"], cfg["threads"], cfg["repeat"], None,
                     progress)
    t = table(rows)
    path = write_outputs(rows, cfg, "Ablation of PET / seed / OCC / SET", ["## Ablation", "", t])
    print(t)
    print(f"\nwrote {path} and {path.with_name('results.csv')}")
    return 0


def main(argv=None) -> int:
    cfg, progress = parse(argv, DEFAULTS, __doc__.split("\n\n")[0])
    return main_from(cfg, progress)


if __name__ == "__main__":
    sys.exit(main())
