"""Table 1: coherent primary rays of the five scenes at 256^2, scanline vs Hilbert, next to the thesis.

    python -m benchmarks.table1 [--sizes 256] [--out bench-out/table1]

Counts come from ``wtrace.coherence.coherence_map`` (one strand, the
sequential test); ``wtrace.table1.THESIS`` is used for the reference figures
when the package provides it.  A short render sweep (none vs all) of the same
frames is written alongside as results.csv.
"""

from __future__ import annotations

import sys

from wtrace.bench import markdown_table, run_sweep

from .common import merged, parse, write_outputs

#: Coherent pixels of 256x256 reported in the thesis: scene -> (scanline, hilbert).
THESIS = {
    "bunny": (61662, 61590),
    "conference": (53836, 54168),
    "sibenik": (38427, 40817),
    "office": (59392, 58335),
    "sponza": (44016, 45645),
}

DEFAULTS = dict(scenes=["bunny", "conference", "sibenik", "office", "sponza"], orders=["scanline", "hilbert"],
                opts=["none", "all"], sizes=[256], threads=[1], repeat=1, out="bench-out/table1")


def thesis_figures() -> dict:
    try:  # the lead's module, when present
        from wtrace.table1 import THESIS as lead

        out = {}
        for k, v in dict(lead).items():
            if isinstance(v, dict):
                out[str(k).lower()] = (int(v.get("scanline")), int(v.get("hilbert")))
            else:
                out[str(k).lower()] = (int(v[0]), int(v[1]))
        return out
    except Exception:  # noqa: BLE001 - absent or another shape: use ours
        return dict(THESIS)


def table(rows: list[dict]) -> str:
    ref = thesis_figures()
    by = {(r["scene"], r["order"], r["size"]): r for r in rows}
    body = []
    for (scene, order, size), r in sorted(by.items()):
        if order != "scanline" or (scene, "hilbert", size) not in by:
            continue
        h = by[(scene, "hilbert", size)]
        th = ref.get(scene, (float("nan"), float("nan")))
        pixels = size * size
        body.append([scene, size, r["coherence_count"], th[0] if size == 256 else "-",
                     h["coherence_count"], th[1] if size == 256 else "-",
                     h["coherence_count"] - r["coherence_count"], r["coherence_count"] / pixels,
                     h["coherence_count"] / pixels])
    return markdown_table(["scene", "size", "scanline", "thesis", "hilbert", "thesis", "hilbert - scanline",
                           "scanline frac", "hilbert frac"], body)


def main_from(overrides: dict, progress: bool = True) -> int:
    cfg = merged(DEFAULTS, overrides)
    orders = list(dict.fromkeys(["scanline", "hilbert"] + list(cfg["orders"])))
    rows = run_sweep(cfg["scenes"], orders, cfg["opts"], cfg["sizes"], cfg["threads"], cfg["repeat"], None, progress)
    t = table(rows)
    path = write_outputs(rows, cfg, "Table 1: primary-ray coherence, scanline vs Hilbert",
                         ["## Table 1 (coherent pixels; thesis figures are for 256x256)", "", t])
    print(t)
    print(f"\nwrote {path} and {path.with_name('results.csv')}")
    return 0


def main(argv=None) -> int:
    cfg, progress = parse(argv, DEFAULTS, __doc__.split("\n\n")[0])
    return main_from(cfg, progress)


if __name__ == "__main__":
    sys.exit(main())
