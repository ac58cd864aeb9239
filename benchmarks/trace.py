"""Raw ray throughput: wtrace vs Warp's mesh BVH (wp.mesh_query_ray) and Embree, plus build times.

    python -m benchmarks.trace [--scenes ...] [--size 512] [--order hilbert] [--repeat 3] [--no-big]

For each scene, on the camera's primary rays (permuted into ``--order``) and
on the shadow rays of their hits toward the first light, Mrays/s of

* wtrace ``trace`` closest hit (PET) / any-hit, and wtrace's strand kernels
  (primary: PET+seed; shadow: OCC+SET), one CPU thread;
* ``wp.mesh_query_ray`` / ``wp.mesh_query_ray_anyhit`` (``wp.Mesh``, SAH, CPU);
* Embree closest hit / occluded (embreex, one ray at a time, calling thread);

the ratios wtrace/peer, the agreement of the answers, the BVH build times
and a >= 1M-triangle build (the bunny subdivided).  Times: median of
``--repeat`` runs after a warm-up.  Same as ``wtrace bench trace``; ``--size`` and
``--order`` are this script's spellings of ``--sizes`` and ``--orders``.
"""

from __future__ import annotations

import sys

from .common import sweep_main

_SPELLINGS = {"--size": "--sizes", "--order": "--orders"}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    return sweep_main("trace", [_SPELLINGS.get(a, a) for a in argv])


if __name__ == "__main__":
    sys.exit(main())
