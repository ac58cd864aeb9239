"""Scaling: image size, triangle count and threads.

    python -m benchmarks.scaling [--scenes sponza] [--sizes 128 256 512 1024 2048] [--repeat 1]

* resolution: one scene (default sponza), sizes 128^2..2048^2, Hilbert, all;
* triangles: the bunny subdivided 0-4 times (72k to 18.4M triangles): builds on 1 and all
  threads, bytes per triangle, and 512^2 primary Mrays/s of wtrace, wp.Mesh and Embree;
* threads: 1 vs 2 at 512^2 (target: 2 threads >= 1.8x one).

Time and steps per ray of each kind vs the varied quantity.
"""

from __future__ import annotations

import sys

from .common import sweep_main


def main(argv: list[str] | None = None) -> int:
    return sweep_main("scaling", argv)


if __name__ == "__main__":
    sys.exit(main())
