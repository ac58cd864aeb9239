"""Benchmark sweeps: the engine behind ``wtrace bench`` and the scripts in ``benchmarks/``.

A sweep is a list of runs (:mod:`.sweeps` defines the ones ``wtrace bench``
offers: ``table1``, ``ablation``, ``peers``, ``scaling``, ``trace``, and the
custom cross product).  :mod:`.runner` measures them in this process or as
tasks on a Dask cluster and appends one row per run to ``results.csv``
(:mod:`.rows`); :mod:`.report` turns the rows into ``report.md`` and charts.
:mod:`.frames`, :mod:`.peers` and :mod:`.strands` trace one frame's primary
and shadow rays with wtrace, ``wp.Mesh`` and Embree.

The CLI (registered by ``wtrace.app.cli``)::

    wtrace bench [SWEEP] [--scenes ...] [--orders ...] [--opts ...] [--sizes ...]
                 [--threads ...] [--repeat N] [--out DIR] [--peers] [--plots]
                 [--workers N | --scheduler ADDRESS] [--resume]
"""

from __future__ import annotations

from .cli import add_arguments, main, run, run_sweep_config
from .poses import table1_rows
from .report import markdown_table, target_lines, write_report
from .rows import RENDER_COLUMNS, BenchError, machine_info, read_rows, write_csv
from .runner import run_plan
from .runs import Run, SceneSpec
from .sweeps import SWEEPS, cross_product

#: Columns of a render row of ``results.csv`` after the meta columns.
COLUMNS = RENDER_COLUMNS

__all__ = [
    "COLUMNS", "SWEEPS", "BenchError", "Run", "SceneSpec", "add_arguments", "machine_info", "main",
    "markdown_table", "read_rows", "run", "run_plan", "run_sweep", "run_sweep_config", "table1_rows", "target_lines",
    "write_csv", "write_report",
]


def run_sweep(
    scenes,
    orders=("scanline", "hilbert"),
    opts=("none", "all"),
    sizes=(256,),
    threads=(1,),
    repeat: int = 3,
    out_dir=None,
    progress: bool | None = None,
    *,
    peers: bool = False,
    plots: bool = False,
    max_depth: int = 4,
    title: str = "wtrace benchmark sweep",
    sections: list[str] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    on_row=None,
) -> list[dict]:
    """Render the cross product scenes x sizes x threads x orders x switch sets; one dict per run.

    Parameters
    ----------
    scenes : scene names, paths or :class:`SceneSpec` (e.g. ``SceneSpec("bunny", levels=2)``).
    orders, opts, sizes, threads : traversal orders, optimization sets ("none", "all",
        "pet+seed", ...), square image sizes and CPU thread counts.
    repeat : timed renders per run after an untimed warm-up; ``seconds`` is their median.
    out_dir : folder for results.csv (rows appended as they arrive) and report.md;
        None writes nothing.
    peers : also trace each frame with wtrace's strand kernels, ``wp.Mesh`` and Embree.
    plots : add PNG charts to the report.
    workers, scheduler : run on a local Dask cluster of ``workers`` processes or on the
        cluster at ``scheduler`` (see :mod:`wtrace.bench.runner`); default in-process.
    resume : keep the rows already in ``out_dir/results.csv``; measure the missing ones.
    progress : a bar over the runs: None (auto) on a terminal once the sweep has run a few
        seconds, True always, False never (:mod:`wtrace.base.progress`).

    Returns
    -------
    list of dict
        One row per run in plan order: meta columns (sweep id, row key, host, CPU,
        Warp version, worker), then :data:`COLUMNS` (and the peer columns).
    """
    from pathlib import Path

    from .peers import require_embree

    if peers:
        require_embree("peers=True")
    cfg = dict(orders=list(orders), opts=list(opts), sizes=list(sizes), threads=list(threads), repeat=repeat,
               max_depth=max_depth, peers=peers)
    runs = cross_product("custom", cfg, scenes=[s if isinstance(s, SceneSpec) else SceneSpec(str(s)) for s in scenes])
    results = None if out_dir is None else Path(out_dir) / "results.csv"
    rows = run_plan(runs, results, workers=workers, scheduler=scheduler, resume=resume, progress=progress,
                    on_row=on_row)
    if out_dir is not None:
        write_report(rows, out_dir, title=title, sections=sections, plots=plots)
    return rows
