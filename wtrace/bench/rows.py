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

import contextlib
import csv
import datetime as _dt
import errno
import io
import os
import platform
import socket
import statistics
import time
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ..output.io import WriteError, open_own_file, write_text

__all__ = [
    "COUNTERS", "KINDS", "META_COLUMNS", "RENDER_COLUMNS", "ResultsFile", "BenchError", "count_rows", "cpu_model", "is_timing",
    "machine_info", "machine_kind", "machine_line", "median_seconds", "mrays", "read_rows", "row_machine", "vector_width", "write_csv",
]


class BenchError(ValueError):
    """A user error of a sweep (bad option, missing optional package, unreadable results file)."""


KINDS = ("primary", "shadow", "secondary")
COUNTERS = ("nodes", "leaves", "tests", "steps")

#: Who measured a row and which run it is; first in every row.
META_COLUMNS = [
    "sweep", "sweep_id", "row_key", "run_kind", "group",
    "host", "cpu", "vector_bits", "host_cpus", "warp", "worker", "worker_threads", "finished_at",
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
           "host", "cpu", "vector_bits", "host_cpus", "warp", "worker", "worker_threads", "finished_at"}


def is_timing(column: str) -> bool:
    """True for wall times, throughputs, memory growth and who-measured-it columns; every other column is reproducible."""
    return column in _TIMING or column.endswith(("_mrays", "_build_s", "_build2_s", "_build_all_s",
                                                 "_growth_bytes_per_tri"))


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


#: Widest vector unit first: a CPU flag (``/proc/cpuinfo``) and its register width in bits.
_VECTOR_FLAGS = (("avx512f", 512), ("avx2", 256), ("avx", 256), ("sse2", 128), ("asimd", 128), ("neon", 128))


def vector_width(flags: Iterable[str] | None = None) -> int:
    """The widest vector register the CPU offers, in bits (avx512f: 512, avx2 or avx: 256, sse2 or ARM's asimd: 128).

    ``flags`` defaults to this CPU's (``/proc/cpuinfo``'s ``flags`` or
    ``Features`` line); 0 where none of them is known.  Kernels compiled for
    the host use the widest unit, so timings of different widths differ.
    """
    if flags is None:
        flags = _cpu_flags()
    have = set(flags)
    return next((bits for flag, bits in _VECTOR_FLAGS if flag in have), 0)


def _cpu_flags() -> list[str]:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip().lower() in ("flags", "features"):
                    return value.split()
    except OSError:
        pass
    return []


def _warp_version() -> str:
    import warp as wp

    return wp.__version__


def row_machine(worker: str = "local", worker_threads: int = 1) -> dict:
    """The who-measured-it columns of a row measured in this process."""
    return {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "vector_bits": vector_width(),
        "host_cpus": os.cpu_count() or 1,
        "warp": _warp_version(),
        "worker": worker,
        "worker_threads": worker_threads,
        "finished_at": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
    }


def machine_kind(row: dict) -> str:
    """Rows whose timings may be compared share this: CPU model, vector width, logical CPUs and Warp version."""
    return (f"{row.get('cpu', '?')}, {row.get('vector_bits', '?')}-bit vectors, {row.get('host_cpus', '?')} CPUs, "
            f"Warp {row.get('warp', '?')}")


def machine_line() -> str:
    """This machine's kind (:func:`machine_kind`), to print beside a table of timings."""
    return "Machine: " + machine_kind(row_machine())


def machine_info() -> dict:
    """This machine: CPU model and vector width, cores, host, Python / NumPy / Warp / Embree / Dask versions, date."""
    from importlib.metadata import PackageNotFoundError, version

    info = {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "vector_bits": vector_width(),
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


def _text(path: Path) -> str:
    """The file's text; a byte that is not UTF-8 is a damaged file, named with its line."""
    data = path.read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise BenchError(f"{path}, line {line}: not UTF-8 text (a damaged results file)") from None


def read_rows(path) -> list[dict]:
    """The rows of a results CSV, cells typed back (int, float or str); an incomplete last line is dropped.

    Raises
    ------
    BenchError
        One line naming the file and the line: a NUL byte, a row with more or
        fewer cells than the header, a file that is not UTF-8 text.
    """
    path = Path(path)
    text = _text(path)
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a torn last line: the write of a killed sweep
    lines = text.splitlines(keepends=True)
    for number, line in enumerate(lines, 1):
        if "\0" in line:
            raise BenchError(f"{path}, line {number}: a NUL byte (a damaged results file); move it aside or fix the line")
    reader = csv.reader(lines, strict=True)
    try:
        header = next(reader, None) or []
        rows = []
        for cells in reader:
            if len(cells) != len(header):
                raise BenchError(f"{path}, line {reader.line_num}: {len(cells)} cells where the header has "
                                 f"{len(header)} (a damaged results file); move it aside or fix the line")
            rows.append(dict(zip(header, cells)))
    except csv.Error as exc:
        raise BenchError(f"{path}, line {reader.line_num}: {exc} (a damaged results file)") from None
    return [{k: _value(v) for k, v in r.items()} for r in rows]


def _csv_text(rows: list[dict], columns: list[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, restval="", extrasaction="raise")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write_csv(rows: Iterable[dict], path, columns: list[str] | None = None) -> None:
    """Write ``rows`` to ``path`` at once (atomically): ``columns`` first, then extra keys in first-seen order."""
    rows = list(rows)
    cols = list(columns or [])
    for r in rows:
        cols += [k for k in r if k not in cols]
    write_text(path, _csv_text(rows, cols), newline="")


def count_rows(path) -> int:
    """Complete rows in a results CSV (0 for a missing, empty or header-only file; damaged lines count too)."""
    path = Path(path)
    if not path.exists():
        return 0
    with open(path, "rb") as fh:
        lines = fh.read().count(b"\n")
    return max(0, lines - 1)


class ResultsFile:
    """``results.csv`` written one flushed line per row as rows arrive.

    Parameters
    ----------
    path : the CSV file.
    columns : its header; a row with a key outside it is an error (no silent loss).
    resume : keep the rows already in ``path`` (their ``row_key`` s are in :attr:`done`);
        otherwise start a new file, which must not hold rows already: results on
        disk are never destroyed (pass another path, or replace the file
        once the new sweep is complete, as ``wtrace bench --overwrite`` does).

    Raises
    ------
    BenchError
        ``path`` holds rows and ``resume`` is False; with ``resume``, a header
        of another sweep or a damaged line (the message names file and line;
        the file is untouched).
    """

    def __init__(self, path, columns: list[str], resume: bool = False):
        self.path = Path(path)
        self.columns = list(columns)
        self.done: set[str] = set()
        self.appended = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume and self.path.exists() and self.path.stat().st_size:
            self._reopen()
            return
        if count_rows(self.path):
            raise BenchError(f"{self.path} already holds {count_rows(self.path)} rows of an earlier sweep; "
                             "resume it, or write the new sweep elsewhere (nothing was changed)")
        write_text(self.path, _csv_text([], self.columns), newline="")  # the header, complete or not at all
        self._open()

    def _open(self) -> None:
        fd = open_own_file(self.path, os.O_WRONLY | os.O_APPEND)  # appended in place: never through a link
        self._fh = open(fd, "a", encoding="utf-8", errors="backslashreplace", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=self.columns, restval="", extrasaction="raise")

    def _reopen(self) -> None:
        rows = read_rows(self.path)  # a damaged line stops here, the file untouched
        with open(self.path, newline="") as fh:
            header = next(csv.reader(fh), [])
        if header != self.columns:
            missing = [c for c in self.columns if c not in header]
            raise BenchError(
                f"{self.path} was written by another sweep (columns differ: {', '.join(missing[:3]) or 'order'}); "
                "use another --out, or --overwrite to replace it once the new sweep is complete"
            )
        unique: dict[str, dict] = {}
        for r in rows:
            unique.setdefault(str(r["row_key"]), r)
        if len(unique) != len(rows) or not _text(self.path).endswith("\n"):
            write_csv(unique.values(), self.path, self.columns)  # without the torn last line or repeated keys
        self.done = set(unique)
        self._open()

    def append(self, row: dict) -> bool:
        """Write ``row`` (flushed to disk) unless its ``row_key`` is already there; True if written.

        Raises
        ------
        WriteError
            The disk is full (or another write error): names the file and how many rows it holds.
        """
        key = str(row["row_key"])
        if key in self.done:
            return False
        line = _csv_text([row], self.columns).split("\r\n", 1)[1]  # validates the keys before writing
        try:
            self._fh.write(line)
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            self._fh = _closed(self._fh)
            reason = exc.strerror or str(exc)
            raise WriteError(exc.errno or errno.EIO, f"{reason}; it holds {len(self.done)} complete rows, the "
                             "row being written and the rest of the sweep were not written (free space, then "
                             "--resume)", str(self.path),
                             reason) from None
        self.done.add(key)
        self.appended += 1
        return True

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _closed(fh):
    """``fh`` closed, dropping what it could not write (a full disk)."""
    with contextlib.suppress(OSError):
        fh.close()
    return fh
