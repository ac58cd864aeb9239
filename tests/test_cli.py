"""Tests for wtrace.app.cli and wtrace.output.io: the ``wtrace`` command line (in-process and as
``python -m wtrace``), its one-line errors, ``--out`` checks, output formats and atomic writes."""

from __future__ import annotations

import os
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import wtrace
from wtrace.output import files as wio
from wtrace.app.cli import build_parser, main
from wtrace.study.coherence import coherence_map
from wtrace.scene import load_scene

REPO = Path(__file__).resolve().parent.parent


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    length, tag = struct.unpack(">I4s", data[8:16])
    assert tag == b"IHDR" and length == 13
    w, h, depth, colour = struct.unpack(">IIBB", data[16:26])
    assert depth == 8 and colour == 2  # 8-bit RGB
    return w, h


def test_info(capsys) -> None:
    assert main(["info", "bunny"]) == 0
    out = capsys.readouterr().out
    sc = load_scene("bunny")
    assert "bunny" in out
    assert f"{sc.triangle_count:,}" in out
    for word in ("triangles", "bounds", "camera", "lights", "BVH build", "BVH nodes", "leaves", "depth", "SAH cost"):
        assert word in out, word


def test_coherence_writes_npz(capsys, tmp_path) -> None:
    out_dir = tmp_path / "coh"
    assert main(["coherence", "bunny", "--size", "32", "--order", "hilbert", "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    ref = coherence_map("bunny", 32, 32, "hilbert")
    assert f"{ref.count} / {32 * 32} coherent" in out
    assert "hilbert" in out and "32x32" in out
    npz = out_dir / "bunny_hilbert.npz"
    assert npz.is_file() and f"wrote {npz}" in out
    with np.load(npz) as z:
        np.testing.assert_array_equal(z["same"], ref.same)
        np.testing.assert_array_equal(z["triangle"], ref.triangle)
        cam = load_scene("bunny").camera
        assert str(z["kind"]) == "coherence" and str(z["scene"]) == "bunny" and str(z["order"]) == "hilbert"
        assert (int(z["width"]), int(z["height"]), int(z["strand"])) == (32, 32, 32 * 32)
        assert str(z["optimizations"]) == "pet+seed"
        assert str(z["wtrace_version"]) == wtrace.__version__
        np.testing.assert_allclose(z["camera_eye"], cam.eye)
        np.testing.assert_allclose(z["camera_target"], cam.target)
        assert float(z["camera_fov"]) == cam.fov
    png = out_dir / "bunny_hilbert.png"
    assert png.is_file() and png_size(png)[0] == 256  # the 32x32 map at scale 8


def test_coherence_with_strand_and_threads(capsys) -> None:
    assert main(["coherence", "office", "--size", "16", "--order", "scanline", "--strand", "5", "--threads", "2"]) == 0
    out = capsys.readouterr().out
    ref = coherence_map("office", 16, 16, "scanline", strand=5)
    assert f"{ref.count} / 256 coherent" in out


def test_coherence_defaults_to_hilbert_and_threads_without_strand(capsys) -> None:
    """``--order`` defaults to hilbert, as the API; ``--threads`` without ``--strand`` shares the one strand."""
    assert build_parser().parse_args(["coherence", "bunny"]).order == "hilbert"
    assert main(["coherence", "office", "--size", "16", "--threads", "2"]) == 0
    ref = coherence_map("office", 16, 16, "hilbert")
    assert capsys.readouterr().out.startswith(f"office hilbert 16x16: {ref.count} / 256 coherent")


def test_render_png(capsys, tmp_path) -> None:
    png = tmp_path / "x.png"
    assert main(["render", "bunny", "--size", "24", "16", "--opt", "none", "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert png.is_file()
    assert png_size(png) == (24, 16)
    assert "opt=none" in out and "24x16" in out
    for kind in ("primary", "shadow", "secondary"):
        assert f"| {kind} |" in out
    assert f"| primary | {24 * 16:,} |" in out


def test_render_options(capsys, tmp_path) -> None:
    png = tmp_path / "deep" / "y.png"
    args = ["render", "office", "--size", "8", "8", "--opt", "pet,occ", "--order", "tiled",
            "--max-depth", "0", "--strand", "3", "--threads", "1", "--out", str(png)]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "opt=pet+occ" in out and "order=tiled" in out and "threads=1" in out
    assert "| secondary | 0 |" in out
    assert png_size(png) == (8, 8)


def test_table1(capsys, tmp_path) -> None:
    out_dir = tmp_path / "t1"
    assert main(["table1", "--size", "16", "--threads", "2", "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    for name in ("bunny", "conference", "sibenik", "office", "sponza"):
        assert f"| {name} |" in out
        for order in ("scanline", "hilbert"):
            assert (out_dir / f"{name}_{order}.npz").is_file()
        assert png_size(out_dir / f"{name}_table1.png")[0] == 2 * 256
    assert png_size(out_dir / "table1_grid.png")[0] == 2 * 256
    assert (out_dir / "table1.md").is_file() and (out_dir / "table1.csv").is_file()
    assert "wrote" in out and "bare meshes" in out
    assert (out_dir / "table1.md").read_text().strip() in out
    bunny = load_scene("bunny")
    assert f"| bunny | {bunny.mesh_triangles:,} |" in out  # the bare mesh by default


def test_table1_with_spheres(capsys) -> None:
    assert main(["table1", "--size", "8", "--with-spheres"]) == 0
    out = capsys.readouterr().out
    assert f"| bunny | {load_scene('bunny').triangle_count:,} |" in out and "with the mirror and glass spheres" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["info", "no_such_scene_file.toml"],
        ["render", "missing/dir/mesh.ply", "--size", "4", "4"],
        ["coherence", "not_a_bundled_scene", "--size", "4"],
    ],
)
def test_missing_scene_exit_2(capsys, argv) -> None:
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert cap.err.startswith("wtrace: error:")
    assert len(cap.err.splitlines()) == 1
    assert argv[1] in cap.err
    assert "not found" in cap.err or "unknown scene" in cap.err


def test_bad_opt_exit_2(capsys) -> None:
    assert main(["render", "bunny", "--size", "4", "4", "--opt", "bogus"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wtrace: error:") and "bogus" in err
    assert "pet" in err and "occ" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv",
    [
        ["render", "bunny", "--size", "4", "4", "--max-depth", "12"],
        ["coherence", "bunny", "--size", "20000"],
        ["coherence", "bunny", "--size", "4", "--depth", "1", "--threads", "2"],  # one strand of bounce rays, one thread
        ["render", "bunny", "--size", "4", "4", "--opt", ",,"],
    ],
)
def test_bad_values_exit_2(capsys, argv) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("wtrace: error:") and "Traceback" not in err


@pytest.mark.parametrize(
    "argv",
    [
        [], ["frobnicate"], ["coherence", "bunny", "--order", "zigzag"], ["render", "bunny", "--size", "4"],
        ["table1", "--poses", "-1"], ["coherence", "bunny", "--size", "-3"], ["render", "bunny", "--threads", "0"],
    ],
)
def test_argparse_errors_exit_2(capsys, argv) -> None:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "error:" in err and "--help" in err


def test_help_lists_commands(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("info", "coherence", "table1", "render", "view", "bench"):
        assert cmd in out
    assert "`" not in out  # no raw reST markup


def _subparsers(parser):
    import argparse

    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


def test_every_option_has_help() -> None:
    parser = build_parser()
    for name, sub in _subparsers(parser).items():
        if name == "bench":  # a colleague's parser
            continue
        for action in sub._actions:
            assert action.help, f"wtrace {name} {action.option_strings or action.dest} has no help"


def test_view_help_lists_the_keys(capsys) -> None:
    from wtrace.app.viewer import KEYS

    with pytest.raises(SystemExit):
        build_parser().parse_args(["view", "--help"])
    out = capsys.readouterr().out
    assert "keys:" in out
    for key, what in KEYS.items():
        assert f"  {key}" in out and what in out


def test_version(capsys) -> None:
    import warp

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"wtrace {wtrace.__version__} (warp {warp.__version__})"


# --------------------------------------------------------------------------- #
# --out: checked before any work, one line, exit 2
# --------------------------------------------------------------------------- #
@pytest.fixture
def no_tracing(monkeypatch):
    """Make any trace fail loudly: the destination must be refused first."""
    import wtrace.study.coherence
    import wtrace.rendering.renderer
    import wtrace.study.table1

    def boom(*a, **k):
        raise AssertionError("traced before checking --out")

    monkeypatch.setattr(wtrace.study.coherence, "coherence_map", boom)
    monkeypatch.setattr(wtrace.rendering.renderer, "render", boom)
    monkeypatch.setattr(wtrace.study.table1, "table1", boom)


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("wtrace: error:") and len(err.splitlines()) == 1, err
    return err


def test_out_file_used_as_folder(capsys, tmp_path, no_tracing) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for argv in (
        ["coherence", "bunny", "--size", "8", "--out", str(blocker / "sub")],
        ["table1", "--size", "8", "--out", str(blocker)],
        ["render", "bunny", "--size", "8", "8", "--out", str(blocker / "img.png")],
    ):
        assert main(argv) == 2
        err = _one_line_error(capsys)
        assert str(blocker) in err and "is a file" in err
    assert blocker.read_text() == "x"


def test_out_unwritable_folder(capsys, tmp_path, no_tracing) -> None:
    target = Path("/proc/wtrace-no-such-dir")  # /proc takes no new folders, even for root
    assert main(["coherence", "bunny", "--size", "8", "--out", str(target)]) == 2
    assert "not writable" in _one_line_error(capsys)
    if os.geteuid() != 0:  # root ignores permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            assert main(["table1", "--size", "8", "--out", str(ro)]) == 2
            assert "not writable" in _one_line_error(capsys)
        finally:
            ro.chmod(0o700)


@pytest.mark.parametrize("name", ["img.jpg", "img.exr", "img", "img.PNG.txt"])
def test_render_unsupported_format_refused(capsys, tmp_path, no_tracing, name) -> None:
    assert main(["render", "bunny", "--size", "8", "8", "--out", str(tmp_path / name)]) == 2
    err = _one_line_error(capsys)
    assert ".png, .npz, .npy" in err
    assert not list(tmp_path.iterdir())


def test_render_formats(capsys, tmp_path) -> None:
    from wtrace.rendering.renderer import render

    ref = render("bunny", 12, 8, "hilbert", "none", threads=1)
    for name in ("x.npz", "x.npy", "x.png", "X.NPZ"):
        path = tmp_path / name
        assert main(["render", "bunny", "--size", "12", "8", "--opt", "none", "--threads", "1", "--out", str(path)]) == 0
        assert f"wrote {path}" in capsys.readouterr().out
    img = np.load(tmp_path / "x.npy")
    assert img.dtype == np.float32 and img.shape == (8, 12, 3)
    np.testing.assert_array_equal(img, ref.image)
    with np.load(tmp_path / "x.npz") as z:
        np.testing.assert_array_equal(z["image"], ref.image)
        for key in ("triangle", "primary", "shadow", "secondary", "shadow_rays", "secondary_rays", "occ_hits"):
            np.testing.assert_array_equal(z[key], getattr(ref, key), err_msg=key)
        assert str(z["kind"]) == "render" and str(z["optimizations"]) == "none" and str(z["order"]) == "hilbert"
        assert (int(z["width"]), int(z["height"]), int(z["threads"])) == (12, 8, 1)
        assert int(z["strand"]) == ref.strand > 0  # the renderer's default strand length
        np.testing.assert_allclose(z["camera_up"], load_scene("bunny").camera.up)
        assert str(z["wtrace_version"]) == wtrace.__version__
    assert png_size(tmp_path / "x.png") == (12, 8)
    with np.load(tmp_path / "X.NPZ") as z:
        assert z["image"].shape == (8, 12, 3)


def _tiny_scene(tmp_path: Path, name: str) -> Path:
    (tmp_path / "quad.obj").write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n")
    toml = tmp_path / "evil.toml"
    toml.write_text(
        f"name = {name!r}\nmesh = \"quad.obj\"\n"
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n"
        "[[lights]]\nposition = [0.0, 2.0, 2.0]\nintensity = [1.0, 1.0, 1.0]\n"
        "[materials.m]\nkind = \"diffuse\"\n"
    )
    return toml


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/wtrace-abs-escape", "..", "a/../../b"])
def test_scene_name_cannot_escape_out(capsys, tmp_path, name) -> None:
    toml = _tiny_scene(tmp_path, name.replace("/tmp/", str(tmp_path / "abs") + "/"))
    out = tmp_path / "deep" / "out"
    before = set(tmp_path.rglob("*"))
    rc = main(["coherence", str(toml), "--size", "8", "--out", str(out)])
    err = capsys.readouterr().err
    new = set(tmp_path.rglob("*")) - before
    outside = [p for p in new if p.is_file() and out not in p.parents]
    assert outside == []
    if rc == 0:  # the loader accepted the name: the stem was sanitised
        assert {p.suffix for p in new if p.is_file()} == {".npz", ".png"}
        assert all(p.parent == out and not p.name.startswith(".") for p in new if p.is_file())
    else:  # the loader refused the name (validated at load)
        assert rc == 2 and err.startswith("wtrace: error:") and len(err.splitlines()) == 1


def test_safe_stem() -> None:
    for name in ("../../x", "/etc/passwd", "..", "", "a/../../b", "my scene-2", "x" * 500 + "/y", "網格", ".hidden"):
        stem = wio.safe_stem(name)
        assert re.fullmatch(r"[A-Za-z0-9_+-][A-Za-z0-9._+-]*", stem) and len(stem) <= 100, (name, stem)
        assert "/" not in stem and stem not in (".", "..")
    assert wio.safe_stem("sponza") == "sponza" and wio.safe_stem("my_scene-2") == "my_scene-2"  # safe names kept
    assert wio.safe_stem("..").startswith("scene-") and wio.safe_stem("網格").startswith("scene-")
    assert wio.safe_stem("/etc/passwd").startswith("_etc_passwd-") and len(wio.safe_stem("x" * 500)) == 100


@given(st.lists(st.text(max_size=12), min_size=2, max_size=6, unique=True))
def test_distinct_names_get_distinct_stems(names) -> None:
    stems = [wio.safe_stem(n) for n in names]
    assert len(set(stems)) == len(stems), dict(zip(names, stems))


def test_colliding_mesh_names_write_distinct_files(capsys, tmp_path) -> None:
    """``網格.obj`` and ``модель.obj`` (and ``_x`` / ``x``) no longer sanitise to one stem; ``info`` shows it."""
    quad = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n"
    out = tmp_path / "out"
    stems = []
    for name in ("網格", "модель", "_x", "x"):
        mesh = tmp_path / f"{name}.obj"
        mesh.write_text(quad)
        assert main(["info", str(mesh)]) == 0
        line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("output files"))
        stems.append(line.split()[2].split("_<order>")[0])
        assert main(["coherence", str(mesh), "--size", "4", "--out", str(out)]) == 0
        capsys.readouterr()
    assert len(set(stems)) == 4
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".npz") == sorted(f"{s}_hilbert.npz" for s in stems)


# --------------------------------------------------------------------------- #
# Atomic writes
# --------------------------------------------------------------------------- #
def _fail_replace(monkeypatch) -> None:
    import errno

    def full_disk(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    monkeypatch.setattr(wio.os, "replace", full_disk)


@pytest.mark.parametrize("writer", ["png", "npz", "npy", "text"])
def test_failed_write_keeps_the_old_file(monkeypatch, tmp_path, writer) -> None:
    from wtrace.output.png import write_png

    path = tmp_path / f"old.{writer}"
    path.write_bytes(b"previous contents")
    _fail_replace(monkeypatch)
    with pytest.raises(OSError, match="No space"):
        if writer == "png":
            write_png(path, np.zeros((4, 4, 3), np.uint8))
        elif writer == "npz":
            wio.save_npz(path, {"a": np.arange(3)})
        elif writer == "npy":
            wio.save_npy(path, np.arange(3))
        else:
            wio.write_text(path, "new")
    assert path.read_bytes() == b"previous contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary file left


def test_write_interrupted_midway_keeps_the_old_file(tmp_path) -> None:
    path = tmp_path / "f.bin"
    path.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with wio.atomic_write(path) as fh:
            fh.write(b"half of the new")
            raise KeyboardInterrupt
    assert path.read_bytes() == b"old" and len(list(tmp_path.iterdir())) == 1


def test_atomic_write_result_and_mode(tmp_path) -> None:
    path = wio.write_text(tmp_path / "t.txt", "hello")
    assert path.read_text() == "hello"
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
    arrays = {"a": np.arange(5), "s": np.str_("x")}
    wio.save_npz(tmp_path / "noext", arrays)  # exactly that name, no .npz appended
    with np.load(tmp_path / "noext") as z:
        assert z["a"].tolist() == [0, 1, 2, 3, 4] and str(z["s"]) == "x"


def test_cli_full_disk_is_one_line(monkeypatch, capsys, tmp_path) -> None:
    _fail_replace(monkeypatch)
    assert main(["render", "bunny", "--size", "4", "4", "--threads", "1", "--out", str(tmp_path / "x.png")]) == 2
    err = _one_line_error(capsys)
    assert "No space left on device" in err and "x.png" in err
    assert not list(tmp_path.iterdir())


def test_unexpected_error_is_one_line(monkeypatch, capsys) -> None:
    import wtrace.app.cli as cli

    def broken(args):
        raise RuntimeError("something\ninternal")

    monkeypatch.setattr(cli, "cmd_info", broken)
    assert main(["info", "bunny"]) == 2
    err = _one_line_error(capsys)
    assert "RuntimeError: something internal" in err and "WTRACE_DEBUG=1" in err
    monkeypatch.setenv("WTRACE_DEBUG", "1")
    with pytest.raises(RuntimeError):
        main(["info", "bunny"])


# --------------------------------------------------------------------------- #
# Warp start-up: no CUDA warning, a compile notice
# --------------------------------------------------------------------------- #
def test_filter_cuda_warning() -> None:
    from wtrace.base.warp_init import filter_cuda_warning

    data = (b"real error 1\nWarp CUDA warning: Could not find or load the NVIDIA CUDA driver. "
            b"GPU execution will not be available.\nreal error 2\n")
    assert filter_cuda_warning(data) == b"real error 1\nreal error 2\n"
    assert filter_cuda_warning(b"Warp CUDA warning: something else\n") == b"Warp CUDA warning: something else\n"


def test_compile_notice_once(tmp_path, monkeypatch, capfd) -> None:
    """A module missing from the kernel cache is announced once, then loads silently."""
    import importlib
    import uuid

    from wtrace.base import warp_init
    name = f"wtrace_notice_{uuid.uuid4().hex[:8]}"  # a module no cache has seen
    (tmp_path / f"{name}.py").write_text(
        "import warp as wp\n\n@wp.kernel\ndef k(a: wp.array(dtype=float)):\n    a[wp.tid()] = 1.0\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module(name)
    assert warp_init.needs_compile(mod.k.module)
    warp_init.load_kernels([mod.k])
    err = capfd.readouterr().err
    assert err.count("wtrace: compiling Warp kernels, once, about") == 1
    assert not warp_init.needs_compile(mod.k.module)
    warp_init.load_kernels([mod.k])
    assert "compiling" not in capfd.readouterr().err



def test_python_m_wtrace_subprocess() -> None:
    env = dict(os.environ)
    env.pop("WTRACE_SCENES", None)
    p = subprocess.run(
        [sys.executable, "-m", "wtrace", "info", "bunny"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "triangles" in p.stdout and "BVH nodes" in p.stdout
    assert "CUDA" not in p.stderr  # the CPU-only driver warning is filtered out
    bad = subprocess.run(
        [sys.executable, "-m", "wtrace", "info", "nowhere.toml"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert bad.returncode == 2
    assert bad.stderr.startswith("wtrace: error:") and len(bad.stderr.splitlines()) == 1
    version = subprocess.run(
        [sys.executable, "-m", "wtrace", "--version"], cwd=REPO, env=env, capture_output=True, text=True, timeout=120
    )
    assert version.returncode == 0 and version.stdout.startswith(f"wtrace {wtrace.__version__} (warp ")
    assert version.stderr == ""


def test_png_skipped_without_gl_is_one_warning_line(monkeypatch, capsys, tmp_path) -> None:
    """Without off-screen GL the .npz is written and the skipped PNG is one warning line, exit 0."""
    import wtrace.output.gl as gl

    def broken(*a, **k):
        raise gl.RenderingUnavailable("Off-screen rendering is unavailable: test.\nSecond line.")

    monkeypatch.setattr(gl, "probe_rendering", broken)
    assert main(["coherence", "bunny", "--size", "8", "--out", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    assert cap.err.splitlines() == ["wtrace: warning: coherence map PNG skipped: Off-screen rendering is unavailable: test. Second line."]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bunny_hilbert.npz"]


@pytest.mark.parametrize("depth", [5, 8])
def test_coherence_depths_beyond_the_default_max_depth(tmp_path, capsys, depth) -> None:
    """Depths 5..8, which the API accepts with max_depth=8, can be asked for from the CLI: the same rays and hits."""
    from wtrace.study.secondary import secondary_coherence_map

    out = tmp_path / "out"
    assert main(["coherence", "conference", "--size", "12", "--depth", str(depth), "--out", str(out)]) == 0
    ref = secondary_coherence_map("conference", 12, 12, depth, max_depth=8)
    assert f"depth {depth}" in capsys.readouterr().out
    with np.load(out / f"conference_hilbert_depth{depth}.npz") as z:
        assert int(z["depth"]) == depth
        for key in ("pixel", "triangle", "same", "origins"):
            np.testing.assert_array_equal(z[key], getattr(ref, key))


@pytest.mark.parametrize("depth", ["0", "9", "x"])
def test_coherence_depth_outside_the_renderers_bounces_is_a_usage_error(capsys, depth) -> None:
    with pytest.raises(SystemExit) as e:
        main(["coherence", "bunny", "--depth", depth])
    err = capsys.readouterr().err
    assert e.value.code == 2 and len(err.splitlines()) == 1 and "1..8" in err
