"""The thesis's SET/OCC hypothesis: OCC hit rate when the cache keeps the first, the closest or the light-nearest blocker.

    python benchmarks/occ_keep.py [--size 512] [--light 0]

Per bundled scene and pixel order (switches "thesis": pet, seed, occ, set; triangle cache;
shadow rays in pixel order; one strand): the share of shadow rays OCC answers for each
``occ_keep``, beside the blocked share (the most it could answer), and the steps per shadow
ray (the "closest" and "light" policies pay one more walk per traversed blocked ray).
The tables of docs/shadow_coherence.md.
"""

from __future__ import annotations

import argparse
import sys

from wtrace.study.shadow_coherence import shadow_coherence_map

SCENES = ("bunny", "conference", "office", "sibenik", "sponza")
ORDERS = ("scanline", "hilbert")
KEEPS = ("first", "closest", "light")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--light", type=int, default=0)
    args = ap.parse_args(argv)
    print(f"{args.size}x{args.size}, light {args.light}, switches thesis, triangle cache, pixel shadow order\n")
    print("| scene | order | shadow rays | blocked | " + " | ".join(f"OCC hit: {k}" for k in KEEPS)
          + " | " + " | ".join(f"steps/ray: {k}" for k in KEEPS) + " |")
    print("|---|---|---:|---:|" + "---:|" * (2 * len(KEEPS)))
    for name in SCENES:
        for order in ORDERS:
            rs = [shadow_coherence_map(name, args.size, args.size, order, args.light, occ_keep=k) for k in KEEPS]
            r0 = rs[0]
            print(f"| {name} | {order} | {r0.rays:,} | {100 * r0.blocked_fraction:.1f}% | "
                  + " | ".join(f"{100 * r.occ_hit_rate:.1f}%" for r in rs) + " | "
                  + " | ".join(f"{r.steps_per_ray:.2f}" for r in rs) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
