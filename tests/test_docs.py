"""The API reference: it builds without a warning, and every public name is documented in it.

``docs/build_api.py`` (what ``make docs`` runs) writes the pdoc reference of ``wtrace`` and
``wtrace.viz`` into a temporary folder.  Every name of ``wtrace.__all__`` and ``wtrace.viz.__all__``
must have a docstring (as pdoc reads it); a function must list each of its parameters in a numpydoc
``Parameters`` section and say what it returns in a ``Returns`` section; a class must list each
constructor argument under ``Parameters`` or ``Attributes``; and each name must have its own entry
in the built pages.
"""

from __future__ import annotations

import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pdoc.doc
import pytest

import wtrace
import wtrace.output.viz

ROOT = Path(__file__).resolve().parent.parent
MODULES = {"wtrace": wtrace, "wtrace.output.viz": wtrace.output.viz}
PAGES = {"wtrace": "wtrace.html", "wtrace.output.viz": "wtrace/output/viz.html"}

_HEADING = re.compile(r"^([A-Z][A-Za-z ]+)\n-{3,}\n", re.M)


def numpy_sections(doc: str) -> dict[str, list[str]]:
    """Section heading -> the names its entries document (an entry: an unindented ``name[, name] : ...`` line)."""
    parts = _HEADING.split(inspect.cleandoc(doc))
    out: dict[str, list[str]] = {}
    for heading, body in zip(parts[1::2], parts[2::2]):
        names = []
        for line in body.splitlines():
            if not line.strip():
                continue
            if line[0].isspace():
                continue  # an entry's description
            head = line.split(":", 1)[0] if ":" in line else line
            names += [n.strip().lstrip("*") for n in head.split(",")]
        out[heading] = names
    return out


def _problems(obj: object, docstring: str) -> list[str]:
    if not docstring.strip():
        return ["no docstring"]
    if not callable(obj):
        return []
    sections = numpy_sections(docstring)
    is_class = inspect.isclass(obj)
    if is_class and issubclass(obj, BaseException):
        return []  # an exception's argument is its message
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):  # pragma: no cover - every public callable has a signature
        return ["no signature"]
    params = [p.name for p in sig.parameters.values()
              if not p.name.startswith("_") and p.name not in ("self", "cls")
              and not (is_class and p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD))]
    documented = set(sections.get("Parameters", []))
    if is_class:
        documented |= set(sections.get("Attributes", []))
    out = []
    if params and not documented:
        out.append(f"no Parameters section for {params}")
    else:
        missing = [p for p in params if p not in documented]
        if missing:
            out.append(f"parameters not documented: {missing}")
    if not is_class and sig.return_annotation not in (None, "None", inspect.Signature.empty):
        if "Returns" not in sections and "Yields" not in sections:
            out.append("no Returns section")
    return out


CASES = [pytest.param(mod, name, id=f"{mod}.{name}") for mod, module in MODULES.items() for name in module.__all__]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("api")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "build_api.py"), str(out)], cwd=out, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "warning" not in proc.stderr.lower(), (
        f"the API reference build failed or warned (exit {proc.returncode}):\n{proc.stdout}{proc.stderr}")
    return out


def test_reference_builds_without_warnings(reference: Path) -> None:
    assert (reference / "index.html").is_file()
    for page in PAGES.values():
        assert (reference / page).stat().st_size > 10_000, page


@pytest.mark.parametrize("mod, name", CASES)
def test_public_name_is_documented(mod: str, name: str, reference: Path) -> None:
    module = MODULES[mod]
    entry = pdoc.doc.Module(module).get(name)
    assert entry is not None, f"{mod}.{name}: pdoc does not see it"
    problems = _problems(getattr(module, name), entry.docstring)
    assert not problems, f"{mod}.{name}: " + "; ".join(problems)
    page = (reference / PAGES[mod]).read_text(encoding="utf-8")
    assert f'id="{name}"' in page, f"{mod}.{name} has no entry in {PAGES[mod]}"


def test_section_parser() -> None:
    """The rule's parser on a hand-written docstring: names, grouped names, descriptions skipped."""
    doc = """One line.

    Parameters
    ----------
    a, b : int
        Two numbers; c : is not an entry.
    **kwargs
        Passed on.

    Returns
    -------
    (N, 3) float32
    """
    assert numpy_sections(doc) == {"Parameters": ["a", "b", "kwargs"], "Returns": ["(N", "3) float32"]}
    assert _problems(lambda a, b, c: 0, doc) == ["parameters not documented: ['c']"]


# --------------------------------------------------------------------------- #
# README and docs/ pages: every page reachable from the README, every link resolving
# --------------------------------------------------------------------------- #
PAGES_MD = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


@pytest.mark.parametrize("page", PAGES_MD, ids=lambda p: p.name)
def test_links_resolve(page: Path) -> None:
    for target in _LINK.findall(page.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f"{page.name}: link to {target} but {dest} does not exist"
        if anchor:
            headings = re.findall(r"^#+ (.+)$", dest.read_text(encoding="utf-8"), re.M)
            assert anchor in {_slug(h) for h in headings}, f"{page.name}: no heading for #{anchor} in {dest.name}"


def test_every_docs_page_is_linked_from_the_readme() -> None:
    linked = {(ROOT / t.partition("#")[0]).resolve() for t in _LINK.findall((ROOT / "README.md").read_text("utf-8"))}
    missing = [p.name for p in PAGES_MD[1:] if p.resolve() not in linked]
    assert not missing, f"docs pages the README does not link: {missing}"


# --------------------------------------------------------------------------- #
# The documented code: every ``python`` block of the README and usage page, run as written
# --------------------------------------------------------------------------- #
#: Pages whose Python blocks are self-contained and run as written, at the sizes they name
#: (the others read files the reader supplies: a part.stl, an out/ folder, a SLURM cluster).
RUNNABLE_MD = [ROOT / "README.md", ROOT / "docs" / "usage.md"]
_PY_BLOCK = re.compile(r"^```python\n(.*?)^```", re.M | re.S)


def python_blocks(page: Path) -> list[str]:
    """The ``python`` code blocks of a Markdown page, in order."""
    return _PY_BLOCK.findall(page.read_text(encoding="utf-8"))


@pytest.mark.parametrize("page", RUNNABLE_MD, ids=lambda p: p.name)
def test_documented_code_runs_as_written(page: Path, tmp_path: Path) -> None:
    """The page's code, unchanged (scenes, sizes, switches, thread counts), runs and draws what it says.

    The README's render is 512 x 512 sponza with ``"all"``: a frame where packets run, so its
    shadow heatmap is only drawable because the code asks for the counters it draws.
    """
    blocks = python_blocks(page)
    assert blocks, f"{page.name} has no python block"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    proc = subprocess.run([sys.executable, "-c", "\n".join(blocks)], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, f"{page.name}'s code failed:\n{proc.stdout}{proc.stderr[-3000:]}"
    from wtrace.output.viz import read_png

    for name in re.findall(r'screenshot="([^"]+)"', "\n".join(blocks)):
        pixels = read_png(tmp_path / name)
        assert len(np.unique(pixels.reshape(-1, pixels.shape[2]), axis=0)) > 16, f"{name} is (nearly) blank"


def test_python_blocks_parser() -> None:
    page = "text\n```python\na = 1\n```\n```sh\nmake\n```\n```python\nb = 2\nc = 3\n```\n"
    assert _PY_BLOCK.findall(page) == ["a = 1\n", "b = 2\nc = 3\n"]
