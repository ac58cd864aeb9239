"""A wheel built from a clean copy of the repository ships the scenes and works from any folder.

Builds with ``pip wheel`` from the tracked files only (what a clean clone
holds), checks the wheel's contents, installs it into a fresh virtual
environment that borrows this one's dependencies (warp, numpy, trimesh: no
download) and loads a bundled scene from an empty folder.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCENES = ("bunny", "conference", "office", "sibenik", "sponza")

pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, env: dict | None = None) -> str:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res.stdout


def _clean_copy(dest: Path) -> Path:
    """The repository's tracked files (a clean clone's content, uncommitted edits included)."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs a git checkout to know the tracked files")
    listed = _run(["git", "ls-files", "-z"], REPO)
    for rel in filter(None, listed.split("\0")):
        src = REPO / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def _can_build_here() -> bool:
    """This environment's setuptools builds wheels itself (>= 70.1, or with the ``wheel`` package)."""
    try:
        from importlib.metadata import version

        major, minor = (int(x) for x in version("setuptools").split(".")[:2])
    except Exception:
        return False
    return (major, minor) >= (70, 1) or (major >= 68 and importlib.util.find_spec("wheel") is not None)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = _clean_copy(tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)]
    if _can_build_here():
        cmd.insert(4, "--no-build-isolation")  # this interpreter's setuptools: no download, seconds faster
    _run(cmd, src)
    (whl,) = out.glob("wtrace-*.whl")
    return whl


def test_wheel_contains_the_scenes_license_and_typing_marker(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for scene in SCENES:
        assert f"wtrace/scenes/{scene}.toml" in names and f"wtrace/scenes/{scene}.ply" in names
    assert "wtrace/scenes/ATTRIBUTION.md" in names and "wtrace/py.typed" in names
    assert any(n.endswith(".dist-info/LICENSE") or "/licenses/LICENSE" in n for n in names), sorted(names)
    assert not any(n.startswith(("tests/", "benchmarks/", "scenes/")) for n in names)
    size = sum(i.file_size for i in zipfile.ZipFile(wheel).infolist())
    assert size > 10_000_000  # the five meshes (about 10.9 MB uncompressed)


def test_installed_wheel_loads_a_bundled_scene_from_another_folder(wheel: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path)
    py = venv / "bin" / "python"
    purelib = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path).strip())
    # Borrow this environment's dependencies (appended after the venv's own site-packages).
    ours = [sysconfig.get_paths()["purelib"], *site.getsitepackages()]
    (purelib / "_borrowed.pth").write_text("\n".join(dict.fromkeys(ours)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index", "-q", str(wheel)],
         tmp_path)  # fmt: skip
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "WTRACE_SCENES")}
    code = (
        "import wtrace, pathlib; s = wtrace.load_scene('bunny'); "
        "print(pathlib.Path(wtrace.__file__).parent); print(s.mesh_triangles, wtrace.__version__)"
    )
    where, counts = _run([str(py), "-c", code], work, env).strip().splitlines()[-2:]
    assert Path(where).is_relative_to(venv), where  # the installed copy, not this checkout
    assert counts.split()[0] == "69451"
    import tomllib

    info = _run([str(venv / "bin" / "wtrace"), "info", "bunny"], work, env)  # the README's first command
    assert "72,011" in info and str(venv) in info, info
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert counts.split()[1] == declared  # __version__ comes from the installed metadata
