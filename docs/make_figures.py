"""Regenerate the README figures in this folder.

    .venv/bin/python docs/make_figures.py          # all figures
    .venv/bin/python docs/make_figures.py viewer   # only some: coherence, heatmap, viewer

Works headless (off-screen EGL rendering, see wtrace.gl).
"""

from __future__ import annotations

import sys
from pathlib import Path

import wtrace.gl as gl

gl.configure_headless()

DOCS = Path(__file__).resolve().parent


def coherence() -> Path:
    from wtrace import viz
    from wtrace.coherence import coherence_map

    out = DOCS / "coherence_sibenik_hilbert.png"
    viz.coherence_plot(coherence_map("sibenik", 256, 256, "hilbert"), screenshot=out).close()
    return out


def heatmap() -> Path:
    from wtrace import viz
    from wtrace.renderer import render

    out = DOCS / "heatmap_sponza_primary.png"
    results = [render("sponza", 256, 256, "hilbert", opt) for opt in ("none", "all")]
    viz.comparison_grid(results, kind="primary", screenshot=out).close()
    return out


def viewer() -> Path:
    from wtrace.viewer import Viewer

    out = DOCS / "viewer_bunny.png"
    v = Viewer("bunny", 128, 128, "hilbert", "all", panel="coherence")
    v.pick(66, 60)
    p = v.plotter(off_screen=True)
    p.screenshot(str(out))
    p.close()
    return out


FIGURES = {"coherence": coherence, "heatmap": heatmap, "viewer": viewer}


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
