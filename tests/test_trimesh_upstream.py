"""trimesh's own ray tests, with wtrace's RayMeshIntersector standing in for both of trimesh's engines.

trimesh's ``tests/test_ray.py`` and ``tests/test_ray_upstream.py`` are not part of this repository:
they are taken at test time from the source distribution of the INSTALLED trimesh version
(``pip download trimesh==<version> --no-binary :all: --no-deps``, cached in
``$WTRACE_TRIMESH_CACHE`` or ``~/.cache/wtrace/trimesh-sdist``), put in a temporary folder next to
our own ``trimesh_upstream/generic.py`` (stand-in models) and ``trimesh_upstream/conftest.py``
(engine swap), and run by pytest in a subprocess. Without network and cache this test skips.

``WTRACE_TRIMESH_ENGINE`` (default ``wtrace``) picks the engine; ``native`` runs trimesh's own
engines, which validates the shim (it then needs trimesh's ``rtree`` dependency).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest
import trimesh

REPO = Path(__file__).resolve().parent.parent
SHIM = Path(__file__).resolve().parent / "trimesh_upstream"
UPSTREAM_FILES = ("test_ray.py", "test_ray_upstream.py")
ENGINE = os.environ.get("WTRACE_TRIMESH_ENGINE", "wtrace")


def _sdist(version: str) -> Path:
    """trimesh's sdist for ``version``: from the cache, else downloaded into it (skips when that fails)."""
    cache = Path(os.environ.get("WTRACE_TRIMESH_CACHE") or Path.home() / ".cache" / "wtrace" / "trimesh-sdist")
    path = cache / f"trimesh-{version}.tar.gz"
    if path.is_file() and tarfile.is_tarfile(path):
        return path
    cache.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", f"trimesh=={version}"]
    cmd += ["--no-binary", ":all:", "--no-deps", "--disable-pip-version-check", "-d", str(cache)]
    try:
        res = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        pytest.skip(f"pip download trimesh=={version} timed out (no network?)")
    if res.returncode != 0 or not path.is_file():
        last = (res.stderr.strip().splitlines() or ["no output"])[-1]
        pytest.skip(f"cannot download trimesh {version} sdist (no network?): {last}")
    return path


@pytest.fixture(scope="session")
def trimesh_ray_tests(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding trimesh's ray test files (installed version) next to our generic.py and conftest.py."""
    version = trimesh.__version__
    sdist = _sdist(version)
    dest = tmp_path_factory.mktemp("trimesh_ray_tests")
    with tarfile.open(sdist) as tar:
        for name in UPSTREAM_FILES:
            try:
                member = tar.extractfile(f"trimesh-{version}/tests/{name}")
            except KeyError:
                member = None
            if member is None:
                pytest.fail(f"trimesh {version} sdist has no tests/{name}")
            (dest / name).write_bytes(member.read())
    for name in ("generic.py", "conftest.py"):
        shutil.copy(SHIM / name, dest / name)
    (dest / "pytest.ini").write_text("[pytest]\n")  # keep our pyproject's options and rootdir out
    return dest


def test_trimesh_ray_tests_pass(trimesh_ray_tests: Path):
    if importlib.util.find_spec("manifold3d") is None:
        pytest.skip("manifold3d missing: trimesh's test_contains_cavity needs trimesh.boolean (pip install manifold3d)")
    sources = [(trimesh_ray_tests / name).read_text() for name in UPSTREAM_FILES]
    expected = sum(len(re.findall(r"^def test_", text, re.MULTILINE)) for text in sources)
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}
    env["WTRACE_TRIMESH_ENGINE"] = ENGINE
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    cmd = [sys.executable, "-m", "pytest", str(trimesh_ray_tests), "-q", "-p", "no:cacheprovider"]
    try:
        res = subprocess.run(
            cmd, check=False, cwd=trimesh_ray_tests, env=env, capture_output=True, text=True, timeout=600
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"trimesh's ray tests ran past 600 s:\n{exc.stdout or ''}\n{exc.stderr or ''}")
    output = f"{res.stdout}\n{res.stderr}"
    summary = (res.stdout.strip().splitlines() or [""])[-1]
    counts = {word: int(n) for n, word in re.findall(r"(\d+) (\w+)", summary) if not word.startswith("warning")}
    message = f"engine {ENGINE}: expected {expected} passed, got {summary!r} (exit {res.returncode})\n{output}"
    assert res.returncode == 0, message
    assert counts == {"passed": expected}, message
