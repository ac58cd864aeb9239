"""The package's layout: the layers hold (import-linter's contract in pyproject.toml), no module
imports itself back through others, and the module paths the README and docs name still work."""

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_layers_contract_is_kept() -> None:
    # `lint-imports` reads [tool.importlinter] of pyproject.toml; it checks every import, function-level ones too.
    lint = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run([str(lint), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"an import runs up the layers:\n{proc.stdout[-4000:]}{proc.stderr[-2000:]}"
    assert "1 kept, 0 broken" in proc.stdout


def _cycle(graph: grimp.ImportGraph) -> list[str] | None:
    """One import cycle among the graph's modules (a list that starts and ends at the same module), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(graph.modules):
        if start in state:
            continue
        path = [start]
        todo = [iter(sorted(graph.find_modules_directly_imported_by(start)))]
        state[start] = 1
        while todo:
            nxt = next(todo[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                todo.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                todo.append(iter(sorted(graph.find_modules_directly_imported_by(nxt))))
    return None


def test_no_import_cycles() -> None:
    # Every import counts, module-level and inside functions: none closes a loop.
    graph = grimp.build_graph("wtrace", cache_dir=None)
    assert Path(importlib.import_module("wtrace").__file__).parent == ROOT / "wtrace"  # the tree under test
    assert "wtrace.accel.bvh" in graph.modules
    cycle = _cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_cycle_finder_finds_a_cycle() -> None:
    graph = grimp.ImportGraph()
    for a, b in (("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d")):
        graph.add_import(importer=a, imported=b)
    assert _cycle(graph) == ["p.a", "p.b", "p.c", "p.a"]

#: Old path (documented) -> the module it now names.
MOVED = {
    "wtrace.viz": "wtrace.output.viz",
    "wtrace.cli": "wtrace.app.cli",
    "wtrace.shadows": "wtrace.tracing.shadows",
    "wtrace.limits": "wtrace.base.limits",
    "wtrace.device": "wtrace.accel.device",
}


@pytest.mark.parametrize("old, new", sorted(MOVED.items()))
def test_documented_path_is_the_moved_module(old: str, new: str) -> None:
    # The very module, not a copy of its names: patching either path patches both.
    assert importlib.import_module(old) is importlib.import_module(new)


def test_from_wtrace_import_viz_as_the_readme_does() -> None:
    from wtrace import viz
    from wtrace.output import viz as moved

    assert viz is moved


def test_scene_package_keeps_the_names_of_the_old_module() -> None:
    from wtrace.scene import Light, Material, Scene, SceneError, list_scenes, load_mesh, load_scene  # noqa: F401
    from wtrace.scene.loading import load_scene as loading_load_scene

    assert load_scene is loading_load_scene


def test_the_wheel_lists_every_subpackage_and_the_scenes() -> None:
    """``pyproject.toml`` names the packages one by one: none may be missing; the scenes are the top-level folder."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {"wtrace"} | {f"wtrace.{p.parent.name}" for p in (root / "wtrace").glob("*/__init__.py")}
    assert set(cfg["packages"]) == found
    assert not (root / "wtrace" / "scenes").exists()
    assert sorted(p.name for p in (root / "scenes").glob("*.toml")) == [
        f"{n}.toml" for n in ("bunny", "conference", "office", "sibenik", "sponza")]


def test_warp_is_configured_in_one_place() -> None:
    """Only ``wtrace/base/warp_init.py`` sets ``wp.config``; no other module edits it on import."""
    edits = [str(p.relative_to(ROOT)) for p in sorted((ROOT / "wtrace").rglob("*.py"))
             if p.name != "warp_init.py" and re.search(r"\bw(?:arp|p)\.config\.\w+\s*=", p.read_text())]
    assert edits == []


def test_every_kernel_module_compiles_without_backward() -> None:
    """After ``import wtrace`` every kernel a job warms (and every kernel the package declares) sits in a
    Warp module whose options have ``enable_backward`` False: set once, before any kernel module loads."""
    import warp as wp

    import wtrace  # noqa: F401
    from wtrace.kernels import warm_list

    kernels = [k for job in ("build", "coherence", "render", "shadows", "trace") for k in warm_list(job)]
    for path in sorted((ROOT / "wtrace").rglob("*.py")):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        if "wp.kernel" in path.read_text():
            mod = importlib.import_module(name)
            kernels += [v for v in vars(mod).values() if isinstance(v, wp.Kernel)]
    assert len(kernels) > 20
    off = {k.module.name: k.module.options["enable_backward"] for k in kernels}
    assert off and not any(off.values()), sorted(m for m, on in off.items() if on)
    assert wp.config.enable_backward is False


def test_kernel_module_imported_first_still_has_no_backward() -> None:
    """A fresh interpreter that imports a kernel module directly runs ``wtrace/__init__.py`` first."""
    code = ("import wtrace.kernels.batch as b, warp as wp; k = b.trace_kernel(False); "
            "assert k.module.options['enable_backward'] is False and wp.config.enable_backward is False; print('OK')")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "OK" in proc.stdout, proc.stderr[-2000:]


def test_shared_constants_have_one_home() -> None:
    """The shadow shortening, surface offset and light grid are read from ``wtrace.base.limits``, values unchanged."""
    import numpy as np

    from wtrace.base import limits
    from wtrace.kernels import render as rk
    from wtrace.kernels import shadows as ks
    from wtrace.tracing import packets, shadows

    assert (limits.SHADOW_SHORTEN, limits.SURFACE_OFFSET, limits.LIGHT_GRID) == (1e-4, 1e-4, 1 << 15)
    assert rk.SHADOW_SHORTEN == limits.SHADOW_SHORTEN and packets.SHADOW_TMAX == float(np.float32(1.0 - 1e-4))
    assert ks.LIGHT_GRID == shadows.LIGHT_GRID == limits.LIGHT_GRID


def _ruff(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    """``ruff`` (the test extra installs it) with pyproject.toml's [tool.ruff] configuration."""
    return subprocess.run([sys.executable, "-m", "ruff", *args], cwd=ROOT, input=stdin, capture_output=True,
                          text=True, timeout=300)


def test_the_code_is_lint_clean() -> None:
    # A missing ruff fails here too (its error is shown): it is part of the test command, not optional.
    proc = _ruff("check", "--no-cache", "--output-format", "concise")
    assert proc.returncode == 0, f"ruff check found:\n{proc.stdout[-6000:]}{proc.stderr[-2000:]}"


def test_the_lint_reads_every_python_file() -> None:
    """[tool.ruff] include names the package, tests, benchmarks, docs scripts, examples and setup.py: none left out."""
    proc = _ruff("check", "--no-cache", "--show-files")
    assert proc.returncode == 0, proc.stderr[-2000:]
    seen = {Path(line.strip()).resolve() for line in proc.stdout.splitlines() if line.strip()}
    ours = {p.resolve() for folder in ("wtrace", "tests", "benchmarks") for p in (ROOT / folder).rglob("*.py")}
    ours |= {p.resolve() for p in (ROOT / "docs").glob("*.py")} | {(ROOT / "setup.py").resolve()}
    assert ours - seen == set()
    assert (ROOT / "wtrace" / "kernels" / "packets.py").resolve() in seen


def test_the_lint_flags_a_bug_and_allows_the_kernel_idioms() -> None:
    """An unused import is reported; a Warp kernel's typed local ``float(0.0)`` and loop are not."""
    kernel = ("import warp as wp\n\n\n@wp.kernel\ndef total(a: wp.array(dtype=float), out: wp.array(dtype=float)):\n"
              "    s = float(0.0)\n    for j in range(a.shape[0]):\n        s += a[j]\n    out[wp.tid()] = s\n")
    fine = _ruff("check", "--no-cache", "--stdin-filename", "wtrace/kernels/probe.py", "-", stdin=kernel)
    assert fine.returncode == 0, fine.stdout
    bad = _ruff("check", "--no-cache", "--output-format", "concise", "--stdin-filename", "wtrace/kernels/probe.py",
                "-", stdin="import os\n" + kernel)
    assert bad.returncode == 1 and "F401" in bad.stdout, bad.stdout + bad.stderr


MAX_FUNCTION_LINES = 80
MAX_CLASS_LINES = 300

#: Functions other branches are splitting now (module -> qualified names, a factory beside its nested kernel).
#: To be emptied as those branches merge; the test fails on an entry that is no longer too long.
LONG_FOR_NOW: dict[str, set[str]] = {}


def _too_long(tree: ast.AST, prefix: str = "") -> dict[str, int]:
    """Every function (nested ones too) over MAX_FUNCTION_LINES and class over MAX_CLASS_LINES: qualified name -> lines.

    A definition's lines run from its ``def``/``class`` line to its last line, docstring and nested
    definitions included."""
    found = {}
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            name = prefix + node.name
            lines = node.end_lineno - node.lineno + 1
            if lines > (MAX_CLASS_LINES if isinstance(node, ast.ClassDef) else MAX_FUNCTION_LINES):
                found[name] = lines
            found |= _too_long(node, name + ".")
        else:
            found |= _too_long(node, prefix)
    return found


def test_functions_and_classes_fit_on_a_screen() -> None:
    """No function over 80 lines and no class over 300 anywhere in the package (bar the allow-list, exactly)."""
    long = {}
    for path in sorted((ROOT / "wtrace").rglob("*.py")):
        for name, lines in _too_long(ast.parse(path.read_text(), str(path))).items():
            long[f"{path.relative_to(ROOT).as_posix()}: {name}"] = lines
    allowed = {f"{mod}: {name}" for mod, names in LONG_FOR_NOW.items() for name in names}
    over = [f"{k} ({n} lines)" for k, n in long.items() if k not in allowed]
    assert over == [], "split into named helpers:\n" + "\n".join(over)
    stale = sorted(allowed - set(long))
    assert stale == [], "short enough now, remove from LONG_FOR_NOW:\n" + "\n".join(stale)


def test_size_rule_counts_nested_definitions_and_classes() -> None:
    def factory(kernel_lines: int) -> str:
        """A factory: its ``def``, a nested kernel of ``kernel_lines`` lines, its ``return``."""
        return "def factory():\n    def kernel():\n" + "        x = 1\n" * (kernel_lines - 1) + "    return kernel\n"

    big = "class Big:\n" + "".join(f"    a{i} = {i}\n" for i in range(300))
    assert _too_long(ast.parse("def short():\n    pass\n" + factory(79) + big)) == {"factory": 81, "Big": 301}
    assert _too_long(ast.parse(factory(81))) == {"factory": 83, "factory.kernel": 81}
    assert _too_long(ast.parse(factory(78) + "class Small:\n    pass\n")) == {}
