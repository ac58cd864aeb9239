"""The ``wtrace`` command line: ``info``, ``coherence``, ``table1``, ``render``, ``view``, ``bench``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _scene_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="bundled scene name (bunny, conference, office, sibenik, sponza), a .toml descriptor or a mesh file")


def cmd_info(args) -> int:
    from .device import scene_bvh
    from .scene import load_scene

    t0 = time.perf_counter()
    scene = load_scene(args.scene)
    load_s = time.perf_counter() - t0
    bvh = scene_bvh(scene)
    st = bvh.stats()
    lo, hi = scene.bounds
    print(f"scene        {scene.name}  ({scene.path})")
    print(f"triangles    {scene.triangle_count:,} ({scene.mesh_triangles:,} from the mesh, {st['triangles'] - st['indexed_triangles']:,} zero-area)")
    print(f"bounds       {tuple(round(float(x), 4) for x in lo)} .. {tuple(round(float(x), 4) for x in hi)}")
    print(f"camera       eye {scene.camera.eye} target {scene.camera.target} fov {scene.camera.fov}")
    print(f"lights       {len(scene.lights)}   materials {', '.join(f'{m.name} ({m.kind})' for m in scene.materials)}")
    print(f"load         {load_s:.3f} s")
    print(f"BVH build    {st['build_seconds']:.3f} s (binned SAH, {bvh.config.bins} bins, leaf <= {bvh.config.leaf_size})")
    print(f"BVH nodes    {st['nodes']:,} ({st['leaves']:,} leaves), depth {st['depth']}, SAH cost {st['sah_cost']:.2f}")
    print(f"leaf sizes   {st['leaf_sizes']}")
    return 0


def cmd_coherence(args) -> int:
    from .coherence import coherence_map, save_maps

    r = coherence_map(args.scene, args.size, args.size, args.order, strand=args.strand, threads=args.threads)
    print(f"{r.scene} {r.order} {r.width}x{r.height}: {r.count} / {r.pixels} coherent ({100 * r.fraction:.1f}%), "
          f"{r.hit_count} counting only hits ({100 * r.hit_fraction:.1f}%), "
          f"{r.steps.mean():.1f} steps/ray, {r.seconds:.3f} s")
    if args.out:
        for p in save_maps(r, args.out):
            print(f"wrote {p}")
    return 0


def cmd_table1(args) -> int:
    from .table1 import markdown, table1, write

    t0 = time.perf_counter()
    rows = table1(size=args.size, poses=args.poses, seed=args.seed, threads=args.threads)
    print(markdown(rows))
    if args.out:
        written = write(rows, args.out)
        print(f"wrote {len(written)} files to {args.out}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_render(args) -> int:
    from .png import to_rgb_uint8, write_png
    from .renderer import render

    w, h = args.size
    r = render(args.scene, w, h, order=args.order, optimizations=args.opt, max_depth=args.max_depth,
               strand=args.strand, threads=args.threads)
    s = r.stats
    print(f"{r.scene} {w}x{h} order={r.order} opt={r.optimizations} threads={r.threads}: "
          f"{s['seconds']:.3f} s, {s['mrays_per_s']:.2f} Mrays/s, OCC hit rate {100 * s['occ_hit_rate']:.1f}%")
    print("| rays | count | nodes | leaves | tests | steps/ray |")
    print("|---|---:|---:|---:|---:|---:|")
    for kind in ("primary", "shadow", "secondary"):
        n = s[f"{kind}_rays"]
        per = s[f"{kind}_steps"] / n if n else 0.0
        print(f"| {kind} | {n:,} | {s[f'{kind}_nodes']:,} | {s[f'{kind}_leaves']:,} | {s[f'{kind}_tests']:,} | {per:.1f} |")
    if args.out:
        print(f"wrote {write_png(args.out, to_rgb_uint8(r.image))}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .orders import ORDERS

    parser = argparse.ArgumentParser(prog="wtrace", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="triangles, bounds, BVH stats and build time of a scene")
    _scene_arg(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("coherence", help="primary-ray coherence map of one scene and order")
    _scene_arg(p)
    p.add_argument("--order", default="scanline", choices=ORDERS)
    p.add_argument("--size", type=int, default=256, help="image width = height (default 256)")
    p.add_argument("--strand", type=int, default=None, help="rays per thread (default: the whole image)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="folder for the PNG map and .npz arrays")
    p.set_defaults(func=cmd_coherence)

    p = sub.add_parser("table1", help="the thesis's Table 1: five scenes, scanline vs Hilbert")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--poses", type=int, default=0, help="also trace N jittered camera poses per scene")
    p.add_argument("--seed", type=int, default=0, help="seed of the pose jitter")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="folder for table1.md, table1.csv and the maps")
    p.set_defaults(func=cmd_table1)

    p = sub.add_parser("render", help="Whitted render with the optimization switches")
    _scene_arg(p)
    p.add_argument("--size", type=int, nargs=2, default=(256, 256), metavar=("W", "H"))
    p.add_argument("--order", default="hilbert", choices=ORDERS)
    p.add_argument("--opt", default="all", help='"all", "none" or a list such as pet,seed,occ,set')
    p.add_argument("--max-depth", type=int, default=4)
    p.add_argument("--strand", type=int, default=None)
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--out", type=Path, default=None, help="PNG file for the image")
    p.set_defaults(func=cmd_render)

    for name, module, help_text in (
        ("view", "viewer", "interactive pyvista viewer (or --screenshot FILE headless)"),
        ("bench", "bench", "benchmark sweeps: CSV and Markdown report"),
    ):
        p = sub.add_parser(name, help=help_text)
        try:
            mod = __import__(f"wtrace.{module}", fromlist=["add_arguments", "run"])
        except ImportError as e:  # pragma: no cover - optional pieces
            p.set_defaults(func=lambda args, e=e: _unavailable(e))
            continue
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return parser


def _unavailable(e: Exception) -> int:
    print(f"wtrace: this command is unavailable: {e}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wtrace`` console script."""
    args = build_parser().parse_args(argv)
    from .scene import SceneError

    try:
        return int(args.func(args) or 0)
    except (SceneError, ValueError) as e:
        print(f"wtrace: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
