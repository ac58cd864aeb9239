"""Tests for wtrace.cli: the ``wtrace`` command line, in-process and as ``python -m wtrace``."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wtrace.cli import build_parser, main
from wtrace.coherence import coherence_map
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


def test_coherence_with_strand_and_threads(capsys) -> None:
    assert main(["coherence", "office", "--size", "16", "--strand", "5", "--threads", "2"]) == 0
    out = capsys.readouterr().out
    ref = coherence_map("office", 16, 16, "scanline", strand=5)
    assert f"{ref.count} / 256 coherent" in out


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
    assert main(["table1", "--size", "32", "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    for name in ("bunny", "conference", "sibenik", "office", "sponza"):
        assert f"| {name} |" in out
        for order in ("scanline", "hilbert"):
            assert (out_dir / f"{name}_{order}.npz").is_file()
    assert (out_dir / "table1.md").is_file() and (out_dir / "table1.csv").is_file()
    assert "wrote" in out
    assert (out_dir / "table1.md").read_text().strip() in out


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
    assert "Traceback" not in cap.err
    assert argv[1] in cap.err
    assert "not found" in cap.err or "unknown bundled scene" in cap.err


def test_bad_opt_exit_2(capsys) -> None:
    assert main(["render", "bunny", "--size", "4", "4", "--opt", "bogus"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wtrace: error:") and "bogus" in err
    assert "pet" in err and "occ" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv",
    [
        ["render", "bunny", "--size", "4", "4", "--max-depth", "12"],
        ["coherence", "bunny", "--size", "0"],
        ["coherence", "bunny", "--size", "4", "--strand", "0"],
        ["render", "bunny", "--size", "4", "4", "--threads", "0"],
    ],
)
def test_bad_values_exit_2(capsys, argv) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("wtrace: error:") and "Traceback" not in err


@pytest.mark.parametrize(
    "argv",
    [[], ["frobnicate"], ["coherence", "bunny", "--order", "zigzag"], ["render", "bunny", "--size", "4"]],
)
def test_argparse_errors_exit_2(capsys, argv) -> None:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert "usage:" in capsys.readouterr().err


def test_help_lists_commands(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("info", "coherence", "table1", "render"):
        assert cmd in out


def test_python_m_wtrace_subprocess() -> None:
    env = dict(os.environ)
    env.pop("WTRACE_SCENES", None)
    p = subprocess.run(
        [sys.executable, "-m", "wtrace", "info", "bunny"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "triangles" in p.stdout and "BVH nodes" in p.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "wtrace", "info", "nowhere.toml"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert bad.returncode == 2
    assert "wtrace: error:" in bad.stderr and "Traceback" not in bad.stderr
