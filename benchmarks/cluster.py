"""The Dask path's cost: wall time of a sweep serial vs ``--workers N``, and an empty task's round trip.

    python -m benchmarks.cluster [--sweep ablation] [--workers 2] [--tasks 200] [--out bench-out/cluster]
                                 [--scenes ...] [--sizes ...] [--repeat N]

Runs the sweep (default: ``wtrace bench ablation`` with its defaults) once in-process and once on a
LocalCluster of N workers, checks that both give the same non-timing columns, and times an empty
task submitted one at a time and in bulk.  Writes ``cluster.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from wtrace.bench import markdown_table, run_sweep_config
from wtrace.bench.rows import is_timing, machine_info
from wtrace.bench.runner import task_overhead


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sweep", default="ablation", help="predefined sweep to time (default ablation)")
    p.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2)")
    p.add_argument("--tasks", type=int, default=200, help="empty tasks for the overhead (default 200)")
    p.add_argument("--out", default="bench-out/cluster")
    p.add_argument("--scenes", nargs="+", default=None)
    p.add_argument("--sizes", nargs="+", type=int, default=None)
    p.add_argument("--repeat", type=int, default=None)
    a = p.parse_args(argv)
    out = Path(a.out)
    overrides = {"scenes": a.scenes, "sizes": a.sizes, "repeat": a.repeat}

    walls = {}
    rows = {}
    for label, workers in (("serial", None), (f"{a.workers} workers", a.workers)):
        start = time.perf_counter()
        rows[label], _, _ = run_sweep_config(a.sweep, {**overrides, "out": str(out / label.replace(" ", "-"))},
                                             workers=workers, progress=False)
        walls[label] = time.perf_counter() - start
    same = [[{k: v for k, v in r.items() if not is_timing(k)} for r in rs] for rs in rows.values()]
    overhead = {n: task_overhead(a.tasks, workers=n) for n in (1, a.workers)}

    serial, par = walls["serial"], walls[f"{a.workers} workers"]
    lines = [
        f"# Dask path: `wtrace bench {a.sweep}` serial vs {a.workers} workers", "",
        "Machine: " + "; ".join(f"{k} {v}" for k, v in machine_info().items()), "",
        markdown_table(["path", "runs", "wall s", "vs serial"],
                       [["in-process", len(rows["serial"]), serial, 1.0],
                        [f"LocalCluster, {a.workers} workers (incl. start/stop)", len(rows[f"{a.workers} workers"]),
                         par, serial / par]]),
        "", f"Non-timing columns identical: {same[0] == same[1]}", "",
        "## Empty task round trip (ms per task)", "",
        markdown_table(["workers", "cluster start s", "one at a time", f"{a.tasks} at once"],
                       [[n, o["startup"], 1e3 * o["sequential"], 1e3 * o["bulk"]] for n, o in overhead.items()]),
    ]
    out.mkdir(parents=True, exist_ok=True)
    (out / "cluster.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if same[0] == same[1] else 1


if __name__ == "__main__":
    sys.exit(main())
