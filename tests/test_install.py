"""A wheel built from a clean copy of the repository ships the scenes and works from any folder.

Builds with ``pip wheel`` from the tracked files only (what a clean clone
holds), checks the wheel's contents, installs it into a fresh virtual
environment that borrows this one's dependencies (warp, numpy, trimesh: no
download) and loads a bundled scene from an empty folder.  The wheel build and
an editable install of the same copy print no setuptools warning.
"""

from __future__ import annotations

import importlib.util
import os
import re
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


def _run(cmd: list[str], cwd: Path, env: dict | None = None, *, stderr: bool = False) -> str:
    """The command's stdout (and its stderr after it, with ``stderr``); it must succeed."""
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res.stdout + res.stderr if stderr else res.stdout


#: What setuptools prints when it warns: a Python warning (``...: SetuptoolsDeprecationWarning: ...``,
#: ``BuildBackendWarning``, ``InformationOnly``), the ``!!`` banner around one, or a distutils log
#: warning (``warning: build_py: ...``).  pip's own notices (``WARNING: ...``) are not setuptools'.
SETUPTOOLS_WARNING = re.compile(r"[a-z]Warning: |InformationOnly|^\s*!!\s*$|^\s*warning: ", re.M)


def _setuptools_warnings(log: str) -> list[str]:
    return [line for line in log.splitlines() if SETUPTOOLS_WARNING.search(line)]


def _build_env() -> dict:
    """This environment, without PYTHONDONTWRITEBYTECODE: under it distutils warns that it skips byte-compiling."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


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


def _borrow_this_environment(py: Path, cwd: Path) -> None:
    """Give the venv of ``py`` this environment's packages, appended after its own site-packages (a .pth)."""
    purelib = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd).strip())
    ours = [sysconfig.get_paths()["purelib"], *site.getsitepackages()]
    (purelib / "_borrowed.pth").write_text("\n".join(dict.fromkeys(ours)) + "\n")


@pytest.fixture(scope="module")
def wheel_build(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The wheel of a clean copy and everything its build printed (``pip -v``: the backend's output too)."""
    src = _clean_copy(tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-v", "-w", str(out), str(src)]
    if _can_build_here():
        cmd.insert(4, "--no-build-isolation")  # this interpreter's setuptools: no download, seconds faster
    log = _run(cmd, src, _build_env(), stderr=True)
    (whl,) = out.glob("wtrace-*.whl")
    return whl, log


@pytest.fixture(scope="module")
def wheel(wheel_build: tuple[Path, str]) -> Path:
    return wheel_build[0]


def test_wheel_build_prints_no_setuptools_warning(wheel_build: tuple[Path, str]) -> None:
    _, log = wheel_build
    assert "running build_py" in log  # the backend's output is in the log
    assert _setuptools_warnings(log) == [], log[-6000:]


def test_editable_install_prints_no_setuptools_warning(tmp_path: Path) -> None:
    """``pip install -e`` (what ``make install`` runs) of a clean copy: no warning, and the copy is what imports."""
    src = _clean_copy(tmp_path / "src")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path)
    py = venv / "bin" / "python"
    cmd = [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-v", "-e", str(src)]
    if _can_build_here():
        cmd.insert(6, "--no-build-isolation")  # the backend runs in the new venv: it sees this setuptools
        _borrow_this_environment(py, tmp_path)
    log = _run(cmd, tmp_path, _build_env(), stderr=True)
    assert "Successfully installed wtrace" in log
    assert _setuptools_warnings(log) == [], log[-6000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "WTRACE_SCENES")}
    code = "import importlib.util as u; print(u.find_spec('wtrace').origin)"
    assert Path(_run([str(py), "-c", code], tmp_path, env).strip()) == src / "wtrace" / "__init__.py"


def test_the_warning_finder_knows_what_setuptools_prints() -> None:
    """The lines setuptools wrote before (the editable finder's notice, a distutils warning), and pip's own notice."""
    editable = """  /tmp/pip-build-env/overlay/setuptools/command/editable_wheel.py:354: BuildBackendWarning: Editable installation.
  !!

          Please be careful with folders in your working directory with the same
  !!
    with strategy, WheelFile(wheel_path, "w") as wheel_obj:"""
    assert len(_setuptools_warnings(editable)) == 3
    assert _setuptools_warnings("  warning: install_lib: byte-compiling is disabled, skipping.\n  running install")
    assert _setuptools_warnings("setup.py:1: SetuptoolsDeprecationWarning: License classifiers are deprecated.")
    assert _setuptools_warnings("WARNING: Location '/opt/x' is ignored\n  running build_py\n  copying a.py") == []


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
    _borrow_this_environment(py, tmp_path)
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
