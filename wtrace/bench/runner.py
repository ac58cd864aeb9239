"""Running a sweep's runs: in this process, on a local Dask cluster, or on an existing one.

:func:`run_plan` takes a list of :class:`~.runs.Run` and appends each result
row to ``results.csv`` as it arrives (:class:`~.rows.ResultsFile`: one flushed
line per row, with the sweep id and the row key), so an interrupted sweep
leaves a valid file and ``resume=True`` measures only the rows still missing.

* ``workers=None, scheduler=None``: in-process, in plan order.
* ``workers=N``: a ``distributed.LocalCluster`` of N single-threaded worker
  processes, started and stopped here.
* ``scheduler="tcp://host:8786"``: an existing Dask cluster (SSH, SLURM through
  dask-jobqueue, Kubernetes, ...); its workers need wtrace installed.

On Dask every run is one task (:func:`~.runs.execute`): the worker loads the
scene, builds the BVH and warms the kernels once per process, and returns the
row.  A task whose worker dies is rescheduled by Dask; one that raises is
retried ``retries`` times.  The file gets each row key once.  Counters and
coherence counts do not depend on where a run was measured; timings do, and
each row names its host, CPU, Warp version and worker.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import signal
import threading
import uuid
from pathlib import Path
from typing import Callable

from .rows import META_COLUMNS, RENDER_COLUMNS, BenchError, ResultsFile, read_rows
from .runs import BUILD_COLUMNS, FRAME_HEAD, Run, empty_task, execute

__all__ = ["columns_for", "dask_client", "run_plan", "sweep_id", "task_overhead"]

_DIST_MISSING = "--workers / --scheduler need Dask: pip install 'dask[distributed]' (or 'wtrace[dist]')"


def sweep_id(runs: list[Run]) -> str:
    """A short id of the plan: the same runs give the same id (so a resumed sweep keeps it)."""
    return hashlib.sha1("\n".join(r.key for r in runs).encode("utf-8", "surrogatepass")).hexdigest()[:12]


def columns_for(runs: list[Run]) -> list[str]:
    """The ``results.csv`` header of a plan: meta columns, then each run kind's columns."""
    from .frames import frame_columns
    from .meshes import MESH_COLUMNS

    cols: list[str] = list(META_COLUMNS)
    for run in runs:
        if run.kind == "render":
            add = RENDER_COLUMNS + (frame_columns() if run.peers else [])
        elif run.kind == "frame":
            add = FRAME_HEAD + frame_columns()
        elif run.kind == "mesh":
            add = MESH_COLUMNS
        elif run.kind == "temporal":
            from .temporal import TEMPORAL_COLUMNS

            add = TEMPORAL_COLUMNS
        else:
            add = BUILD_COLUMNS
        cols += [c for c in add if c not in cols]
    return cols


def _check_workers(workers) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise BenchError(f"--workers must be a positive int, got {workers!r}")


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, timeout: float = 4.0):
    """A ``distributed.Client`` on a new ``LocalCluster`` of ``workers`` processes or on ``scheduler``.

    Raises :class:`BenchError` (one line) when Dask is missing, ``workers`` is
    not positive or the scheduler cannot be reached within ``timeout`` seconds.
    """
    _check_workers(workers)
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise BenchError(_DIST_MISSING) from None
    if scheduler:
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise BenchError(f"cannot reach the Dask scheduler at {scheduler!r} within {timeout:g} s ({reason})") from None
        try:
            yield client
        finally:
            client.close()
        return
    # Worker processes inherit an ignored SIGINT: Ctrl-C stops this process, which closes the cluster,
    # instead of a traceback from every worker.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is threading.main_thread() else None
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


class _Memory:
    """A results sink that keeps rows in memory (``run_plan(..., results=None)``)."""

    def __init__(self) -> None:
        self.rows: list[dict] = []
        self.done: set[str] = set()

    def append(self, row: dict) -> bool:
        if row["row_key"] in self.done:
            return False
        self.rows.append(row)
        self.done.add(row["row_key"])
        return True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass


def run_plan(
    runs: list[Run],
    results=None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool | None = None,
    retries: int = 2,
    on_row: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Measure ``runs`` and return their rows in plan order.

    Parameters
    ----------
    runs : the plan (e.g. ``Sweep.plan(cfg)``); row keys must be unique.
    results : path of ``results.csv`` (rows appended as they arrive), or None to keep them in memory.
    workers, scheduler : where to run (see the module docstring); neither: in this process.
    resume : keep the rows already in ``results`` and measure only the missing ones.
    retries : Dask retries of a task that raises.
    on_row : called with each new row after it is on disk (a progress hook; tests use it).

    Returns
    -------
    list of dict, one per run, in plan order; read back from ``results`` when given
    (cells typed back as int / float / str), so resumed rows are included.
    """
    from ..base.progress import bar as progress_bar

    _check_workers(workers)
    keys = [r.key for r in runs]
    if len(set(keys)) != len(keys):
        raise ValueError("two runs of the plan have the same row key")
    sid = sweep_id(runs)
    sink = ResultsFile(results, columns_for(runs), resume) if results is not None else _Memory()
    with sink:
        todo = [r for r in runs if r.key not in sink.done]
        bar = progress_bar(len(runs), runs[0].sweep if runs else "bench", progress, unit="run",
                           initial=len(runs) - len(todo))

        def arrived(row: dict) -> None:
            if sink.append(row) and on_row is not None:
                on_row(row)
            bar.update(1)
            bar.set_postfix_str(f"{row.get('scene', '')} {row.get('order', '')} {row.get('optimizations', '')}")

        try:
            if workers is None and not scheduler:
                for run in todo:
                    arrived(execute(run, sid))
            elif todo:
                _run_dask(todo, sid, workers, scheduler, retries, arrived)
        finally:
            bar.close()
    if isinstance(sink, _Memory):  # results is None
        by = {r["row_key"]: r for r in sink.rows}
    else:
        by = {str(r["row_key"]): r for r in read_rows(results)}
    return [by[k] for k in keys if k in by]


def _run_dask(todo: list[Run], sid: str, workers, scheduler, retries: int, arrived: Callable) -> None:
    from distributed import KilledWorker, as_completed

    token = uuid.uuid4().hex[:8]  # two sweeps on one scheduler never share a task key
    with dask_client(workers, scheduler) as client:
        futures = [
            client.submit(execute, run, sid, key=f"wtrace-{run.sweep}-{hashlib.sha1(run.key.encode('utf-8', 'surrogatepass')).hexdigest()[:12]}"
                          f"-{token}", retries=retries, pure=False)
            for run in todo
        ]
        try:
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except KilledWorker as exc:  # the same task took down several workers: not a flaky node
                    raise BenchError(f"task {exc.args[0] if exc.args else '?'} killed every worker it ran on "
                                     "(out of memory?); the rows so far are kept, --resume retries the rest") from None
                arrived(row)
        except BaseException:
            client.cancel(futures)
            raise


def task_overhead(n: int = 200, workers: int | None = 1, scheduler: str | None = None) -> dict:
    """Round-trip time of an empty task on the cluster path: submit, run, gather, one at a time and in bulk.

    Returns seconds per task: ``sequential`` (submit and wait, one after the
    other) and ``bulk`` (``n`` tasks submitted at once, as a sweep does),
    plus ``startup`` (seconds to start the cluster and connect).
    """
    import time

    start = time.perf_counter()
    with dask_client(workers, scheduler) as client:
        client.submit(empty_task, -1, pure=False).result()  # workers up, functions imported
        startup = time.perf_counter() - start
        t0 = time.perf_counter()
        for i in range(n):
            client.submit(empty_task, i, pure=False).result()
        seq = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        futs = client.map(empty_task, range(n), pure=False)
        client.gather(futs)
        bulk = (time.perf_counter() - t0) / n
    return {"startup": startup, "sequential": seq, "bulk": bulk, "tasks": n}


def results_path(out_dir) -> Path | None:
    """``out_dir / results.csv`` (None for None)."""
    return None if out_dir is None else Path(out_dir) / "results.csv"
