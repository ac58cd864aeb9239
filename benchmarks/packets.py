"""Tile-packet efficiency and the renderer's speed-up from packets and the 4-wide BVH.

    python -m benchmarks.packets [--scenes ...] [--size 512] [--repeat 3]

Per scene and tile size: rays per tile that are active when the packet visits
an interior node (from the first active ray on), interior visits per tile and
per ray, and steps per ray (box tests, leaf box tests, triangle tests spent on
each ray), for camera rays and for the shadow rays of their hits toward light
0.  Then ``trace()`` on mirror reflections of the camera rays (incoherent)
through the binary and the 4-wide BVH, and ``render(..., "all")`` against
the thesis switches, on 1 and 2 threads.  Timings: median of ``--repeat`` after a warm-up, this machine only.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import wtrace
from wtrace.device import scene_bvh
from wtrace.packets import TILE_SIZES, run_packets
from wtrace.shadows import shadow_rays

SCENES = ("bunny", "conference", "office", "sibenik", "sponza")


def median_seconds(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def efficiency_rows(names, size: int) -> list[str]:
    out = ["| scene | rays | tile | active rays / visit | visits / tile | visits / ray | steps / ray |",
           "|---|---|---:|---:|---:|---:|---:|"]
    for name in names:
        sc = wtrace.load_scene(name)
        bvh = scene_bvh(sc)
        o, d = sc.camera.rays(size, size)
        hits = wtrace.trace(bvh, o, d)
        so, sd, st = shadow_rays(sc, d, hits, 0)
        lp = np.asarray(sc.lights[0].position, np.float32)
        for tile in TILE_SIZES:
            for kind, kw in (("camera", dict(camera=sc.camera)),
                             ("shadow", dict(origins=so, directions=sd, t_max=st, light=lp, any_hit=True, occ=True))):
                _, _, _, _, work, _, tiles = run_packets(bvh, size, size, tile, **kw)
                rays = int((~np.isnan(so).any(axis=1)).sum()) if kind == "shadow" else size * size
                visits, active = tiles[:, 0].sum(), tiles[:, 1].sum()
                out.append(f"| {name} | {kind} | {tile} | {active / max(visits, 1):.1f} | {visits / len(tiles):.1f} "
                           f"| {visits / max(rays, 1):.2f} | {work.sum() / max(rays, 1):.1f} |")
    return out


def reflected_rays(sc, size: int):
    """Mirror reflections of the camera rays at their hits (origins lifted off the surface): incoherent rays."""
    o, d = sc.camera.rays(size, size)
    hits = wtrace.trace(scene_bvh(sc), o, d)
    m = hits.hit
    tri = sc.vertices[sc.faces[hits.triangle[m]]].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    dm = d[m].astype(np.float64)
    n = np.where((np.einsum("ij,ij->i", n, dm) > 0)[:, None], -n, n)
    p = o[m] + dm * hits.t[m, None]
    lo, hi = sc.bounds
    eps = 1e-4 * float(np.linalg.norm(np.asarray(hi, np.float64) - lo))
    r = dm - 2.0 * np.einsum("ij,ij->i", dm, n)[:, None] * n
    return (p + eps * n).astype(np.float32), r.astype(np.float32)


def wide_rows(names, size: int, repeat: int) -> list[str]:
    out = ["| scene | reflected rays | binary Mrays/s | 4-wide Mrays/s | 4-wide / binary | steps/ray binary / 4-wide |",
           "|---|---:|---:|---:|---:|---|"]
    for name in names:
        sc = wtrace.load_scene(name)
        bvh = scene_bvh(sc)
        o, d = reflected_rays(sc, size)
        wtrace.trace(bvh, o[:64], d[:64], optimizations="pet,wide")  # collapse + compile: not timed
        a = wtrace.trace(bvh, o, d)
        b = wtrace.trace(bvh, o, d, optimizations="pet,wide")
        assert np.array_equal(a.triangle, b.triangle)
        tb = median_seconds(lambda: wtrace.trace(bvh, o, d), repeat)
        tw = median_seconds(lambda: wtrace.trace(bvh, o, d, optimizations="pet,wide"), repeat)
        out.append(f"| {name} | {len(o):,} | {len(o) / tb / 1e6:.2f} | {len(o) / tw / 1e6:.2f} | {tb / tw:.2f}x "
                   f"| {a.steps.mean():.1f} / {b.steps.mean():.1f} |")
    return out


def render_rows(names, size: int, repeat: int) -> list[str]:
    out = ["| scene | thesis (s) | all (s) | all / thesis | all, 2 threads (s) | 2 threads / 1 |",
           "|---|---:|---:|---:|---:|---:|"]
    for name in names:
        sc = wtrace.load_scene(name)
        secs = {}
        for opt, th in (("thesis", 1), ("all", 1), ("all", 2)):
            wtrace.render(sc, 64, 64, optimizations=opt, threads=th)  # compile, BVH, wide tree: not timed
            times = [wtrace.render(sc, size, size, optimizations=opt, threads=th).seconds for _ in range(repeat)]
            secs[opt, th] = float(np.median(times))
        out.append(f"| {name} | {secs['thesis', 1]:.3f} | {secs['all', 1]:.3f} | {secs['thesis', 1] / secs['all', 1]:.2f}x "
                   f"| {secs['all', 2]:.3f} | {secs['all', 1] / secs['all', 2]:.2f}x |")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.packets", description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="+", default=list(SCENES), help="scenes (default: the five bundled)")
    p.add_argument("--size", type=int, default=512, help="image side in pixels (default 512)")
    p.add_argument("--repeat", type=int, default=3, help="timed repeats, median reported (default 3)")
    p.add_argument("--skip-render", action="store_true", help="only the packet efficiency table")
    args = p.parse_args(argv)
    print(f"## Packet efficiency, {args.size}^2\n")
    print("\n".join(efficiency_rows(args.scenes, args.size)))
    print(f"\n## 4-wide BVH on reflected rays, {args.size}^2\n")
    print("\n".join(wide_rows(args.scenes, args.size, args.repeat)))
    if not args.skip_render:
        print(f"\n## Render, {args.size}^2, Hilbert order\n")
        print("\n".join(render_rows(args.scenes, args.size, args.repeat)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
