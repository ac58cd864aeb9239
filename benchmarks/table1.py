"""Table 1: coherent primary rays of the five scenes at 256^2, scanline vs Hilbert, next to the thesis.

    python -m benchmarks.table1 [--sizes 256] [--out bench-out/table1]

Counts come from ``wtrace.study.coherence.coherence_map`` (one strand, the
sequential test); the thesis figures are ``wtrace.study.table1.THESIS``.  A short render sweep (none vs all) of the same
frames is written alongside as results.csv.
"""

from __future__ import annotations

import sys

from .common import sweep_main


def main(argv: list[str] | None = None) -> int:
    return sweep_main("table1", argv)


if __name__ == "__main__":
    sys.exit(main())
