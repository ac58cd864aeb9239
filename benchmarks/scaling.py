"""Scaling: image size, triangle count and threads.

    python -m benchmarks.scaling [--scenes sponza] [--sizes 128 256 512 1024 2048] [--repeat 1]

* resolution: one scene (default sponza), sizes 128^2..2048^2, Hilbert, all;
* triangles: the bunny, subdivided x4 and x16 (>= 1M triangles), 256^2;
* threads: 1 vs 2 at 512^2 (target: 2 threads >= 1.8x one).

Time and steps per ray of each kind vs the varied quantity.
"""

from __future__ import annotations

import sys

from wtrace.bench import markdown_table, run_sweep, target_lines

from .common import merged, parse, write_outputs
from .meshes import subdivided_scene

DEFAULTS = dict(scenes=["sponza"], orders=["hilbert"], opts=["all"], sizes=[128, 256, 512, 1024, 2048],
                threads=[1, 2], repeat=1, out="bench-out/scaling", tri_levels=[0, 1, 2], tri_size=256,
                thread_size=512)


def _table(rows, key, label):
    body = [[r["scene"], r["triangles"], r[key], r["threads"], r["optimizations"], r["rays"],
             float(r["primary_steps_per_ray"]), float(r["shadow_steps_per_ray"]), float(r["secondary_steps_per_ray"]),
             float(r["seconds"]), float(r["mrays_per_s"]), float(r["build_seconds"])] for r in rows]
    return markdown_table(["scene", "tris", label, "thr", "opts", "rays", "P steps/ray", "S steps/ray",
                           "2nd steps/ray", "s", "Mrays/s", "BVH build s"], body)


def main_from(overrides: dict, progress: bool = True) -> int:
    cfg = merged(DEFAULTS, overrides)
    sc, orders, opts, rep = cfg["scenes"][:1], cfg["orders"][:1], cfg["opts"], cfg["repeat"]
    res = run_sweep(sc, orders, opts, cfg["sizes"], [1], rep, None, progress)
    scenes = [subdivided_scene("bunny", levels=lv) for lv in cfg["tri_levels"]]
    tri = run_sweep(scenes, orders, opts, [cfg["tri_size"]], [1], rep, None, progress)
    thr = run_sweep(sc, orders, opts, [cfg["thread_size"]], sorted(set(cfg["threads"]) | {1}), max(rep, 2), None,
                    progress)
    rows = res + tri + thr
    sections = [
        "## Resolution", "", _table(res, "size", "size"), "",
        "## Triangle count (bunny subdivided)", "", _table(tri, "size", "size"), "",
        "## Threads", "", _table(thr, "size", "size"),
    ]
    path = write_outputs(rows, cfg, "Scaling: resolution, triangles, threads", sections)
    print("\n".join(sections))
    print("\n".join(target_lines(thr)))
    print(f"\nwrote {path} and {path.with_name('results.csv')}")
    return 0


def main(argv=None) -> int:
    cfg, progress = parse(argv, DEFAULTS, __doc__.split("\n\n")[0])
    return main_from(cfg, progress)


if __name__ == "__main__":
    sys.exit(main())
