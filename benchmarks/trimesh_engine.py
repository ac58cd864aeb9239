"""wtrace's trimesh engine against trimesh's own two, on the same rays and points in one run.

    python -m benchmarks.trimesh_engine [--rays 1000000] [--numpy-rays 1000] [--out out/trimesh_engine]

Meshes: sponza (bundled) and sponza subdivided to over a million triangles.
Rays: origins uniform in the mesh's bounds, isotropic directions; points:
uniform in the bounds.  Engines: ``wtrace.RayMeshIntersector`` on 1 and 2
threads, trimesh's Embree engine (``ray_pyembree``, embreex, one thread) and
its numpy engine (``ray_triangle``, needs rtree), which is too slow for the
full set: it runs the first ``--numpy-rays`` rays/points and its time is
scaled up to the full count (marked "scaled").  Each query runs once after a
small warm-up (compiles, BVH builds and trimesh's caches are outside the
timings).  Writes ``trimesh_engine.csv`` and ``trimesh_engine.md``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

import wtrace
from wtrace.bench.runs import subdivided_scene
from wtrace.bench.rows import cpu_model, machine_line, vector_width
from wtrace.output.io import write_text

QUERIES = ("intersects_first", "intersects_any", "intersects_id", "contains_points")


def _query(engine, name: str, o: np.ndarray, d: np.ndarray, p: np.ndarray):
    if name == "intersects_id":
        return engine.intersects_id(o, d, multiple_hits=True)
    if name == "contains_points":
        return engine.contains_points(p)
    return getattr(engine, name)(o, d)


def _timed(engine, name, o, d, p) -> tuple[float, object]:
    _query(engine, name, o[:64], d[:64], p[:64])  # warm-up: compile, build, caches
    start = time.perf_counter()
    out = _query(engine, name, o, d, p)
    return time.perf_counter() - start, out


def run(n_rays: int, n_numpy: int, seed: int = 0) -> list[dict]:
    import trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector as EmbreeEngine
    from trimesh.ray.ray_triangle import RayMeshIntersector as NumpyEngine

    rows = []
    base = wtrace.load_scene("sponza")
    for scene in (base, subdivided_scene(base, 1_000_000)):
        mesh = trimesh.Trimesh(np.asarray(scene.vertices, np.float64), scene.faces, process=False)
        rng = np.random.default_rng(seed)
        lo, hi = mesh.bounds
        o = rng.uniform(lo, hi, (n_rays, 3))
        d = rng.normal(size=(n_rays, 3))
        p = rng.uniform(lo, hi, (n_rays, 3))
        engines = {
            "wtrace (1 thread)": (wtrace.RayMeshIntersector(mesh), n_rays),
            "wtrace (2 threads)": (wtrace.RayMeshIntersector(mesh, threads=2), n_rays),
            "trimesh embree": (EmbreeEngine(mesh), n_rays),
            "trimesh numpy": (NumpyEngine(mesh), min(n_numpy, n_rays)),
        }
        for query in QUERIES:
            results = {}
            for label, (engine, n) in engines.items():
                seconds, out = _timed(engine, query, o[:n], d[:n], p[:n])
                results[label] = out
                rows.append(dict(mesh=scene.name, triangles=len(scene.faces), query=query, engine=label,
                                 measured=n, seconds=seconds, full_seconds=seconds * n_rays / n,
                                 scaled=n < n_rays))
                print(f"{scene.name:12s} {query:17s} {label:20s} {seconds:8.3f} s on {n} rays", flush=True)
            ours, embree = results["wtrace (1 thread)"], results["trimesh embree"]
            agree = _agreement(query, ours, embree, n_rays)
            for r in rows[-len(engines):]:
                r["agree_with_embree"] = agree
    return rows


def _agreement(query: str, ours, theirs, n: int) -> float:
    """Fraction of rays (points) where wtrace and trimesh's Embree engine give the same answer (hit counts for all hits)."""
    if query == "intersects_id":
        a = np.bincount(ours[1], minlength=n)
        b = np.bincount(theirs[1], minlength=n)
        return float(np.mean(a == b))
    return float(np.mean(np.asarray(ours) == np.asarray(theirs)))


def table(rows: list[dict]) -> str:
    n = max(r["measured"] for r in rows)
    lines = [f"| mesh | triangles | query | engine | seconds ({n:,} rays) | vs embree | vs numpy | "
             "same answer as embree |",
             "|---|---:|---|---|---:|---:|---:|---:|"]
    for r in rows:
        group = [x for x in rows if x["mesh"] == r["mesh"] and x["query"] == r["query"]]
        emb = next(x for x in group if x["engine"] == "trimesh embree")["full_seconds"]
        num = next(x for x in group if x["engine"] == "trimesh numpy")["full_seconds"]
        secs = f"{r['full_seconds']:.2f}" + (" (scaled)" if r["scaled"] else "")
        lines.append(f"| {r['mesh']} | {r['triangles']:,} | {r['query']} | {r['engine']} | {secs} | "
                     f"{emb / r['full_seconds']:.2f}x | {num / r['full_seconds']:.1f}x | {r['agree_with_embree']:.4f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rays", type=int, default=1_000_000, help="rays (and points) per query")
    parser.add_argument("--numpy-rays", type=int, default=1000, help="rays the numpy engine runs (scaled up)")
    parser.add_argument("--out", type=Path, default=Path("out/trimesh_engine"), help="folder for the CSV and Markdown")
    args = parser.parse_args(argv)
    if args.rays < 64 or args.numpy_rays < 64:
        parser.error("--rays and --numpy-rays must be at least 64")
    try:
        import rtree  # noqa: F401  (trimesh's numpy engine needs it)
    except ImportError:
        parser.error("trimesh's numpy engine needs rtree: pip install rtree")
    rows = [dict(r, cpu=cpu_model(), vector_bits=vector_width()) for r in run(args.rays, args.numpy_rays)]
    md = machine_line() + "\n\n" + table(rows)
    print(md)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "trimesh_engine.md", "# wtrace vs trimesh's ray engines\n\n" + md)
    with open(args.out / "trimesh_engine.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
