"""Ablation of the coherence optimisations: steps per ray kind and time, per traversal order.

    python -m benchmarks.ablation [--scenes conference sponza] [--sizes 512] [--repeat 3]

Settings none, pet, pet+seed, occ, set, occ+set, all; orders scanline,
hilbert, morton.  No setting changes the image or the ray tree, only the
traversal work.
"""

from __future__ import annotations

import sys

from .common import sweep_main


def main(argv: list[str] | None = None) -> int:
    return sweep_main("ablation", argv)


if __name__ == "__main__":
    sys.exit(main())
