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


# --------------------------------------------------------------------------- #
# Memory limits: an address-space limit (ulimit -v) and cgroups
# --------------------------------------------------------------------------- #
GIB = 2**30


def _cpu_env() -> dict[str, str]:
    """No GPU under an address-space limit: a CUDA driver reserves far more address space than these limits."""
    return _env(CUDA_VISIBLE_DEVICES="")


def _limit_as(limit: int):
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return apply


@pytest.mark.parametrize("args, limit", [
    (["info", "bunny"], 2 * GIB),
    (["info", "scenes/sponza.toml"], 2 * GIB),
    (["info", "scenes/office.ply"], 3 * GIB // 2),
    (["coherence", "conference", "--size", "48"], 2 * GIB),
])
def test_scenes_load_and_trace_under_an_address_space_limit(args: list[str], limit: int, tmp_path: Path) -> None:
    """The mesh read holds about the file's bytes, never its 2 GiB bound: 1.5-2 GiB of address space is plenty."""
    args = [str(ROOT / a) if a.startswith("scenes/") else a for a in args]
    proc = _wtrace(args, _cpu_env(), tmp_path, preexec_fn=_limit_as(limit))
    assert proc.returncode == 0, proc.stderr
    assert "wtrace: error" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.parametrize("args, what", [
    (["render", "sponza", "--size", "8192", "8192"], "render at 8192x8192"),
    (["coherence", "bunny", "--size", "16384"], "coherence_map at 16384x16384"),
    (["render", "office", "--size", "4096", "8192", "--opt", "every"], "render at 4096x8192"),
])
def test_frames_too_big_for_the_address_space_limit_are_refused_up_front(args: list[str], what: str,
                                                                         tmp_path: Path) -> None:
    proc = _wtrace(args, _cpu_env(), tmp_path, preexec_fn=_limit_as(2 * GIB))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"wtrace: error: {what} needs about "), lines[0]
    assert "under the address-space limit (ulimit -v)" in lines[0] and lines[0].endswith("(try a smaller --size)")


def test_warp_allocation_failure_is_the_memory_message(tmp_path: Path) -> None:
    """With the up-front check out of the way, Warp's own allocation error under the limit is one memory line."""
    code = ("import sys\n"
            "import wtrace.base.memory as m\n"
            "m.check_bytes = lambda *args: None\n"
            "from wtrace.app.cli import main\n"
            "sys.exit(main(['render', 'sponza', '--size', '8192', '8192']))\n")
    proc = _python(code, _cpu_env(), tmp_path, preexec_fn=_limit_as(2 * GIB))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("wtrace: error: out of memory (Failed to allocate "), lines[0]
    assert "under the address-space limit (ulimit -v)" in lines[0] and lines[0].endswith("(try a smaller --size)")


@pytest.mark.parametrize("error", [MemoryError(), MemoryError("Unable to allocate 2.00 GiB for an array"),
                                   RuntimeError("Failed to allocate 805306368 bytes on device 'cpu'")],
                         ids=["bare", "numpy", "warp"])
@pytest.mark.parametrize("argv, hint", [(["info", "bunny"], False), (["render", "bunny", "--size", "32", "32"], True),
                                        (["coherence", "bunny", "--size", "32"], True)])
def test_allocation_failures_are_one_memory_line_that_suits_the_command(error: BaseException, argv: list[str],
                                                                        hint: bool, monkeypatch, capsys) -> None:
    import wtrace.scene
    from wtrace.app.cli import main

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(wtrace.scene, "load_scene", fail)
    monkeypatch.setattr("wtrace.base.memory.available_bytes", lambda: 3 * GIB // 2)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("wtrace: error: out of memory"), err
    assert "1.5 GiB is available" in err and "  " not in err
    assert err.endswith("(try a smaller --size)") == hint, err
    if str(error):
        assert str(error) in err


def _cgroup_tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text + "\n")
    return root


@pytest.mark.parametrize("proc_cgroup, files, room", [
    # v2: the job's own limit, less its use
    ("0::/job", {"job/memory.max": "1073741824", "job/memory.current": "73741824"}, 10**9),
    # v2: a parent's limit is the tighter one; the group's own is "max"
    ("0::/slurm/job/step", {"slurm/memory.max": "500000000", "slurm/memory.current": "100",
                            "slurm/job/memory.max": "max", "slurm/job/step/memory.max": "2000000000",
                            "slurm/job/step/memory.current": "0"}, 500000000 - 100),
    # v2 everywhere "max": no limit
    ("0::/a", {"a/memory.max": "max", "a/memory.current": "5"}, None),
    # v2 in a cgroup namespace: the path is not under the mount, the mount's top is the container
    ("0::/../outside", {"memory.max": "300000000", "memory.current": "100000000"}, 200000000),
    # v2 on a hybrid host (under unified/)
    ("0::/u", {"unified/u/memory.max": "400000000", "unified/u/memory.current": "0"}, 400000000),
    # v1: the memory controller's hierarchy; unlimited is 2^63 - 4096
    ("4:memory:/docker/abc\n3:cpu:/", {"memory/docker/abc/memory.limit_in_bytes": "800000000",
                                       "memory/docker/abc/memory.usage_in_bytes": "300000000",
                                       "memory/memory.limit_in_bytes": "9223372036854771712"}, 500000000),
    ("4:cpuacct,memory:/x", {"memory/x/memory.limit_in_bytes": "9223372036854771712",
                             "memory/x/memory.usage_in_bytes": "5"}, None),
])
def test_cgroup_room(proc_cgroup: str, files: dict[str, str], room: int | None, tmp_path: Path) -> None:
    from wtrace.base.memory import cgroup_room

    assert cgroup_room(proc_cgroup, _cgroup_tree(tmp_path, files)) == room


def test_the_tightest_bound_is_the_one_a_refusal_names(monkeypatch) -> None:
    import wtrace.base.memory as m

    monkeypatch.setattr(m, "_mem_available", lambda: 20 * GIB)
    monkeypatch.setattr(m, "address_space_room", lambda: None)
    monkeypatch.setattr(m, "cgroup_room", lambda: GIB)
    assert m.available_bytes() == GIB
    with pytest.raises(MemoryError, match=r"needs about 4\.0 GiB .*; 1\.0 GiB is available under the cgroup memory limit$"):
        m.check_bytes("a frame", 4 * GIB, "made up")
    monkeypatch.setattr(m, "address_space_room", lambda: GIB // 8)
    with pytest.raises(MemoryError, match=r"128 MiB is available under the address-space limit \(ulimit -v\)$"):
        m.check_bytes("a frame", GIB, "made up")
    monkeypatch.setattr(m, "cgroup_room", lambda: None)
    monkeypatch.setattr(m, "address_space_room", lambda: None)
    with pytest.raises(MemoryError, match=r"20\.0 GiB is available$"):
        m.check_bytes("a frame", 30 * GIB, "made up")


def test_address_space_room_follows_rlimit_as(tmp_path: Path) -> None:
    code = ("import resource\n"
            "from wtrace.base.memory import address_space_room\n"
            "before = address_space_room()\n"
            "resource.setrlimit(resource.RLIMIT_AS, (3 << 30, resource.RLIM_INFINITY))\n"
            "print(before, address_space_room())\n")
    proc = _python(code, _env(), tmp_path)
    assert proc.returncode == 0, proc.stderr
    before, after = proc.stdout.split()
    assert before == "None" and 0 < int(after) < 3 << 30


@pytest.mark.parametrize("size, chunk, stated", [(0, 4, 0), (10, 4, 10), (10, 3, 2), (10, 100, 0), (37, 5, 40)])
def test_bounded_read_in_chunks_reads_every_byte(size: int, chunk: int, stated: int, monkeypatch) -> None:
    """Whatever the stated size (a file that grew or shrank since fstat), the read returns the bytes, up to ``most``."""
    import io

    import wtrace.scene.meshes as meshes

    monkeypatch.setattr(meshes, "READ_CHUNK", chunk)
    data = bytes(range(size))
    for most in (size + 1, size, max(size - 1, 1)):
        got = b"".join(meshes._read_parts(io.BytesIO(data), most, stated + 1))
        assert got == data[:most]


def test_bounded_read_refuses_a_file_over_the_limit_without_reading_it(tmp_path: Path) -> None:
    from wtrace.scene import SceneError, read_bounded

    p = tmp_path / "big.obj"
    with open(p, "wb") as fh:
        fh.truncate(5 << 30)  # sparse: 5 GiB stated, nothing on disk
    with pytest.raises(SceneError, match="larger than"):
        read_bounded(p, 2 << 30, "mesh file")
    p.write_bytes(b"v 0 0 0\n")
    assert read_bounded(p, 8, "mesh file") == b"v 0 0 0\n"
    with pytest.raises(SceneError, match="larger than 7 bytes"):
        read_bounded(p, 7, "mesh file")
