"""Result rows: the columns of ``results.csv``, machine information, the one CSV writer and timers.

Every row carries where and how it was measured (host, CPU model, logical
CPUs, Warp version, worker) next to what was measured, so rows from several
machines can share one file and the report compares timings only between
rows of the same machine kind.

:class:`ResultsFile` appends rows as they arrive (one flushed line each), so an
interrupted or crashed sweep leaves a valid CSV, and ``--resume`` reads the
row keys already present.
"""

from __future__ import annotations

import csv
import datetime as _dt
import os
import platform
import socket
import statistics
import time
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

__all__ = [
    "COUNTERS", "KINDS", "META_COLUMNS", "RENDER_COLUMNS", "ResultsFile", "BenchError", "cpu_model", "is_timing",
    "machine_info", "machine_kind", "median_seconds", "mrays", "read_rows", "row_machine", "time_build", "write_csv",
]


class BenchError(ValueError):
    """A user error of a sweep (bad option, missing optional package, unreadable results file)."""


KINDS = ("primary", "shadow", "secondary")
COUNTERS = ("nodes", "leaves", "tests", "steps")

#: Who measured a row and which run it is; first in every row.
META_COLUMNS = [
    "sweep", "sweep_id", "row_key", "run_kind", "group",
    "host", "cpu", "host_cpus", "warp", "worker", "worker_threads", "finished_at",
]

#: Columns of a render run (``run_kind`` "render"), in order.
RENDER_COLUMNS = (
    ["scene", "triangles", "order", "optimizations", "size", "width", "height", "threads", "repeat", "max_depth"]
    + ["primary_rays", "shadow_rays", "secondary_rays", "rays"]
    + [f"{k}_{c}" for k in KINDS for c in COUNTERS]
    + [f"{k}_steps_per_ray" for k in KINDS]
    + ["occ_hits", "occ_hit_rate", "coherence_count", "coherence_hit_count", "coherence_fraction"]
    + ["seconds", "seconds_min", "seconds_max", "mrays_per_s", "build_seconds"]
)

#: Columns that depend on the machine, the load or the moment, not on the run's inputs.
_TIMING = {"seconds", "seconds_min", "seconds_max", "mrays_per_s", "build_seconds",
           "host", "cpu", "host_cpus", "warp", "worker", "worker_threads", "finished_at"}


def is_timing(column: str) -> bool:
    """True for wall times, throughputs and who-measured-it columns; every other column is reproducible."""
    return column in _TIMING or column.endswith(("_mrays", "_build_s", "_build2_s"))


# ----------------------------------------------------------------- machine
def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _warp_version() -> str:
    import warp as wp

    return wp.__version__


def row_machine(worker: str = "local", worker_threads: int = 1) -> dict:
    """The who-measured-it columns of a row measured in this process."""
    return {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "host_cpus": os.cpu_count() or 1,
        "warp": _warp_version(),
        "worker": worker,
        "worker_threads": worker_threads,
        "finished_at": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
    }


def machine_kind(row: dict) -> str:
    """Rows whose timings may be compared share this: CPU model, logical CPUs and Warp version."""
    return f"{row.get('cpu', '?')}, {row.get('host_cpus', '?')} CPUs, Warp {row.get('warp', '?')}"


def machine_info() -> dict:
    """This machine: CPU model, cores, host, Python / NumPy / Warp / Embree / Dask versions, date."""
    from importlib.metadata import PackageNotFoundError, version

    info = {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "warp": _warp_version(),
        "platform": platform.platform(),
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
    }
    for pkg in ("embreex", "distributed"):
        try:
            info[pkg] = version(pkg)
        except PackageNotFoundError:
            info[pkg] = "not installed"
    return info


# ------------------------------------------------------------------ timers
def median_seconds(fn: Callable, repeat: int):
    """One untimed warm-up call, then the median wall time of ``repeat`` calls; returns (seconds, last result)."""
    out = fn()
    times = []
    for _ in range(max(1, int(repeat))):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def mrays(n: int, seconds: float) -> float:
    """Millions of rays per second; NaN for a zero time."""
    return n / seconds / 1e6 if seconds > 0 else float("nan")


def time_build(vertices, faces, repeat: int, *, embree: bool = True) -> tuple[dict, Any, Any]:
    """Median BVH build seconds of wtrace (1 and 2 threads), ``wp.Mesh`` (SAH) and, when present, Embree.

    Keys ``wtrace_build_s``, ``wtrace_build2_s``, ``warp_mesh_build_s``, ``embree_build_s``.
    Returns (dict, warp peer, embree peer or None): the peers built last, for queries.
    """
    import wtrace

    from . import peers

    peers.warm_up()
    out = {}
    out["wtrace_build_s"], _ = median_seconds(lambda: wtrace.build_bvh(vertices, faces, threads=1), repeat)
    out["wtrace_build2_s"], _ = median_seconds(lambda: wtrace.build_bvh(vertices, faces, threads=2), repeat)
    out["warp_mesh_build_s"], warp = median_seconds(lambda: peers.WarpMeshPeer(vertices, faces), repeat)
    emb = None
    if embree and peers.embree_available():
        out["embree_build_s"], emb = median_seconds(lambda: peers.EmbreePeer(vertices, faces), repeat)
    return out, warp, emb


# --------------------------------------------------------------------- CSV
def _value(text: str):
    """A CSV cell back as int, float or str."""
    if text == "":
        return text
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_rows(path) -> list[dict]:
    """The rows of a results CSV, cells typed back (int, float or str); an incomplete last line is dropped."""
    path = Path(path)
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(text.splitlines()))
    return [{k: _value(v) for k, v in r.items()} for r in rows]


def write_csv(rows: Iterable[dict], path, columns: list[str] | None = None) -> None:
    """Write ``rows`` to ``path`` at once (atomically): ``columns`` first, then extra keys in first-seen order."""
    rows = list(rows)
    cols = list(columns or [])
    for r in rows:
        cols += [k for k in r if k not in cols]
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


class ResultsFile:
    """``results.csv`` written one flushed line per row as rows arrive.

    Parameters
    ----------
    path : the CSV file.
    columns : its header; a row with a key outside it is an error (no silent loss).
    resume : keep the rows already in ``path`` (their ``row_key`` s are in :attr:`done`);
        otherwise start a new file.
    """

    def __init__(self, path, columns: list[str], resume: bool = False):
        self.path = Path(path)
        self.columns = list(columns)
        self.done: set[str] = set()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume and self.path.exists() and self.path.stat().st_size:
            self._reopen()
        else:
            self._fh = open(self.path, "w", newline="")
            self._writer = csv.DictWriter(self._fh, fieldnames=self.columns, restval="", extrasaction="raise")
            self._writer.writeheader()
            self._fh.flush()

    def _reopen(self) -> None:
        with open(self.path, newline="") as fh:
            header = next(csv.reader(fh), [])
        if header != self.columns:
            missing = [c for c in self.columns if c not in header]
            raise BenchError(
                f"{self.path} was written by another sweep (columns differ: {', '.join(missing[:3]) or 'order'}); "
                "use another --out or drop --resume"
            )
        rows = read_rows(self.path)
        # Rewrite without a torn last line, keeping one row per key.
        unique: dict[str, dict] = {}
        for r in rows:
            unique.setdefault(str(r["row_key"]), r)
        write_csv(unique.values(), self.path, self.columns)
        self.done = set(unique)
        self._fh = open(self.path, "a", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=self.columns, restval="", extrasaction="raise")

    def append(self, row: dict) -> bool:
        """Write ``row`` (flushed to disk) unless its ``row_key`` is already there; True if written."""
        key = str(row["row_key"])
        if key in self.done:
            return False
        self._writer.writerow(row)
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.done.add(key)
        return True

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
