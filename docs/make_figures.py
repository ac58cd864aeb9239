"""Regenerate the README figures in this folder.

    PYTHONPATH=. .venv/bin/python docs/make_figures.py          # all figures
    PYTHONPATH=. .venv/bin/python docs/make_figures.py viewer   # only some: coherence, heatmap, viewer, table1, secondary

Works headless (off-screen EGL rendering, see wtrace.output.gl).  tests/test_viz.py
redraws every figure and fails when a committed one no longer matches what the
code draws; rerun this script (and commit the PNGs) after a deliberate change.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import wtrace.output.gl as gl

gl.configure_headless()

DOCS = Path(__file__).resolve().parent


def coherence(folder: Path = DOCS) -> Path:
    """Sibenik, Hilbert order, 256 x 256, with its spheres (the README's coherence map)."""
    from wtrace.output import viz
    from wtrace.study.coherence import coherence_map

    out = Path(folder) / "coherence_sibenik_hilbert.png"
    viz.coherence_plot(coherence_map("sibenik", 256, 256, "hilbert"), screenshot=out).close()
    return out


def heatmap(folder: Path = DOCS) -> Path:
    """Sponza primary-ray steps without and with every optimization, one colour scale."""
    from wtrace.output import viz
    from wtrace.rendering.renderer import render

    out = Path(folder) / "heatmap_sponza_primary.png"
    results = [render("sponza", 256, 256, "hilbert", opt, threads=1, stats=True) for opt in ("none", "all")]
    viz.comparison_grid(results, kind="primary", screenshot=out).close()
    return out


def viewer(folder: Path = DOCS) -> Path:
    """The viewer on the bunny, coherence panel, one pixel picked."""
    import numpy as np

    from wtrace.output.png import write_png
    from wtrace.app.viewer import Viewer

    out = Path(folder) / "viewer_bunny.png"
    v = Viewer("bunny", 128, 128, "hilbert", "all", panel="coherence", threads=1)
    v.state.pick(66, 60)
    v.state.show_time = False  # the frame time changes from run to run
    p = v.plotter(off_screen=True)
    write_png(out, np.ascontiguousarray(p.screenshot(None, return_img=True)[..., :3]))
    v.close()
    return out


def table1(folder: Path = DOCS) -> Path:
    """Table 1's figure: the five bare meshes at 256 x 256, scanline beside Hilbert."""
    from wtrace.output.table1 import write_figures
    from wtrace.study.table1 import table1 as run_table1

    rows = run_table1(size=256, progress=False)
    folder = Path(folder)
    written = write_figures(rows, folder)
    for p in written:  # keep only the grid in docs/
        if p.name != "table1_grid.png":
            p.unlink()
    return folder / "table1_grid.png"


def secondary(folder: Path = DOCS) -> Path:
    """Sponza's depth-1 mirror and glass rays, 256 x 256: coherent in pixel order (left) vs sorted by direction (right)."""
    import numpy as np

    from wtrace.output import viz
    from wtrace.output.png import write_png
    from wtrace.study.secondary import secondary_coherence_map

    out = Path(folder) / "secondary_coherence_sponza.png"
    panels = []
    for sort in (None, "direction"):
        p = viz.secondary_coherence_plot(secondary_coherence_map("sponza", 256, 256, 1, sort=sort), scale=2)
        panels.append(np.ascontiguousarray(p.screenshot(None, return_img=True)[..., :3]))
        p.close()
    write_png(out, np.concatenate(panels, axis=1))
    return out


FIGURES: dict[str, Callable[..., Path]] = {"coherence": coherence, "heatmap": heatmap, "viewer": viewer, "table1": table1,
                                           "secondary": secondary}


def main(argv: list[str]) -> int:
    names = argv or list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        print(f"unknown figure(s) {unknown}; choose from {', '.join(FIGURES)}", file=sys.stderr)
        return 2
    gl.probe_rendering()
    for name in names:
        print(f"wrote {FIGURES[name]()}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
