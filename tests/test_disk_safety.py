"""Work is never thrown away and nothing outside wtrace's own files is written (issue 30).

Each kind of fault in several variants: links in a shared ``--out`` folder, pictures larger than a
window can hold, termination signals, stale files of an earlier sweep, a closed stdout and
undecodable bytes in the command line.  The CLI cases run as ``python -m wtrace`` subprocesses on
8-pixel frames; the picture limit is tested on small maps with a small limit patched in.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from waiting import wait_for

from wtrace import bench
from wtrace.app.cli import main
from wtrace.bench.rows import ResultsFile, read_rows
from wtrace.output import files
from wtrace.output.outdir import LOCK_NAME, PARTIAL_MARKER, folder_lock, mark_partial, staged

REPO = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(REPO))
SWEEP = ["--scenes", "bunny", "--sizes", "8", "--orders", "hilbert", "--opts", "none", "--repeat", "1", "--no-progress"]
VICTIM_TEXT = b"precious data, not wtrace's\n"
COMPILE_NOTICE = "wtrace: compiling Warp kernels"


def quiet(err: bytes) -> bytes:
    """``err`` less the first-compile notice (a cold Warp cache prints it): what must be empty on a quiet exit."""
    return b"".join(ln for ln in err.splitlines(keepends=True) if not ln.startswith(COMPILE_NOTICE.encode()))


def one_line(err: str, prefix: str = "wtrace") -> str:
    """The one line of ``err`` that starts with ``prefix`` (the first-compile notice aside, which a cold cache prints)."""
    lines = [line for line in err.splitlines() if line.startswith(prefix) and not line.startswith(COMPILE_NOTICE)]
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


# ------------------------------------------------------- termination signals
def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def signalled(argv: list[str], ready, sig: int) -> tuple[int, str]:
    """Run ``python -m wtrace *argv``, send ``sig`` once ``ready()`` holds; (exit status, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "wtrace", *argv], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: ready() or proc.poll() is not None, what="the run to reach the point to signal")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    return proc.returncode, err


@pytest.fixture
def older_table1() -> dict[str, bytes]:
    """An earlier run's files (what they hold does not matter: they must stay byte for byte)."""
    return {"table1.md": b"| an older table |\n", "table1.csv": b"scene\nbunny\n", "notes.txt": b"the user's own"}


def copy_of(files: dict[str, bytes], dest: Path) -> Path:
    dest.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (dest / name).write_bytes(data)
    return dest


@pytest.mark.parametrize("sig", [signal.SIGTERM])  # SIGHUP: the bench case below
def test_a_termination_signal_while_table1_writes_leaves_the_folder_as_it_was(tmp_path, older_table1, sig):
    out = copy_of(older_table1, tmp_path / "out")
    before = snapshot(out)
    rc, err = signalled(["table1", "--size", "16", "--out", str(out)],
                        lambda: any(out.glob(".wtrace-staging-*/*.npz")), sig)
    line = one_line(err, "wtrace:")
    assert f"terminated by {signal.Signals(sig).name}" in line, err
    if rc == 128 + sig and "nothing in" in line:
        assert snapshot(out) == before  # no staging folder, no lock, the old files byte for byte
    else:  # the signal came as the files moved in: held off until all of them had
        assert rc == 128 + sig and "its files are in" in line, err
        assert {int(np.load(p)["width"]) for p in out.glob("*.npz")} == {16}
    assert not hidden_or_tmp(out) and not (out / PARTIAL_MARKER).exists()


@pytest.mark.parametrize("command", [
    pytest.param(["coherence", "bunny", "--size", "96", "--order", "scanline"], id="coherence"),
    pytest.param(["coherence", "bunny", "--size", "96", "--depth", "1"], id="secondary"),
])
def test_sigterm_during_a_map_run_leaves_no_staging_folder_and_no_lock(tmp_path, command):
    out = tmp_path / "out"
    rc, err = signalled([*command, "--out", str(out)], lambda: (out / LOCK_NAME).exists(), signal.SIGTERM)
    assert rc == 143 and "terminated by SIGTERM" in one_line(err, "wtrace:"), err
    assert not hidden_or_tmp(out), hidden_or_tmp(out)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_termination_signal_during_a_bench_overwrite_keeps_the_earlier_sweep(tmp_path, sig):
    out = tmp_path / "out"
    assert bench.main(SWEEP + ["--out", str(out)]) == 0
    before = snapshot(out)

    def staged_row() -> bool:
        return any(len(p.read_bytes().splitlines()) >= 2 for p in out.glob(".wtrace-staging-*/results.csv"))

    rc, err = signalled(["bench", "--scenes", "bunny", "--sizes", "16", "--orders", "hilbert", "scanline", "morton",
                         "--opts", "none", "pet", "all", "--repeat", "2", "--no-progress", "--overwrite", "--out",
                         str(out)], staged_row, sig)
    assert rc == 128 + sig, err
    line = one_line(err, "wtrace bench:")
    assert f"terminated by {signal.Signals(sig).name}" in line and "as before" in line, line
    assert snapshot(out) == before


def test_a_termination_signal_is_held_while_files_move_in(tmp_path, monkeypatch):
    import wtrace.output.outdir as outdir
    from wtrace.base.signals import Terminated, as_interrupts

    real = os.replace

    def replace_then_signal(a, b):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(a, b)

    with as_interrupts(), pytest.raises(Terminated) as info:
        with outdir.staged(tmp_path, "a pair") as st:
            files.write_text(st.dir / "a.txt", "new a")
            files.write_text(st.dir / "b.txt", "new b")
            monkeypatch.setattr(outdir.os, "replace", replace_then_signal)
    assert info.value.args == (outdir.AFTER_COMMIT,) and info.value.signum == signal.SIGTERM
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_as_interrupts_leaves_an_ignored_signal_ignored_and_restores_the_default():
    from wtrace.base.signals import as_interrupts

    old = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with as_interrupts():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, signal.SIG_IGN)
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    finally:
        signal.signal(signal.SIGHUP, old)


# ------------------------------------------------------------ a closed stdout
CLOSED_STDOUT_RUNS = {
    "info": (["info", "bunny"], None),
    "render": (["render", "bunny", "--size", "8", "8", "--out", "{out}/bunny.png"], ["bunny.png"]),
    "coherence": (["coherence", "bunny", "--size", "8", "--out", "{out}"], ["bunny_hilbert.npz", "bunny_hilbert.png"]),
    "bench": (["bench", *SWEEP, "--out", "{out}"], ["report.md", "results.csv"]),
    "help": (["coherence", "--help"], None),
}


@pytest.mark.parametrize("name, unbuffered", [("info", "1"), ("info", ""), ("help", "1"), ("help", ""), ("render", "1"),
                                              ("coherence", ""), ("bench", "1")])
def test_a_closed_stdout_is_a_quiet_exit_after_the_files_are_written(tmp_path, name, unbuffered):
    argv, written = CLOSED_STDOUT_RUNS[name]
    out = tmp_path / "out"
    env = dict(ENV, PYTHONUNBUFFERED=unbuffered)
    proc = subprocess.Popen([sys.executable, "-m", "wtrace", *(a.format(out=out) for a in argv)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # as `| true`: the reader is gone before the first line
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0 and quiet(err) == b"", err.decode()
    if written:
        assert sorted(p.name for p in out.iterdir()) == written


def test_no_stdout_at_all_is_quiet_too(tmp_path):
    """Descriptor 1 closed before the start (``wtrace ... >&-``): Python has no sys.stdout; the run goes on."""
    out = tmp_path / "out"
    run = subprocess.run(["sh", "-c", 'exec >&-; exec "$0" -m wtrace render bunny --size 8 8 --out "$1"/x.npz',
                          sys.executable, str(out)], env=ENV, stderr=subprocess.PIPE, timeout=300)
    assert run.returncode == 0 and quiet(run.stderr) == b"", run.stderr.decode()
    assert sorted(p.name for p in out.iterdir()) == ["x.npz"]


def test_a_pipe_closed_after_the_first_line_is_quiet(tmp_path):
    """``wtrace info sponza | head -1``: the first line arrives, nothing else is said, status 0."""
    proc = subprocess.Popen([sys.executable, "-m", "wtrace", "info", "bunny"], env=dict(ENV, PYTHONUNBUFFERED="1"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()
    _, err = proc.communicate(timeout=300)
    assert first.startswith(b"scene ") and proc.returncode == 0 and quiet(err) == b"", err.decode()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("name", ["render", "bench"])
def test_a_stdout_on_a_full_disk_is_reported_after_the_files_are_written(tmp_path, name):
    argv, written = CLOSED_STDOUT_RUNS[name]
    out = tmp_path / "out"
    with open("/dev/full", "w") as full:
        run = subprocess.run([sys.executable, "-m", "wtrace", *(a.format(out=out) for a in argv)],
                             env=dict(ENV, PYTHONUNBUFFERED="1"), stdout=full, stderr=subprocess.PIPE, timeout=300)
    assert run.returncode == 2 and "No space left" in one_line(run.stderr.decode(), "wtrace: error:")
    assert sorted(p.name for p in out.iterdir()) == written


# --------------------------------------------- undecodable bytes in argv
LATIN1 = b"caf\xe9"
LOCALES = {"C": dict(LANG="C", LC_ALL="C"), "C.UTF-8": dict(LANG="C.UTF-8", LC_ALL="C.UTF-8"),
           "strict-stdout": dict(LANG="C.UTF-8", LC_ALL="C.UTF-8", PYTHONIOENCODING="utf-8")}


BENCH = [b"bench", *(a.encode() for a in SWEEP)]


@pytest.mark.parametrize("command, locale", [
    pytest.param(BENCH, "C", id="bench-C"),
    pytest.param(BENCH, "C.UTF-8", id="bench-C.UTF-8"),
    pytest.param(BENCH, "strict-stdout", id="bench-strict-stdout"),
    pytest.param([b"coherence", b"bunny", b"--size", b"8"], "strict-stdout", id="coherence-strict-stdout"),
])
def test_a_latin1_out_folder_works_under_any_locale(tmp_path, command, locale):
    out = os.fsencode(tmp_path) + b"/" + LATIN1
    run = run_wtrace(*command, b"--out", out, env=dict(ENV, **LOCALES[locale]))
    assert run.returncode == 0 and b"Traceback" not in run.stderr, run.stderr.decode(errors="replace")
    assert b"codec" not in run.stderr
    names = sorted(os.listdir(out))
    assert names and not [n for n in names if n.startswith(b".")], names


def test_a_latin1_scene_file_benches_and_resumes(tmp_path, capsys):
    """A scene path with undecodable bytes keys its rows as results.csv holds them: a resume measures only the new row."""
    scene = os.fsdecode(os.fsencode(tmp_path) + b"/" + LATIN1 + b".ply")
    Path(scene).write_bytes((REPO / "scenes" / "bunny.ply").read_bytes())
    argv = ["--scenes", scene, "--sizes", "8", "--opts", "none", "--repeat", "1", "--no-progress", "--out",
            str(tmp_path / "out")]
    assert bench.main(argv + ["--orders", "hilbert"]) == 0
    assert bench.main(argv + ["--orders", "hilbert", "scanline", "--resume"]) == 0
    assert "holds 2 rows" in capsys.readouterr().out.splitlines()[-1]
    assert len(read_rows(tmp_path / "out" / "results.csv")) == 2


def test_the_lock_names_a_latin1_command_line_in_valid_utf8(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["wtrace", "coherence", os.fsdecode(LATIN1)])
    with folder_lock(tmp_path / "out") as out:
        text = (out / LOCK_NAME).read_bytes().decode("utf-8")
    assert "coherence caf\\xe9" in text
    assert "caf\\xe9" in mark_partial(tmp_path / "out", "a test").read_text("utf-8")


# --------------------------------------------- an earlier sweep's charts
@pytest.fixture(scope="module")
def plotted_sweep(tmp_path_factory) -> dict[str, bytes]:
    """A finished sweep drawn with --plots."""
    out = tmp_path_factory.mktemp("plotted")
    assert bench.main(SWEEP + ["--plots", "--out", str(out)]) == 0
    return snapshot(out)


def test_an_overwrite_without_plots_removes_the_earlier_charts(tmp_path, plotted_sweep):
    out = copy_of(plotted_sweep, tmp_path / "out")
    assert {"mrays.png", "steps.png"} <= set(plotted_sweep)
    (out / "notes.txt").write_text("the user's own file")
    assert bench.main(SWEEP[:6] + ["scanline"] + SWEEP[6:] + ["--overwrite", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "report.md", "results.csv"]
    assert "mrays.png" not in (out / "report.md").read_text()


def test_an_overwrite_with_plots_removes_a_chart_it_does_not_draw(tmp_path, plotted_sweep):
    out = copy_of(plotted_sweep, tmp_path / "out")
    (out / "triangles.png").write_bytes(plotted_sweep["mrays.png"])  # as an earlier scaling sweep drew
    assert bench.main(SWEEP + ["--plots", "--overwrite", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["mrays.png", "report.md", "results.csv", "steps.png"]


def test_a_report_written_in_place_removes_the_charts_it_does_not_draw(tmp_path, plotted_sweep):
    from wtrace.bench.report import write_report

    out = tmp_path / "out"
    assert bench.main(SWEEP + ["--out", str(out)]) == 0
    rows = read_rows(out / "results.csv")
    for plots, kept in ((True, {"mrays.png", "steps.png"}), (False, set())):
        (out / "triangles.png").write_bytes(plotted_sweep["mrays.png"])
        write_report(rows, out, plots=plots)
        assert {p.name for p in out.glob("*.png")} == kept


def test_a_commit_removes_only_the_named_files_it_replaces(tmp_path):
    for name in ("a.txt", "b.txt", "c.txt"):
        (tmp_path / name).write_text("old")
    with staged(tmp_path, "a run", replaces=("a.txt", "b.txt", "missing.txt")) as st:
        files.write_text(st.dir / "a.txt", "new")
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == {"a.txt": "new", "c.txt": "old"}


# -------------------------------------------- maps too large for a picture
@pytest.fixture(scope="module")
def rendering() -> None:
    from wtrace.output import gl

    try:
        gl.probe_rendering()
    except gl.RenderingUnavailable as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def maps():
    """Real coherence maps of 40 x 30 pixels (not square: a transposed picture shows)."""
    from wtrace.study.coherence import coherence_map

    return coherence_map("bunny", 40, 30, "hilbert"), coherence_map("bunny", 40, 30, "scanline")


def block_means(image: np.ndarray, k: int) -> np.ndarray:
    """The oracle: each k x k block's mean, pixel by pixel (partial blocks at the right and bottom)."""
    h, w = image.shape[:2]
    out = np.zeros((-(-h // k), -(-w // k)) + image.shape[2:])
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = image[i * k:(i + 1) * k, j * k:(j + 1) * k].astype(np.float64).mean(axis=(0, 1))
    return out


def small_window(monkeypatch, pixels: int, side: int = 10_000) -> None:
    from wtrace.output import viz

    monkeypatch.setattr(viz, "MAX_WINDOW_PIXELS", pixels)
    monkeypatch.setattr(viz, "MAX_WINDOW_SIDE", side)


@pytest.mark.parametrize("h, w, k", [(30, 40, 3), (7, 5, 2), (16, 16, 4), (1, 9, 5), (5, 5, 7)])
def test_block_mean_is_each_blocks_mean(h, w, k):
    from wtrace.output.viz import _block_mean

    values = np.random.default_rng(h * w + k).integers(0, 256, (h, w, 3)).astype(np.uint8)
    np.testing.assert_allclose(_block_mean(values, k), block_means(values, k), rtol=1e-12)


@pytest.mark.parametrize("pixels, side, k", [(1200, 10_000, 3), (2000, 10_000, 2), (10_000, 120, 1)])
def test_a_map_too_large_for_a_window_is_drawn_smaller_with_a_note(rendering, tmp_path, monkeypatch, maps, pixels,
                                                                    side, k):
    from wtrace.output import viz

    small_window(monkeypatch, pixels, side)
    with pytest.warns(viz.PictureScaled, match=f"a map of 40 x 30 pixels does not fit.*1/{k} of the size") \
            if k > 1 else contextlib.nullcontext():
        viz.coherence_plot(maps[0], screenshot=tmp_path / "c.png").close()
    png = viz.read_png(tmp_path / "c.png")[..., :3]
    mh, mw = -(-30 // k), -(-40 // k)
    assert png.shape[:2] == (viz.TITLE_PX + mh + viz.LEGEND_PX, mw)
    assert png.shape[0] * png.shape[1] <= pixels and max(png.shape[:2]) <= side
    expected = np.round(block_means(viz.coherence_rgb(maps[0].same), k)).astype(np.uint8)
    np.testing.assert_array_equal(png[viz.TITLE_PX:viz.TITLE_PX + mh], expected)


def test_every_map_plot_and_grid_is_drawn_smaller_rather_than_refused(rendering, tmp_path, monkeypatch, maps):
    from wtrace.output import viz
    from wtrace.study.shadow_coherence import shadow_coherence_map

    small_window(monkeypatch, 6000)
    shadow = shadow_coherence_map("bunny", 40, 30, "hilbert", 0)
    calls = {
        "grid": lambda path: viz.coherence_grid([list(maps), list(maps[::-1])], screenshot=path),
        "shadow": lambda path: viz.shadow_coherence_plot(shadow, "both", screenshot=path),
        "steps": lambda path: viz.steps_heatmap(maps[0], screenshot=path),
        "comparison": lambda path: viz.comparison_grid(list(maps), kind="primary", screenshot=path),
    }
    for name, call in calls.items():
        with pytest.warns(viz.PictureScaled, match="do(es)? not fit"):
            call(tmp_path / f"{name}.png").close()
        h, w = viz.read_png(tmp_path / f"{name}.png").shape[:2]
        assert h * w <= 6000, name
    with pytest.raises(ValueError, match="too large"):  # an explicit scale is still the caller's to change
        viz.coherence_plot(maps[0], scale=2)


@pytest.mark.parametrize("command, stem", [
    pytest.param(["coherence", "bunny", "--size", "40"], "bunny_hilbert", id="coherence"),
    pytest.param(["coherence", "bunny", "--size", "40", "--shadow", "0"], "bunny_hilbert_shadow0", id="shadow"),
    pytest.param(["coherence", "bunny", "--size", "40", "--depth", "1"], "bunny_hilbert_depth1", id="secondary"),
])
def test_a_cli_map_too_large_for_a_picture_keeps_its_data_and_a_smaller_png(rendering, tmp_path, monkeypatch,
                                                                            command, stem, capsys):
    small_window(monkeypatch, 1500)
    out = tmp_path / "out"
    assert main([*command, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "wtrace: warning:" in one_line(err) and "of the size" in err and "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == [f"{stem}.npz", f"{stem}.png"]


def test_table1_whose_grid_is_too_large_writes_every_file(rendering, tmp_path, monkeypatch, capsys):
    """At 16 pixels the maps and each scene's figure fit a 4000-pixel window, the five-row grid does not."""
    small_window(monkeypatch, 4000)
    out = tmp_path / "out"
    assert main(["table1", "--size", "16", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "2 x 5 maps of 16 x 16 pixels do not fit" in one_line(err, "wtrace: warning:")
    names = {p.name for p in out.iterdir()}
    assert {"table1.md", "table1.csv", "table1_grid.png", "sponza_table1.png", "bunny_hilbert.png"} <= names
    assert len(names) == 28


def test_a_picture_that_fails_keeps_the_map_and_removes_an_earlier_png(tmp_path, monkeypatch, maps):
    from wtrace.output import viz
    from wtrace.output.io import write_coherence

    out = tmp_path / "out"
    out.mkdir()
    (out / "bunny_hilbert.png").write_bytes(b"an earlier run's picture")

    def fails(*args, **kwargs):
        raise RuntimeError("the GL driver gave up")

    monkeypatch.setattr(viz, "coherence_plot", fails)
    with pytest.warns(UserWarning, match="PNG not drawn.*the GL driver gave up.*bunny_hilbert.npz"):
        written = write_coherence(maps[0], out)
    assert written == [out / "bunny_hilbert.npz"] and sorted(os.listdir(out)) == ["bunny_hilbert.npz"]
    with np.load(out / "bunny_hilbert.npz") as z:
        np.testing.assert_array_equal(z["same"], maps[0].same)
