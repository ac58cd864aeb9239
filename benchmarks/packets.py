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
import wtrace.study.coherence
from wtrace.bench.rows import machine_line, median_seconds
from wtrace.accel.device import scene_bvh
from wtrace.tracing.packets import TILE_SIZES, camera_packets, shadow_packets
from wtrace.tracing.shadows import shadow_rays

SCENES = ("bunny", "conference", "office", "sibenik", "sponza")


def shadow_frame(name: str, size: int):
    """A scene, its BVH, camera rays, and the shadow rays a render sends from their hits to light 0 (NaN: none)."""
    sc = wtrace.load_scene(name)
    bvh = scene_bvh(sc)
    o, d = sc.camera.rays(size, size)
    so, sd, st = shadow_rays(sc, d, wtrace.trace(bvh, o, d), 0)
    return sc, bvh, o, d, so, sd, st, np.asarray(sc.lights[0].position, np.float32)


def interleaved_best(fns: dict, rounds: int) -> dict:
    """Best time of each callable over ``rounds`` rounds that call each once in turn (after a warm-up).

    Interleaving and taking the minimum keeps a burst of load on a shared
    machine from landing on one variant only.
    """
    for fn in fns.values():
        fn()
    best = {k: float("inf") for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def speed_rows(names, size: int, rounds: int) -> list[str]:
    """Mrays/s of every way wtrace traces a frame's primary and shadow rays, and of Embree and wp.Mesh."""
    from wtrace.bench.peers import EmbreePeer, WarpMeshPeer
    from wtrace.tracing.packets import shadows_of, trace_camera
    from wtrace.tracing.shadows import trace_shadow_strands

    head = ["trace", "wide", "strands", "packet4", "packet8", "packet16", "packet8 counted", "wp.Mesh", "Embree"]
    out = ["| scene | rays | " + " | ".join(head) + " | packet8 / Embree | best packet / Embree | counters cost |",
           "|---|---|" + "---:|" * (len(head) + 3)]
    for name in names:
        sc, bvh, o, d, so, sd, st, lp = shadow_frame(name, size)
        ok = ~np.isnan(so).any(axis=1)
        emb, wpm = EmbreePeer(sc.vertices, sc.faces), WarpMeshPeer(sc.vertices, sc.faces)
        cam = sc.camera
        prim = {
            "trace": lambda: wtrace.trace(bvh, o, d),
            "wide": lambda: wtrace.trace(bvh, o, d, optimizations="pet,wide"),
            "strands": lambda: wtrace.study.coherence.trace_strands(bvh, o, d, len(o), pet=True, seed=True),
            **{f"packet{t}": (lambda t=t: trace_camera(bvh, cam, size, size, tile=t, counters=False))
               for t in TILE_SIZES},
            "packet8 counted": lambda: trace_camera(bvh, cam, size, size, tile=8),
            "wp.Mesh": lambda: wpm.closest(o, d),
            "Embree": lambda: emb.closest(o, d),
        }
        o2, d2, t2 = so[ok], sd[ok], st[ok]
        shad = {
            "trace": lambda: wtrace.trace(bvh, o2, d2, t2, any_hit=True),
            "wide": lambda: wtrace.trace(bvh, o2, d2, t2, any_hit=True, optimizations="pet,wide"),
            "strands": lambda: trace_shadow_strands(bvh, o2, d2, t2, optimizations="pet,occ,set"),
            **{f"packet{t}": (lambda t=t: shadows_of(bvh, so, sd, st, lp, size, size, t, True, 1, counters=False))
               for t in TILE_SIZES},
            "packet8 counted": lambda: shadows_of(bvh, so, sd, st, lp, size, size, 8, True, 1),
            "wp.Mesh": lambda: wpm.anyhit(o2, d2, t2),
            "Embree": lambda: emb.occluded(o2, d2, t2),
        }
        for kind, fns, n in (("primary", prim, len(o)), ("shadow", shad, len(o2))):
            best = interleaved_best(fns, rounds)
            mr = {k: n / v / 1e6 for k, v in best.items()}
            top = max(mr[f"packet{t}"] for t in TILE_SIZES)
            out.append(f"| {name} | {kind} | " + " | ".join(f"{mr[k]:.2f}" for k in head)
                       + f" | {mr['packet8'] / mr['Embree']:.2f}x | {top / mr['Embree']:.2f}x "
                       f"| {100 * (mr['packet8'] / mr['packet8 counted'] - 1):+.0f} % |")
    return out


def efficiency_rows(names, size: int) -> list[str]:
    out = ["| scene | rays | tile | active rays / visit | visits / tile | visits / ray | steps / ray |",
           "|---|---|---:|---:|---:|---:|---:|"]
    for name in names:
        sc, bvh, o, d, so, sd, st, lp = shadow_frame(name, size)
        for tile in TILE_SIZES:
            for kind, run in (("camera", lambda: camera_packets(bvh, sc.camera, size, size, tile)),
                              ("shadow", lambda: shadow_packets(bvh, so, sd, st, lp, size, size, tile, occ=True))):
                res = run()
                work, tiles = res["work"].numpy(), res["tiles"].numpy()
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
        tb, _ = median_seconds(lambda: wtrace.trace(bvh, o, d), repeat)
        tw, _ = median_seconds(lambda: wtrace.trace(bvh, o, d, optimizations="pet,wide"), repeat)
        out.append(f"| {name} | {len(o):,} | {len(o) / tb / 1e6:.2f} | {len(o) / tw / 1e6:.2f} | {tb / tw:.2f}x "
                   f"| {a.steps.mean():.1f} / {b.steps.mean():.1f} |")
    return out


def render_rows(names, sizes, repeat: int) -> list[str]:
    """``render(..., "all")`` against the thesis switches (one thread), and both on two threads."""
    out = ["| scene | size | packets | thesis (s) | all (s) | all / thesis | thesis, 2 threads | all, 2 threads "
           "| 2 threads / 1 (thesis, all) |", "|---|---:|---|---:|---:|---:|---:|---:|---|"]
    for name in names:
        sc = wtrace.load_scene(name)
        for size in sizes:
            secs = {}
            for opt, th in (("thesis", 1), ("all", 1), ("thesis", 2), ("all", 2)):
                wtrace.render(sc, size, size, optimizations=opt, threads=th)  # compile, BVH, wide tree, probe
            for _ in range(repeat):  # interleaved, best of repeat
                for opt, th in (("thesis", 1), ("all", 1), ("thesis", 2), ("all", 2)):
                    r = wtrace.render(sc, size, size, optimizations=opt, threads=th)
                    secs[opt, th] = min(secs.get((opt, th), np.inf), r.seconds)
            packets = "yes" if wtrace.render(sc, size, size, optimizations="all").packets else "no"
            out.append(f"| {name} | {size}² | {packets} | {secs['thesis', 1]:.4f} | {secs['all', 1]:.4f} "
                       f"| {secs['thesis', 1] / secs['all', 1]:.2f}x | {secs['thesis', 2]:.4f} | {secs['all', 2]:.4f} "
                       f"| {secs['thesis', 1] / secs['thesis', 2]:.2f}x, {secs['all', 1] / secs['all', 2]:.2f}x |")
    return out


def scaling_rows(names, size: int, rounds: int) -> list[str]:
    """``trace_camera`` (8x8, no counters) on one and two threads."""
    from wtrace.tracing.packets import trace_camera

    out = ["| scene | 1 thread (Mrays/s) | 2 threads (Mrays/s) | 2 threads / 1 |", "|---|---:|---:|---:|"]
    for name in names:
        sc = wtrace.load_scene(name)
        bvh = scene_bvh(sc)
        best = interleaved_best({th: (lambda th=th: trace_camera(bvh, sc.camera, size, size, threads=th,
                                                                  counters=False)) for th in (1, 2)}, rounds)
        n = size * size / 1e6
        out.append(f"| {name} | {n / best[1]:.2f} | {n / best[2]:.2f} | {best[1] / best[2]:.2f}x |")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.packets", description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="+", default=list(SCENES), help="scenes (default: the five bundled)")
    p.add_argument("--size", type=int, default=512, help="image side in pixels (default 512)")
    p.add_argument("--repeat", type=int, default=3, help="timed repeats, median reported (default 3)")
    p.add_argument("--skip-render", action="store_true", help="only the packet efficiency table")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds of the speed table (default 5)")
    p.add_argument("--speed-only", action="store_true", help="only the speed table")
    args = p.parse_args(argv)
    print(machine_line() + "\n")
    print(f"## Mrays/s, {args.size}^2, one thread (best of {args.rounds} interleaved rounds)\n")
    print("\n".join(speed_rows(args.scenes, args.size, args.rounds)))
    if args.speed_only:
        return 0
    print(f"\n## Packet efficiency, {args.size}^2\n")
    print("\n".join(efficiency_rows(args.scenes, args.size)))
    print(f"\n## 4-wide BVH on reflected rays, {args.size}^2\n")
    print("\n".join(wide_rows(args.scenes, args.size, args.repeat)))
    if not args.skip_render:
        print(f"\n## trace_camera on two threads, {args.size}^2 (best of {args.rounds})\n")
        print("\n".join(scaling_rows(args.scenes, args.size, args.rounds)))
        print("\n## Render, Hilbert order (best of --repeat, interleaved)\n")
        print("\n".join(render_rows(args.scenes, sorted({32, 64, 128, args.size}), args.repeat)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
