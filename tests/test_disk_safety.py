"""Work is never thrown away and nothing outside wtrace's own files is written (issue 30).

Each kind of fault in several variants: links in a shared ``--out`` folder, pictures larger than a
window can hold, termination signals, stale files of an earlier sweep, a closed stdout and
undecodable bytes in the command line.  The CLI cases run as ``python -m wtrace`` subprocesses on
8-pixel frames; the picture limit is tested on small maps with a small limit patched in.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wtrace import bench
from wtrace.app.cli import main
from wtrace.bench.rows import ResultsFile, read_rows
from wtrace.output import files
from wtrace.output.outdir import LOCK_NAME, PARTIAL_MARKER, folder_lock, mark_partial, staged

REPO = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(REPO))
SWEEP = ["--scenes", "bunny", "--sizes", "8", "--orders", "hilbert", "--opts", "none", "--repeat", "1", "--no-progress"]
VICTIM_TEXT = b"precious data, not wtrace's\n"


def one_line(err: str, prefix: str = "wtrace") -> str:
    lines = [line for line in err.splitlines() if line.startswith(prefix)]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def run_wtrace(*argv: str | bytes, env: dict | None = None, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wtrace", *argv], env=env or ENV, capture_output=True, timeout=300,
                          **kwargs)


@pytest.fixture
def victim(tmp_path) -> Path:
    """A file outside the output folder that a link in it points to."""
    path = tmp_path / "victim.txt"
    path.write_bytes(VICTIM_TEXT)
    return path


def hidden_or_tmp(folder: Path) -> list[str]:
    return [p.name for p in folder.rglob("*") if p.name.startswith(".") or p.name.endswith(".tmp")]


# ------------------------------------------------------------- links in --out
def _symlink(victim: Path, at: Path) -> None:
    at.symlink_to(victim)


def _hardlink(victim: Path, at: Path) -> None:
    os.link(victim, at)


LINKS = [pytest.param(_symlink, id="symlink"), pytest.param(_hardlink, id="hardlink")]


@pytest.mark.parametrize("make_link", LINKS)
def test_a_link_as_the_lock_is_refused_and_its_target_untouched(tmp_path, victim, make_link):
    out = tmp_path / "out"
    out.mkdir()
    make_link(victim, out / LOCK_NAME)
    with pytest.raises(files.OutputError, match=f"{LOCK_NAME}: .*(symbolic link|hard links).*remove it"):
        with folder_lock(out):
            pass  # pragma: no cover - refused
    assert victim.read_bytes() == VICTIM_TEXT


def test_a_fifo_as_the_lock_is_refused_without_hanging(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / LOCK_NAME)
    with pytest.raises(files.OutputError, match="not a regular file"):
        with folder_lock(out):
            pass  # pragma: no cover - refused


@pytest.mark.parametrize("command", [
    pytest.param(["coherence", "bunny", "--size", "8"], id="coherence"),
    pytest.param(["coherence", "bunny", "--size", "8", "--shadow", "0"], id="shadow"),
    pytest.param(["table1", "--size", "4"], id="table1"),
])
def test_a_symlinked_lock_in_out_never_overwrites_its_target_cli(tmp_path, victim, command, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).symlink_to(victim)
    assert main([*command, "--out", str(out)]) == 2
    assert "symbolic link" in one_line(capsys.readouterr().err, "wtrace: error:")
    assert victim.read_bytes() == VICTIM_TEXT
    assert (out / LOCK_NAME).is_symlink()  # the user's link is left for the user


@pytest.mark.parametrize("make_link", LINKS)
def test_an_appended_results_file_is_never_written_through_a_link(tmp_path, victim, make_link, capsys):
    victim.write_bytes(b"")
    first = tmp_path / "first"
    assert bench.main(SWEEP + ["--out", str(first)]) == 0  # a real results.csv to link to
    victim.write_bytes((first / "results.csv").read_bytes())
    before = victim.read_bytes()
    out = tmp_path / "out"
    out.mkdir()
    make_link(victim, out / "results.csv")
    capsys.readouterr()
    assert bench.main(SWEEP[:6] + ["scanline"] + SWEEP[6:] + ["--resume", "--out", str(out)]) == 2
    assert "results.csv" in one_line(capsys.readouterr().err, "wtrace bench:")
    assert victim.read_bytes() == before
    with pytest.raises(files.OutputError, match="results.csv"):
        ResultsFile(out / "results.csv", list(read_rows(first / "results.csv")[0]), resume=True)
    assert victim.read_bytes() == before


@pytest.mark.parametrize("name", ["bunny_hilbert.npz", "bunny_hilbert.png", PARTIAL_MARKER])
def test_files_replaced_whole_replace_a_link_not_its_target(tmp_path, victim, name):
    out = tmp_path / "out"
    out.mkdir()
    (out / name).symlink_to(victim)
    if name == PARTIAL_MARKER:
        mark_partial(out, "a test")
    else:
        with staged(out, "a map") as st:
            files.write_bytes(st.dir / name, b"new")
    assert victim.read_bytes() == VICTIM_TEXT
    assert not (out / name).is_symlink() and (out / name).is_file()


@pytest.mark.parametrize("where", ["out", "parent"])
@pytest.mark.parametrize("command", [["coherence", "bunny", "--size", "8"], ["table1", "--size", "4"], ["bench"]])
def test_a_dangling_symlink_as_out_is_named_in_one_line(tmp_path, where, command, capsys):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "missing")
    out = link if where == "out" else link / "sub"
    argv = [*command, "--out", str(out)] if command != ["bench"] else ["bench", *SWEEP, "--out", str(out)]
    assert main(argv) == 2
    line = one_line(capsys.readouterr().err, "wtrace")
    assert f"{link} is a symbolic link to {tmp_path / 'missing'}, which does not exist" in line, line
    assert "File exists" not in line
    assert not (tmp_path / "missing").exists()
