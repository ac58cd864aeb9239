"""``wtrace bench``: options, checks and the run of one sweep (``python -m wtrace.bench`` too)."""

from __future__ import annotations

import argparse
import errno
import math
import sys
from pathlib import Path

from ..output.io import OutputError, WriteError
from .rows import BenchError, count_rows, read_rows

__all__ = ["add_arguments", "main", "run", "run_sweep_config"]

SWEEP_NAMES = ("table1", "ablation", "peers", "scaling", "trace", "temporal")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``wtrace bench``."""
    parser.add_argument("sweep_name", nargs="?", choices=SWEEP_NAMES, metavar="SWEEP",
                        help=f"a predefined sweep ({', '.join(SWEEP_NAMES)}); same as --sweep; "
                             "without one: the cross product of the options below")
    parser.add_argument("--sweep", choices=SWEEP_NAMES, default=None, help="a predefined sweep (see SWEEP)")
    parser.add_argument("--scenes", nargs="+", default=None, help="scene names or files (default: all bundled)")
    parser.add_argument("--orders", nargs="+", default=None, help="traversal orders (default: scanline hilbert)")
    parser.add_argument("--opts", nargs="+", default=None,
                        help="optimization sets: none, all, thesis, or e.g. pet+seed occ+set (default: none all)")
    parser.add_argument("--sizes", nargs="+", type=int, default=None, help="square image sizes (default: 256)")
    parser.add_argument("--threads", nargs="+", type=int, default=None, help="CPU thread counts (default: 1)")
    parser.add_argument("--repeat", type=int, default=None, help="timed runs per setting; median reported (default 3)")
    parser.add_argument("--out", default=None, help="output folder for results.csv and report.md (default bench-out)")
    parser.add_argument("--peers", action="store_true",
                        help="also trace each frame with wp.Mesh and Embree (needs embreex)")
    parser.add_argument("--plots", action="store_true", help="add PNG charts (mrays.png, steps.png; triangles.png for the "
                        "scaling sweep) to the report")
    parser.add_argument("--no-big", action="store_true", help="trace sweep: skip the 1M-triangle build")
    parser.add_argument("--tri-levels", nargs="+", type=int, default=None, metavar="L",
                        help="scaling sweep: subdivision levels of the triangle sweep's mesh (default 0 1 2 3 4: "
                             "the bunny from 72k to 18.4M triangles)")
    parser.add_argument("--speeds", nargs="+", type=float, default=None, metavar="DEG",
                        help="temporal sweep: orbit speeds in degrees per frame (default 0.1 1 5)")
    parser.add_argument("--frames", type=int, default=None, help="temporal sweep: frames per path (default 8)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="run the sweep's runs on a local Dask cluster of N worker processes (needs dask[distributed])")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run them on an existing Dask cluster, e.g. tcp://head:8786")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows already in OUT/results.csv and measure only the missing ones")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results already in OUT, once the new sweep is complete (without it, "
                             "a folder holding results is refused)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (by default one is drawn when stderr is a terminal)")


def _validate(args) -> None:
    from ..base.optimizations import Optimizations
    from ..geometry.orders import ORDERS
    from ..scene import list_scenes

    for o in args.orders or []:
        if o not in ORDERS:
            raise BenchError(f"unknown order {o!r}; valid: {', '.join(ORDERS)}")
    for o in args.opts or []:
        Optimizations.parse(o)
    for name, vals in (("sizes", args.sizes), ("threads", args.threads)):
        if vals and any(v < 1 for v in vals):
            raise BenchError(f"--{name} must be positive")
    if args.tri_levels is not None and min(args.tri_levels) < 0:
        raise BenchError("--tri-levels must be >= 0")
    if args.speeds is not None and not all(math.isfinite(v) for v in args.speeds):
        raise BenchError("--speeds must be finite numbers of degrees")
    if args.frames is not None and args.frames < 1:
        raise BenchError("--frames must be >= 1")
    if args.repeat is not None and args.repeat < 1:
        raise BenchError("--repeat must be >= 1")
    if args.workers is not None and args.workers < 1:
        raise BenchError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise BenchError("give --workers (a local cluster) or --scheduler (an existing one), not both")
    if args.sweep and args.sweep_name and args.sweep != args.sweep_name:
        raise BenchError(f"two sweeps named: {args.sweep_name} and --sweep {args.sweep}")
    known = set(list_scenes())
    for s in args.scenes or []:
        if s not in known and not Path(s).exists():
            raise BenchError(f"unknown scene {s!r}; bundled: {', '.join(sorted(known))}")


def run_sweep_config(name: str | None, overrides: dict | None = None, *, workers=None, scheduler=None,
                     resume: bool = False, progress: bool | None = None, plots: bool = False, on_row=None,
                     overwrite: bool = False):
    """Run the predefined sweep ``name`` (None: the custom cross product) with ``overrides`` of its defaults.

    Writes ``results.csv`` (rows as they arrive) and ``report.md`` into the
    config's ``out`` folder, which is locked for the sweep
    (:func:`wtrace.output.outdir.folder_lock`).  Results already there are never
    destroyed: ``resume`` continues them; ``overwrite`` measures the new sweep
    aside and replaces them when it is complete; neither is refused.  While
    rows are appended in place, ``OUT/wtrace-partial.txt`` says the sweep is
    unfinished.  Returns (rows, sweep's own Markdown sections, report path).
    """
    from ..output.outdir import PARTIAL_MARKER, clear_partial, folder_lock, mark_partial, staged
    from . import peers
    from .sweeps import config, get_sweep

    sweep = get_sweep(name)
    cfg = config(sweep, overrides)
    if sweep.needs_embree or cfg.get("peers"):
        peers.require_embree(f"the {sweep.name} sweep" if sweep.needs_embree else "--peers")
    if workers is not None or scheduler:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise BenchError("--workers / --scheduler need Dask: pip install 'dask[distributed]' (or 'wtrace[dist]')") from None
    if resume and overwrite:
        raise BenchError("give --resume (continue the sweep in OUT) or --overwrite (replace it), not both")
    out = Path(cfg["out"])
    with folder_lock(out):
        if not resume and not overwrite:
            _refuse_earlier_results(out)
        appended: list[dict] = []

        def arrived(row: dict) -> None:
            appended.append(row)
            if on_row is not None:
                on_row(row)

        measure = dict(sweep=sweep, cfg=cfg, workers=workers, scheduler=scheduler, resume=resume,
                       progress=progress, plots=plots, on_row=arrived)
        if overwrite:
            from .report import CHART_NAMES

            with staged(out, "the new sweep's results.csv and report.md", replaces=("results.csv", "report.md",
                                                                                     *CHART_NAMES)) as st:
                rows, sections, path = _measure(st.dir, **measure)
            return rows, sections, st.final(path)
        marked_before = (out / PARTIAL_MARKER).exists()
        try:
            mark_partial(out, f"the {sweep.name} sweep writing results.csv here has not finished (report.md, if "
                              "any, is older); if no wtrace bench is running, it was interrupted: add --resume")
        except OSError as exc:
            raise WriteError(exc.errno or errno.EIO, f"{getattr(exc, 'reason', exc.strerror)}; the sweep was not "
                             f"started, nothing in {out} was changed", exc.filename) from None
        try:
            result = _measure(out, **measure)
        except (BenchError, OutputError):
            if not appended and not marked_before:  # refused before any row (a damaged file): as it was
                clear_partial(out)
            raise
        clear_partial(out)
        return result


def _refuse_earlier_results(out: Path) -> None:
    """Refuse to start a new sweep on a folder holding an earlier one's results (nothing is changed)."""
    held = []
    n = count_rows(out / "results.csv")
    if n:
        held.append(f"{n} rows in results.csv")
    if (out / "report.md").exists():
        held.append("report.md")
    if held:
        raise BenchError(f"{out} holds an earlier sweep's results ({', '.join(held)}); add --resume to continue "
                         "that sweep, --overwrite to replace it once the new one is complete, or use another --out")


def _measure(out: Path, *, sweep, cfg, workers, scheduler, resume, progress, plots, on_row):
    """Measure the plan into ``out/results.csv`` and write ``out/report.md``."""
    from .report import write_report
    from .runner import run_plan

    rows = run_plan(sweep.plan(cfg), out / "results.csv", workers=workers, scheduler=scheduler, resume=resume,
                    progress=progress, on_row=on_row)
    sections = sweep.sections(rows, cfg)
    path = write_report(rows, out, title=sweep.title, sections=sections, plots=plots,
                        figures=sweep.figures(rows) if plots else None)
    return rows, sections, path


def run(args) -> int:
    """Run ``wtrace bench`` with parsed ``args``; returns the exit status."""
    from .sweeps import get_sweep

    name = args.sweep or args.sweep_name
    overrides = {k: getattr(args, k) for k in ("scenes", "orders", "opts", "sizes", "threads", "repeat", "out")}
    if args.peers:
        overrides["peers"] = True
    if args.tri_levels is not None:
        overrides["tri_levels"] = list(args.tri_levels)
    if args.no_big:
        overrides["big"] = False
    for key in ("speeds", "frames"):
        if getattr(args, key, None) is not None:
            overrides[key] = getattr(args, key)
    out = Path(args.out or get_sweep(name).defaults["out"])
    new: list[dict] = []
    try:
        _validate(args)
        rows, sections, path = run_sweep_config(
            name, overrides, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
            progress=False if args.no_progress else None, plots=args.plots, on_row=new.append, overwrite=args.overwrite,
        )
    except (ValueError, OSError) as exc:  # BenchError, bad switch names, a locked folder, a full disk
        print(f"wtrace bench: {_error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP under wtrace.base.signals.as_interrupts
        from ..base.signals import Terminated
        from ..output.outdir import AFTER_COMMIT

        committed = exc.args == (AFTER_COMMIT,)
        what = f"terminated by {exc.name}" if isinstance(exc, Terminated) else "interrupted"
        print(f"wtrace bench: {what}; {_interrupted(out, args.overwrite, committed)}", file=sys.stderr)
        return 128 + exc.signum if isinstance(exc, Terminated) else 130
    if get_sweep(name).print_report:
        print(path.read_text())
    else:
        print("\n".join(sections))
    sid = f" of sweep {rows[0]['sweep_id']}" if rows else ""
    print(f"\n{out / 'results.csv'} holds {len(rows)} rows{sid} ({len(new)} measured now); wrote {path}")
    return 0


def _error_line(exc: BaseException) -> str:
    """One line: an OSError names its file."""
    if isinstance(exc, OSError) and exc.filename:
        return f"{exc.filename}: {' '.join(str(exc.strerror).split())}"
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text


def _interrupted(out: Path, overwrite: bool, committed: bool) -> str:
    """What an interrupted sweep left in ``out``."""
    if committed:
        return f"after the sweep's files were moved into {out}: the sweep is complete"
    if overwrite:
        return f"{out} is as before (the new sweep's rows were discarded)"
    csv_path = out / "results.csv"
    try:
        n = len(read_rows(csv_path)) if csv_path.exists() else 0
    except BenchError:
        n = count_rows(csv_path)
    return (f"{n} rows are in {csv_path} (the folder is marked unfinished by wtrace-partial.txt); "
            "add --resume to finish the sweep")


def main(argv: list[str] | None = None) -> int:
    """``python -m wtrace.bench`` (the same options as ``wtrace bench``)."""
    parser = argparse.ArgumentParser(prog="wtrace bench", description="wtrace benchmark sweeps: results.csv and report.md")
    add_arguments(parser)
    from ..base import signals, stdout

    with signals.as_interrupts(), stdout.guarded():
        return run(parser.parse_args(argv))
