"""Primary and shadow rays of the same frames by wtrace, wp.mesh_query_ray(_anyhit) and Embree.

    python -m benchmarks.peers [--scenes ...] [--sizes 256] [--orders hilbert] [--repeat 3]

Every row's frame (camera rays in the order, shadow rays of their hits to
light 0) is traced by wtrace's strand kernels with the row's switches
(PET+seed for primary, OCC+SET for shadow rays), by Warp's mesh BVH and by
Embree; the report states each ratio and the targets (primary PET+seed >=
1.5x wp.mesh_query_ray, shadow OCC+SET >= Embree occluded).
"""

from __future__ import annotations

import sys

from .common import sweep_main


def main(argv: list[str] | None = None) -> int:
    return sweep_main("peers", argv)


if __name__ == "__main__":
    sys.exit(main())
