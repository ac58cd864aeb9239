"""Nothing lost: re-runs, interrupted runs, two runs on one folder, damaged results files and full disks.

The CLI cases run in subprocesses (SIGINT while a sweep or Table 1 is writing,
two processes on one folder, a small tmpfs as a full disk when the tests run
as root) and check the folder afterwards: what was there stays, or the new
run's files replace it all together, and the one-line message says which.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from waiting import wait_for

from wtrace import bench
from wtrace.bench.rows import read_rows
from wtrace.app.cli import main
from wtrace.output.outdir import LOCK_NAME, PARTIAL_MARKER, FolderBusy, folder_lock

REPO = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(REPO))
SWEEP = ["--scenes", "bunny", "--sizes", "8", "--orders", "hilbert", "--opts", "none", "all", "--repeat", "1",
         "--no-progress"]


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def no_leftovers(folder: Path) -> None:
    """No temporary file, staging folder, lock or empty file is left in ``folder``."""
    names = [p.name for p in folder.rglob("*")]
    assert not [n for n in names if n.startswith(".") or n.endswith(".tmp")], names
    assert not [p for p in folder.rglob("*") if p.is_file() and p.stat().st_size == 0], names


def one_line(err: str, prefix: str = "wtrace") -> str:
    lines = [line for line in err.splitlines() if line.startswith(prefix)]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def wtrace_proc(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "wtrace", *argv], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def earlier_sweep(tmp_path_factory) -> Path:
    """A folder holding a finished sweep (2 rows, report.md)."""
    out = tmp_path_factory.mktemp("earlier")
    assert bench.main(SWEEP + ["--out", str(out)]) == 0
    return out


def copy_of(folder: Path, dest: Path) -> Path:
    dest.mkdir(parents=True, exist_ok=True)
    for name, data in snapshot(folder).items():
        (dest / name).write_bytes(data)
    return dest


# ----------------------------------------------------------------- re-runs
def test_a_rerun_never_destroys_earlier_results(earlier_sweep, tmp_path, capsys):
    out = copy_of(earlier_sweep, tmp_path / "out")
    before = snapshot(out)
    for argv in (SWEEP, ["--sizes", "4"] + SWEEP[:2], SWEEP + ["--resume", "--overwrite"]):
        assert bench.main(argv + ["--out", str(out)]) == 2
        err = one_line(capsys.readouterr().err, "wtrace bench:")
        assert (str(out) in err and "--overwrite" in err) or "not both" in err, err
        assert snapshot(out) == before
    capsys.readouterr()
    assert bench.main(["--scenes", "bunny", "--sizes", "4", "--opts", "none", "--orders", "scanline", "--repeat", "1",
                       "--no-progress", "--overwrite", "--out", str(out)]) == 0
    rows = read_rows(out / "results.csv")
    assert [(r["size"], r["order"]) for r in rows] == [(4, "scanline")]  # replaced as a whole
    assert (out / "report.md").read_bytes() != before["report.md"]
    assert "holds 1 rows" in capsys.readouterr().out
    no_leftovers(out)


def test_sigint_during_an_overwrite_keeps_the_earlier_sweep(earlier_sweep, tmp_path):
    out = copy_of(earlier_sweep, tmp_path / "out")
    before = snapshot(out)
    proc = wtrace_proc("bench", "--scenes", "bunny", "--sizes", "16", "--orders", "hilbert", "scanline", "morton",
                       "--opts", "none", "pet", "all", "--repeat", "2", "--no-progress", "--overwrite", "--out", str(out))

    def staged() -> list[Path]:
        return [p for p in out.glob(".wtrace-staging-*/results.csv") if len(p.read_bytes().splitlines()) >= 2]

    wait_for(lambda: staged() or proc.poll() is not None, what="the first staged row")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "as before" in one_line(err, "wtrace bench:")
    assert snapshot(out) == before  # results.csv and report.md byte for byte; no staging folder, no lock


def test_sigint_during_a_fresh_sweep_marks_the_folder_then_resume_clears_it(tmp_path, capsys):
    out = tmp_path / "out"
    proc = wtrace_proc("bench", "--scenes", "bunny", "--sizes", "16", "--orders", "hilbert", "scanline", "morton",
                       "--opts", "none", "pet", "all", "--repeat", "2", "--no-progress", "--out", str(out))
    csv_path = out / "results.csv"
    wait_for(lambda: (csv_path.exists() and len(csv_path.read_bytes().splitlines()) >= 2) or proc.poll() is not None,
             what="the first row")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    line = one_line(err, "wtrace bench:")
    n = len(read_rows(csv_path))
    assert f"{n} rows are in" in line and PARTIAL_MARKER in line and "--resume" in line
    assert (out / PARTIAL_MARKER).exists() and not (out / "report.md").exists() and not (out / LOCK_NAME).exists()
    assert bench.main(["--scenes", "bunny", "--sizes", "16", "--orders", "hilbert", "scanline", "morton", "--opts",
                       "none", "pet", "all", "--repeat", "2", "--no-progress", "--resume", "--out", str(out)]) == 0
    assert len(read_rows(csv_path)) == 9 and (out / "report.md").exists() and not (out / PARTIAL_MARKER).exists()
    no_leftovers(out)


def test_sigint_while_table1_writes_never_mixes_two_tables(tmp_path):
    from wtrace.output.table1 import write
    from wtrace.study.table1 import table1

    out = tmp_path / "out"
    write(table1(size=4, progress=False), out)  # an older Table 1 of another size
    before = snapshot(out)
    proc = wtrace_proc("table1", "--size", "8", "--out", str(out))
    wait_for(lambda: any(out.glob(".wtrace-staging-*/*.npz")) or proc.poll() is not None, what="Table 1's write")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    line = one_line(err, "wtrace:")
    if proc.returncode == 130 and "nothing in" in line:
        assert snapshot(out) == before
    else:  # the signal came after the files moved in: all of them are the new run's
        assert proc.returncode in (0, 130), err
    sizes = {int(np.load(p)["width"]) for p in out.glob("*.npz")}
    pixels = {int(r["pixels"]) for r in read_rows(out / "table1.csv")}
    assert len(sizes) == 1 and pixels == {sizes.pop() ** 2}  # one run's maps beside its own CSV
    assert not (out / PARTIAL_MARKER).exists()
    no_leftovers(out)


# ------------------------------------------------- two runs, one folder
_HOLDER = ("import sys, time; from wtrace.output.outdir import folder_lock\n"
           "with folder_lock(sys.argv[1]):\n    print('locked', flush=True); time.sleep(120)\n")


def test_a_folder_being_written_is_refused_naming_the_writer(tmp_path, capsys):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(out)], env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        for argv in (["coherence", "bunny", "--size", "4", "--out", str(out)],
                     ["table1", "--size", "4", "--out", str(out)],
                     ["bench"] + SWEEP + ["--out", str(out)]):
            assert main(argv) == 2
            err = one_line(capsys.readouterr().err)
            assert f"pid {holder.pid}" in err and "another wtrace run is writing" in err and str(out) in err, err
        with pytest.raises(FolderBusy):
            with folder_lock(out):
                pass
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written beside the lock
    finally:
        holder.kill()
        holder.wait()
    assert main(["coherence", "bunny", "--size", "4", "--out", str(out)]) == 0  # a dead holder's lock is free
    assert sorted(p.name for p in out.iterdir()) == ["bunny_hilbert.npz", "bunny_hilbert.png"]


def test_two_sweeps_started_together_on_one_folder(tmp_path):
    out = tmp_path / "out"
    procs = [wtrace_proc("bench", *SWEEP, "--out", str(out)) for _ in range(2)]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(rc for rc, _, _ in results)
    assert codes == [0, 2], results
    rows = read_rows(out / "results.csv")
    (ok_out,) = [o for rc, o, _ in results if rc == 0]
    assert f"holds {len(rows)} rows" in ok_out and len(rows) == 2  # it claims only the rows in the file
    (refused,) = [e for rc, _, e in results if rc == 2]
    assert "another wtrace run is writing" in refused or "holds an earlier sweep" in refused, refused
    no_leftovers(out)


# ------------------------------------------------- a damaged results.csv
@settings(max_examples=12)
@given(kind=st.sampled_from(["short", "extra", "nul", "utf8"]), row=st.integers(0, 1), cut=st.integers(1, 30))
def test_a_damaged_results_file_is_named_with_its_line_and_left_untouched(earlier_sweep, tmp_path_factory, kind, row,
                                                                          cut):
    out = copy_of(earlier_sweep, tmp_path_factory.mktemp("damaged"))
    path = out / "results.csv"
    lines = path.read_bytes().split(b"\r\n")  # header, row 0, row 1, ""
    target = lines[1 + row]
    if kind == "short":
        lines[1 + row] = target[: target.rfind(b",", 0, len(target) - cut)]
    elif kind == "extra":
        lines[1 + row] = target + b",x" * (cut % 3 + 1)
    elif kind == "nul":
        lines[1 + row] = target[:cut] + b"\0" + target[cut:]
    else:
        lines[1 + row] = target[:cut] + b"\xff\xfe" + target[cut:]
    path.write_bytes(b"\r\n".join(lines))
    before = snapshot(out)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert bench.main(SWEEP + ["--resume", "--out", str(out)]) == 2
    line = one_line(err.getvalue(), "wtrace bench:")
    assert f"{path}, line {2 + row}:" in line, line
    assert snapshot(out) == before


# ------------------------------------------------------------ full disk
@contextlib.contextmanager
def small_disk(tmp_path: Path, size: str = "160k"):
    """A tmpfs of ``size`` mounted at ``tmp_path/disk`` (root only; skips where mounting is not permitted)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0:
        pytest.skip("a tmpfs full disk needs root")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(disk)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` until about ``leave`` bytes are free."""
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    (disk / "filler").write_bytes(b"x" * max(0, free - leave))


@pytest.mark.parametrize("command, leave", [("coherence", 6000), ("bench", 6000), ("bench", 14000), ("render", 6000)])
def test_a_full_disk_names_the_file_and_leaves_no_debris(tmp_path, command, leave):
    with small_disk(tmp_path) as disk:
        out = disk / "out"
        out.mkdir()
        (out / "keep.txt").write_text("an earlier result")
        fill(disk, leave)
        before = snapshot(out)
        argv = {"coherence": ["coherence", "bunny", "--size", "64", "--out", str(out)],
                "bench": ["bench", "--scenes", "bunny", "--sizes", "8", "--orders", "hilbert", "scanline", "morton",
                          "serpentine", "--opts", "none", "all", "pet", "--repeat", "1", "--no-progress", "--out", str(out)],
                "render": ["render", "bunny", "--size", "64", "64", "--out", str(out / "img.npz")]}[command]
        run = subprocess.run([sys.executable, "-m", "wtrace", *argv], env=ENV, capture_output=True, text=True,
                             timeout=300)
        assert run.returncode == 2, (run.stdout[-500:], run.stderr)
        line = one_line(run.stderr)
        assert "No space left on device" in line and str(out) in line, line
        if command == "bench":
            assert ("results.csv" in line and "rest of the sweep" in line) or "sweep was not started" in line, line
            if "results.csv" in line:  # the rows on disk are whole and readable; the folder says it is unfinished
                held = int(line.split("it holds ")[1].split()[0])
                assert len(read_rows(out / "results.csv")) == held and (out / PARTIAL_MARKER).exists()
        else:
            assert "not written" in line, line
            assert snapshot(out) == before  # nothing half-written beside the earlier result
        no_leftovers(out)


# ------------------------------------------------------- staged commits
def _staged_pair(out: Path, replace=None, monkeypatch=None):
    """Stage a.txt and b.txt into ``out``; ``replace`` stands in for ``os.replace`` while they move in."""
    import wtrace.output.outdir as outdir
    from wtrace.output.io import write_text

    with outdir.staged(out, "a pair") as st:
        write_text(st.dir / "a.txt", "new a")
        write_text(st.dir / "b.txt", "new b")
        if replace is not None:
            monkeypatch.setattr(outdir.os, "replace", replace)
    return st.committed


def test_ctrl_c_while_files_move_in_is_held_until_all_have_moved(tmp_path, monkeypatch):
    import wtrace.output.outdir as outdir

    real = os.replace
    with pytest.raises(KeyboardInterrupt) as info:
        _staged_pair(tmp_path, lambda a, b: (os.kill(os.getpid(), signal.SIGINT), real(a, b)), monkeypatch)
    assert info.value.args == (outdir.AFTER_COMMIT,)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]  # both moved, marker and staging gone
    assert (tmp_path / "b.txt").read_text() == "new b"


def test_a_commit_that_fails_midway_leaves_the_folder_marked(tmp_path, monkeypatch):
    import errno

    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "b.txt").write_text("old b")
    real, calls = os.replace, []

    def second_fails(a, b):
        calls.append(b)
        if len(calls) == 3:  # the marker, a.txt, then b.txt
            raise OSError(errno.EIO, "Input/output error")
        return real(a, b)

    with pytest.raises(OSError, match=f"1 of 2 files of a pair were moved in.*mixes two runs.*{PARTIAL_MARKER}"):
        _staged_pair(tmp_path, second_fails, monkeypatch)
    assert (tmp_path / PARTIAL_MARKER).exists() and (tmp_path / "a.txt").read_text() == "new a"


def test_a_failed_or_interrupted_staged_write_changes_nothing(tmp_path):
    from wtrace.output.io import write_text
    from wtrace.output.outdir import staged

    (tmp_path / "a.txt").write_text("old a")
    for exc in (KeyboardInterrupt, ValueError):
        with pytest.raises(exc):
            with staged(tmp_path, "a pair") as st:
                write_text(st.dir / "a.txt", "new a")
                raise exc
        assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"] and (tmp_path / "a.txt").read_text() == "old a"
