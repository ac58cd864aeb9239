"""BVH build: wtrace's builder on 1 and all threads against ``wp.Mesh`` (SAH) and Embree, same meshes, one run.

    python -m benchmarks.build [--repeat 3] [--big 1000000] [--out out/build]
    python -m benchmarks.build --memory 4400000 [--out out/build]

Meshes: the five bundled scenes and sponza subdivided to ``--big`` triangles.
Columns: build seconds (best of ``--repeat``; wtrace on 1 thread and on every
core, ``wp.Mesh(bvh_constructor="sah")``, Embree upload + commit of a robust
scene through embreex when installed, and native Embree 4's default build on 1
thread and on every core where the embreex wheel's libembree4 is found), the
ratio of wtrace on every core to native Embree 4 on every core (issue 22's
build target: <= 2x), wtrace's SAH cost, and ``Bvh.nbytes`` per triangle once
the traversal arrays are made.  The tree is checked to be the same on 1 and
all threads.  Writes ``build.md``.

Native Embree 4 (:mod:`wtrace.bench.native_embree`) is the library itself
through ``ctypes``: shared (not copied) vertex / index buffers, default scene
flags and build quality, a device made with ``threads=N``; its time is new
scene + geometry + buffers + commits, the copies it shares made before.

``--memory N``: the process's memory growth for build + upload + first trace
(256x256 camera rays) of sponza subdivided to N triangles, on 1 and all
threads, each in a fresh process whose mesh is loaded (read-only, as a
``Scene`` holds it) and kernels compiled before the baseline: resident bytes
after and at the peak, per triangle, beside ``Bvh.nbytes``.  Writes ``memory.md``.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import wtrace
from wtrace.bench.native_embree import build_times, native_embree_available
from wtrace.bench.peers import EmbreePeer, WarpMeshPeer, embree_available
from wtrace.bench.rows import machine_line
from wtrace.bench.runs import subdivided_scene
from wtrace.accel.device import bvh_arrays
from wtrace.base.memory import process_memory, reset_peak
from wtrace.output.io import write_text

TREE = ("node_lo", "node_hi", "node_first", "node_count", "prim_idx")


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def _row(name: str, v: np.ndarray, f: np.ndarray, repeat: int, cores: int) -> dict:
    one_s, one = _best(lambda: wtrace.build_bvh(v, f, threads=1), repeat)
    all_s, many = _best(lambda: wtrace.build_bvh(v, f, threads=cores), repeat)
    if not all(np.array_equal(getattr(one, k), getattr(many, k)) for k in TREE):
        raise AssertionError(f"{name}: the tree depends on the thread count")
    bvh_arrays(many)
    row = {"mesh": name, "triangles": len(f), "wtrace 1 thread": one_s, f"wtrace {cores} threads": all_s,
           "wp.Mesh sah": min(WarpMeshPeer(v, f).build_seconds for _ in range(repeat)),
           "sah cost": one.sah_cost(), "B per triangle": many.nbytes / len(f)}
    if embree_available():
        row["embree"] = min(EmbreePeer(v, f).build_seconds for _ in range(repeat))
    if native_embree_available():
        row.update(_native_columns(v, f, repeat, cores, all_s))
    return row


def _native_columns(v: np.ndarray, f: np.ndarray, repeat: int, cores: int, wtrace_all_s: float) -> dict:
    """Native Embree 4's default build, best of ``repeat``, on 1 thread and on every core, and wtrace's ratio to it.

    Every core is the device's default (no ``threads=`` in its config): Embree uses all hardware threads.
    """
    one = min(build_times(v, f, repeat, threads=1))
    every = min(build_times(v, f, repeat, threads=None))
    return {"embree4 1 thread": one, "embree4 all cores": every,
            f"wtrace {cores}t / embree4 all": wtrace_all_s / every}


def _markdown(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        cells = [f"{r[k]:.3f}" if isinstance(r[k], float) else f"{r[k]:,}" if isinstance(r[k], int) else str(r[k])
                 for k in keys]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _measure_memory(path: Path, threads: int) -> dict:
    """In this fresh process: bytes per triangle grown by build + upload + first trace, after and at the peak."""
    data = np.load(path)
    v, f, o, d = (data[k].copy() for k in ("vertices", "faces", "origins", "directions"))  # arrays of their own
    v.flags.writeable = f.flags.writeable = False  # as a Scene holds them: the tree shares them
    wtrace.trace(wtrace.build_bvh(v, f[:2000], threads=threads), o, d)  # kernels compiled and loaded
    gc.collect()
    reset_peak()
    base = process_memory()["rss"]
    bvh = wtrace.build_bvh(v, f, threads=threads)
    wtrace.trace(bvh, o, d)
    now = process_memory()
    n = len(f)
    return {"triangles": n, "threads": threads, "B per triangle": (now["rss"] - base) / n,
            "peak B per triangle": (now["peak"] - base) / n, "Bvh.nbytes per triangle": bvh.nbytes / n,
            "build s": bvh.build_seconds}


def _memory_rows(triangles: int, out: Path, cores: int) -> list[dict]:
    """One fresh process per thread count over the mesh saved once to ``out``."""
    scene = subdivided_scene(wtrace.load_scene("sponza"), triangles)
    o, d = scene.camera.rays(256, 256)
    path = out / "memory_mesh.npz"
    np.savez(path, vertices=scene.vertices, faces=scene.faces, origins=o, directions=d)
    del scene
    rows = []
    for threads in sorted({1, cores}):
        cmd = [sys.executable, "-m", "benchmarks.build", "--memory-child", str(path), str(threads)]
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
        print(_markdown(rows[-1:]).splitlines()[-1], flush=True)
    path.unlink()
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--big", type=int, default=1_000_000, help="triangles of the subdivided sponza")
    p.add_argument("--out", type=Path, default=Path("out/build"))
    p.add_argument("--memory", type=int, metavar="N", help="measure memory at N triangles instead of build times")
    p.add_argument("--memory-child", nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    cores = os.cpu_count() or 1
    if args.memory_child:
        print(json.dumps(_measure_memory(Path(args.memory_child[0]), int(args.memory_child[1]))))
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    if args.memory:
        table = machine_line() + "\n\n" + _markdown(_memory_rows(args.memory, args.out, cores))
        write_text(args.out / "memory.md", "# BVH memory\n\n" + table)
        print(table)
        return 0
    meshes = {name: wtrace.load_scene(name) for name in ("bunny", "conference", "office", "sibenik", "sponza")}
    meshes[f"sponza x{args.big:,}"] = subdivided_scene(meshes["sponza"], args.big)
    wtrace.build_bvh(meshes["office"].vertices, meshes["office"].faces, threads=cores)  # compile outside the timings
    rows = []
    for name, sc in meshes.items():
        rows.append(_row(name, np.asarray(sc.vertices), np.asarray(sc.faces), args.repeat, cores))
        print(_markdown(rows[-1:]).splitlines()[-1], flush=True)
    table = machine_line() + "\n\n" + _markdown(rows)
    write_text(args.out / "build.md", "# BVH build\n\n" + table)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
