"""Primary and shadow rays of the same frames by wtrace, wp.mesh_query_ray(_anyhit) and Embree.

    python -m benchmarks.peers [--scenes ...] [--sizes 256] [--orders hilbert] [--repeat 3]

Every row's frame (camera rays in the order, shadow rays of their hits to
light 0) is traced by wtrace's strand kernels with the row's switches
(PET+seed for primary, OCC+SET for shadow rays), by Warp's mesh BVH and by
Embree; the report states each ratio and the targets (primary PET+seed >=
1.5x wp.mesh_query_ray, shadow OCC+SET >= Embree occluded).
"""

from __future__ import annotations

import sys

from wtrace.bench import run_sweep, target_lines

from .common import merged, parse, write_outputs

DEFAULTS = dict(scenes=["bunny", "conference", "office", "sibenik", "sponza"], orders=["hilbert"],
                opts=["none", "pet+seed", "all"], sizes=[256], threads=[1], repeat=3, out="bench-out/peers")


def main_from(overrides: dict, progress: bool = True) -> int:
    cfg = merged(DEFAULTS, overrides)
    rows = run_sweep(cfg["scenes"], cfg["orders"], cfg["opts"], cfg["sizes"], cfg["threads"], cfg["repeat"], None,
                     progress, peers=True)
    path = write_outputs(rows, cfg, "wtrace vs wp.Mesh and Embree on the same frames")
    text = path.read_text()
    start = text.find("## Peers")
    print(text[start:] if start >= 0 else text)
    if not target_lines(rows):
        print("(no target could be evaluated: need rows with pet+seed / occ+set)")
    print(f"\nwrote {path} and {path.with_name('results.csv')}")
    return 0


def main(argv=None) -> int:
    cfg, progress = parse(argv, DEFAULTS, __doc__.split("\n\n")[0])
    return main_from(cfg, progress)


if __name__ == "__main__":
    sys.exit(main())
