"""Ordinary hostile machines: an unwritable Warp cache, a closed or full stderr, an address-space limit.

Each runs ``wtrace`` (or a few lines of the API) in a subprocess set up as such a machine is
(HPC nodes, containers, pipes), and checks that the work is done, with one clear line where
something had to give.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _env(**extra: str | None) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    env.pop("WTRACE_DEBUG", None)
    for key, value in extra.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def _wtrace(args: list[str], env: dict[str, str], cwd: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wtrace.app.cli", *args], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=300, **kw)


def _python(code: str, env: dict[str, str], cwd: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True,
                          timeout=300, **kw)


# --------------------------------------------------------------------------- #
# Warp's kernel cache cannot be written
# --------------------------------------------------------------------------- #
def _unwritable_caches(tmp: Path) -> dict[str, dict[str, str | None]]:
    """Environments whose Warp cache folder cannot be made: a HOME that is a file, WARP_CACHE_PATH under one, /proc."""
    a_file = tmp / "a_file"
    a_file.write_text("not a folder")
    return {
        "home is a file": {"HOME": str(a_file), "XDG_CACHE_HOME": None, "WARP_CACHE_PATH": None},
        "WARP_CACHE_PATH under a file": {"WARP_CACHE_PATH": str(a_file / "cache")},
        "WARP_CACHE_PATH in /proc": {"WARP_CACHE_PATH": "/proc/wtrace-cache"},
    }


def _assert_cache_warning(stderr: str) -> None:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("wtrace: warning: Warp's kernel cache"), stderr
    assert "WARP_CACHE_PATH" in lines[0] and "Traceback" not in stderr


@pytest.mark.parametrize("case", ["home is a file", "WARP_CACHE_PATH under a file", "WARP_CACHE_PATH in /proc"])
def test_unwritable_warp_cache_is_one_warning_and_a_temporary_cache(case: str, tmp_path: Path) -> None:
    env = _env(**_unwritable_caches(tmp_path)[case], TMPDIR=str(tmp_path))
    proc = _wtrace(["--version"], env, tmp_path)
    assert proc.returncode == 0 and proc.stdout.startswith("wtrace "), proc.stderr
    _assert_cache_warning(proc.stderr)
    assert not list(tmp_path.glob("wtrace-warp-cache-*")), "the temporary cache outlived the run"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_read_only_cache_folder_is_one_warning(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        proc = _wtrace(["--version"], _env(WARP_CACHE_PATH=str(ro), TMPDIR=str(tmp_path)), tmp_path)
    finally:
        ro.chmod(0o755)
    assert proc.returncode == 0, proc.stderr
    _assert_cache_warning(proc.stderr)


def test_temporary_cache_compiles_and_traces(tmp_path: Path) -> None:
    """The fallback cache is a working one: a kernel compiles into it and traces the right hits."""
    env = _env(**_unwritable_caches(tmp_path)["WARP_CACHE_PATH under a file"], TMPDIR=str(tmp_path))
    code = (
        "import numpy as np, warp as wp, wtrace\n"
        "v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)\n"
        "bvh = wtrace.build_bvh(v, np.array([[0, 1, 2]], np.int32))\n"
        "o = np.array([[0.2, 0.2, 1.0], [2.0, 2.0, 1.0]], np.float32)\n"
        "h = wtrace.trace(bvh, o, np.array([[0, 0, -1]] * 2, np.float32))\n"
        "print(wp.config.kernel_cache_dir, h.triangle.tolist(), h.t.tolist())\n"
    )
    proc = _python(code, env, tmp_path)
    assert proc.returncode == 0, proc.stderr
    cache, rest = proc.stdout.split(" ", 1)
    assert cache.startswith(str(tmp_path / "wtrace-warp-cache-")), cache
    assert rest.split() == ["[0,", "-1]", "[1.0,", "inf]"], rest
    assert not Path(cache).exists()


def test_no_writable_folder_at_all_names_warp_cache_path(tmp_path: Path) -> None:
    """Neither the cache nor any temporary folder writable: one clear error naming WARP_CACHE_PATH."""
    code = (
        "import tempfile\n"
        "tempfile.tempdir = '/proc/no-such-tmp'\n"
        "try:\n"
        "    import wtrace\n"
        "except OSError as e:\n"
        "    print(type(e).__name__, e)\n"
    )
    env = _env(**_unwritable_caches(tmp_path)["WARP_CACHE_PATH in /proc"])
    proc = _python(code, env, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("CacheError ") and "set WARP_CACHE_PATH to a writable folder" in proc.stdout


def test_writable_cache_is_used_as_is(tmp_path: Path) -> None:
    env = _env(WARP_CACHE_PATH=str(tmp_path / "cache"))
    proc = _python("import warp as wp, wtrace; print(wp.config.kernel_cache_dir)", env, tmp_path)
    assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr
    assert Path(proc.stdout.strip()).parent == tmp_path / "cache"


# --------------------------------------------------------------------------- #
# A progress bar never costs the work: stderr closed, or on a full device
# --------------------------------------------------------------------------- #
def _close_stderr() -> None:
    os.close(2)


PROGRESS_COMMANDS = {
    "coherence": (["coherence", "bunny", "--size", "40"], ["bunny_hilbert.npz", "bunny_hilbert.png"]),
    "shadow": (["coherence", "office", "--size", "24", "--shadow", "0"], ["office_hilbert_shadow0.npz",
                                                                           "office_hilbert_shadow0.png"]),
    "table1": (["table1", "--size", "8"], ["table1.csv", "table1.md"]),
}


@pytest.mark.parametrize("command, stderr", [("coherence", "closed"), ("shadow", "full"), ("table1", "full")])
def test_forced_progress_bar_with_a_dead_stderr_keeps_the_work(command: str, stderr: str, tmp_path: Path) -> None:
    if not Path("/dev/full").exists() and stderr == "full":
        pytest.skip("no /dev/full")
    args, files = PROGRESS_COMMANDS[command]
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "wtrace.app.cli", *args, "--out", str(out)]
    env = _env(WTRACE_PROGRESS="1")
    if stderr == "closed":
        proc = subprocess.run(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, text=True, timeout=300,
                              preexec_fn=_close_stderr)
    else:
        with open("/dev/full", "w") as full:
            proc = subprocess.run(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=full, text=True,
                                  timeout=300)
    assert proc.returncode == 0, proc.stdout
    assert "unexpected" not in proc.stdout and "error" not in proc.stdout.lower(), proc.stdout
    for name in files:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name


class _FullStream:
    """A stderr on a full device: every write and flush fails with ENOSPC."""

    def write(self, text: str) -> int:
        raise OSError(28, "No space left on device")

    def flush(self) -> None:
        raise OSError(28, "No space left on device")

    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("stream", [None, _FullStream()], ids=["closed", "full"])
def test_api_progress_with_a_dead_stderr_gives_the_same_result(stream, monkeypatch) -> None:
    import wtrace
    from wtrace.base.progress import bar

    sc = wtrace.load_scene("office")
    ref = wtrace.coherence_map(sc, 24, 20, progress=False)
    ref_bvh = wtrace.build_bvh(sc.vertices, sc.faces)
    monkeypatch.setattr(sys, "stderr", stream)
    with bar(10, "dead stderr", True) as b:
        b.update(10)
    got = wtrace.coherence_map(sc, 24, 20, progress=True)
    np.testing.assert_array_equal(got.same, ref.same)
    np.testing.assert_array_equal(got.triangle, ref.triangle)
    bvh = wtrace.build_bvh(sc.vertices, sc.faces, progress=True)
    np.testing.assert_array_equal(bvh.node_first, ref_bvh.node_first)


def test_quiet_stream_stops_after_its_first_failure() -> None:
    from wtrace.base.stderr import QuietStream

    calls: list[str] = []

    class Once:
        def write(self, text: str) -> int:
            calls.append(text)
            raise OSError(32, "Broken pipe")

        def flush(self) -> None:
            calls.append("flush")

    q = QuietStream(Once())  # type: ignore[arg-type]
    assert q.write("a") == 1 and q.failed
    q.write("b")
    q.flush()
    assert calls == ["a"]
    assert QuietStream(None).failed and not QuietStream(None).isatty()
