"""The locked test environment: requirements/test.lock covers what pyproject.toml asks for, and is what runs.

``make test``, ``make demo`` and ``.ci/run`` install the lock (exact versions, hash-checked), so a tool
released tomorrow cannot change today's verdict. These tests keep the lock honest: every package of the
library's dependencies and of each extra is locked at a version its range admits, each with hashes; the
tools that judge the code are pinned exactly in the test extra and locked at that pin; and the environment
running the suite holds the locked versions.
"""

from __future__ import annotations

import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parent.parent
LOCK = REPO / "requirements" / "test.lock"
LOCK_IN = REPO / "requirements" / "lock.in"
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())

#: The tools whose verdict is the suite's: each must be pinned to one version in the test extra.
JUDGES = {"pytest", "hypothesis", "mypy", "ruff", "import-linter", "pdoc"}

_ENTRY = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$")


def parse_lock(text: str) -> dict[str, list[tuple[str, str | None, int]]]:
    """``name -> [(version, marker or None, number of hashes)]`` from a uv / pip-compile lock with hashes."""
    entries: dict[str, list[tuple[str, str | None, int]]] = {}
    current: list | None = None
    for line in text.splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if line.startswith((" ", "\t")):
            if "--hash=" in line and current is not None:
                current[2] += 1
            continue
        m = _ENTRY.match(line)
        assert m, f"a lock line that is not 'name==version [; marker]': {line!r}"
        current = [m.group(2), m.group(3), 0]
        entries.setdefault(canonicalize_name(m.group(1)), []).append(current)  # type: ignore[arg-type]
    return {k: [tuple(e) for e in v] for k, v in entries.items()}  # type: ignore[misc]


def locked_here(entries: list[tuple[str, str | None, int]]) -> str | None:
    """The version of one locked package that applies to this interpreter and platform (None: none does)."""
    from packaging.markers import Marker

    chosen = [v for v, marker, _ in entries if marker is None or Marker(marker).evaluate()]
    assert len(chosen) <= 1, entries
    return chosen[0] if chosen else None


LOCKED = parse_lock(LOCK.read_text())


def requirements() -> list[tuple[str, Requirement]]:
    """Every requirement the project states: runtime dependencies, each extra, and the lock's own tools."""
    out = [("dependencies", Requirement(r)) for r in PYPROJECT["project"]["dependencies"]]
    for extra, reqs in PYPROJECT["project"]["optional-dependencies"].items():
        out += [(f"extra {extra}", Requirement(r)) for r in reqs]
    lines = [ln.split("#")[0].strip() for ln in LOCK_IN.read_text().splitlines()]
    out += [("requirements/lock.in", Requirement(ln)) for ln in lines if ln]
    return out


def test_lock_parser_reads_entries_markers_and_hashes() -> None:
    text = ("# header\nnumpy==2.4.6 ; python_full_version < '3.12' \\\n    --hash=sha256:aa \\\n    --hash=sha256:bb\n"
            "    # via wtrace\nruff==0.17.8 \\\n    --hash=sha256:cc\n")
    assert parse_lock(text) == {"numpy": [("2.4.6", "python_full_version < '3.12'", 2)], "ruff": [("0.17.8", None, 1)]}
    with pytest.raises(AssertionError):
        parse_lock("numpy>=2\n")


@pytest.mark.parametrize("where, req", requirements(), ids=lambda x: str(x))
def test_every_requirement_is_locked_within_its_range(where: str, req: Requirement) -> None:
    name = canonicalize_name(req.name)
    assert name in LOCKED, f"{req} ({where}) is missing from {LOCK.name}: run `make lock`"
    for version, _, hashes in LOCKED[name]:
        assert req.specifier.contains(version, prereleases=True), f"{name}=={version} is outside {req} ({where})"
        assert hashes > 0, f"{name}=={version} has no hash in the lock"
    for extra in req.extras:  # dask[distributed] -> distributed's packages are locked too
        for dep in metadata.requires(req.name) or []:
            r = Requirement(dep)
            if r.marker and r.marker.evaluate({**default_environment(), "extra": extra}) and \
                    not r.marker.evaluate({**default_environment(), "extra": ""}):
                assert canonicalize_name(r.name) in LOCKED, f"{r} (of {req}) is missing from the lock"


def test_every_locked_package_has_hashes() -> None:
    bare = [f"{n}=={v}" for n, es in LOCKED.items() for v, _, h in es if h == 0]
    assert bare == [] and len(LOCKED) > 50


def test_the_judging_tools_are_pinned_exactly_and_locked_at_the_pin() -> None:
    test_extra = {canonicalize_name(Requirement(r).name): Requirement(r)
                  for r in PYPROJECT["project"]["optional-dependencies"]["test"]}
    plugins = {n for n in test_extra if n.startswith("pytest-")}
    for name in JUDGES | plugins:
        assert name in test_extra, f"{name} is not in the test extra"
        specs = list(test_extra[name].specifier)
        assert len(specs) == 1 and specs[0].operator == "==", f"{test_extra[name]} is not one exact version"
        assert [v for v, _, _ in LOCKED[name]] == [specs[0].version], (name, LOCKED[name])


def test_this_environment_is_the_lock() -> None:
    """The suite judges with the locked tools: every locked package that applies here is installed at its version."""
    wrong = []
    for name, entries in LOCKED.items():
        want = locked_here(entries)
        if want is None:
            continue
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            have = "not installed"
        if have != want:
            wrong.append(f"{name}: {have} (locked {want})")
    assert wrong == [], f"{sys.prefix} is not the locked environment (run `make install`): " + "; ".join(wrong)


def test_the_install_paths_use_the_lock() -> None:
    """``make install`` (behind ``make test`` and ``make demo``) installs the lock hash-checked; CI runs ``make test``."""
    makefile = (REPO / "Makefile").read_text()
    recipe = makefile.split("$(VENV)/.installed:", 1)[1].split("\n\n", 1)[0]
    assert "$(LOCK)" in recipe.splitlines()[0]  # a new lock reinstalls
    assert "--require-hashes --no-deps -r $(LOCK)" in recipe
    assert "--no-deps --no-build-isolation -e ." in recipe  # nothing resolved beside the lock
    for target in ("test", "demo"):
        assert re.search(rf"^{target}: install\b", makefile, re.M), target
    assert re.search(r"^lock: ", makefile, re.M) and "--generate-hashes" in makefile
    assert "make test" in (REPO / ".ci" / "run").read_text()
    assert LOCK.read_text().splitlines()[1].strip() == "#    make lock"
