"""``examples/coherence_tour.ipynb`` runs from top to bottom, and is committed without outputs.

The notebook is executed with nbclient in a fresh IPython kernel (this interpreter, the worktree on
its path).  Its picture cells need headless OpenGL: where :func:`wtrace.output.gl.probe_rendering` fails
(as the viz tests skip), the notebook says so and the picture checks are skipped; everything
else must still run and print what it claims.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

from wtrace.output import gl
ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "examples" / "coherence_tour.ipynb"


def _text(cell) -> str:
    out = []
    for o in cell.get("outputs", []):
        if o.output_type == "stream":
            out.append(o.text)
        elif o.output_type in ("display_data", "execute_result"):
            out.append(o.data.get("text/markdown", "") or o.data.get("text/plain", ""))
    return "".join(out)


def test_notebook_is_committed_without_outputs() -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "the notebook has no code cells"
    assert all(not c.outputs and c.execution_count is None for c in code), "strip the outputs before committing"


@pytest.fixture(scope="module")
def executed(tmp_path_factory: pytest.TempPathFactory):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    work = tmp_path_factory.mktemp("tour")
    # The kernel is this interpreter (not whatever "python" is on PATH) and sees this checkout first.
    specs = tmp_path_factory.mktemp("kernels")
    (specs / "wtrace-tests").mkdir()
    (specs / "wtrace-tests" / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "wtrace tests", "language": "python"}))
    km = KernelManager(kernel_name="wtrace-tests", kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(specs)]))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    start = time.perf_counter()
    NotebookClient(nb, km=km, timeout=300, resources={"metadata": {"path": str(work)}}).execute(env=env)
    return nb, time.perf_counter() - start


def test_notebook_runs(executed) -> None:
    nb, seconds = executed
    text = "\n".join(_text(c) for c in nb.cells if c.cell_type == "code")
    assert "Traceback" not in text
    assert re.search(r"bunny: [\d,]+ triangles, [\d,]+ nodes", text), text
    assert re.search(r"scanline +coherent +\d+ / 3072", text) and re.search(r"hilbert +coherent +\d+ / 3072", text)
    assert "| primary | 3072 |" in text  # the render's stats table: one primary ray per pixel
    assert re.search(r"OCC hit rate [\d.]+%", text)
    sweep_rows = [line for line in text.splitlines() if re.match(r"\| (scanline|hilbert) \| (none|all) \|", line)]
    assert len(sweep_rows) == 4, text  # 2 orders x 2 switch sets
    m = re.search(r"same first hit as trace\(\) on ([\d.]+)% of the rays", text)
    assert m and float(m.group(1)) >= 99.0, text
    assert seconds < 120, f"the notebook took {seconds:.0f} s; keep its sizes small"


def test_notebook_pictures(executed) -> None:
    nb, _ = executed
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {})]
    try:
        gl.probe_rendering()
    except gl.RenderingUnavailable as exc:
        assert "pictures skipped" in _text(nb.cells[1])
        assert not images
        pytest.skip(str(exc))
    assert len(images) == 2, "the coherence map and the step heatmap"
