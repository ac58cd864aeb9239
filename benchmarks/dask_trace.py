"""Random rays on sponza: ``trace`` in one process (one thread) vs ``wtrace.dask.trace`` on local workers.

    PYTHONPATH=$PWD python -m benchmarks.dask_trace --rays 2000000 --chunk 262144 --workers 2 --repeat 3

Prints one line per timed run and a summary: the best wall time of each
(interleaved, best of ``--repeat``), the rays per second, the speed-up, and
each worker's peak resident memory next to the tree's bytes.  The cluster
time includes scheduling, making the rays on the workers (``dask.array``'s
random generator, the same rays as the one-process run) and sending the
hits back.  Answers are checked equal.  The workers run without Dask's
statistical profiler (``distributed.worker.profile.enabled``), which
slows tracing 1.5-1.8x; ``--profiler`` leaves it on.
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np


def rays(n: int, chunk: int, box, seed: int = 0):
    """(N, 3) Dask origins uniform in the box and normal directions, made on the workers."""
    import dask.array as da

    rng = da.random.default_rng(seed)
    lo, hi = (np.asarray(b, np.float64) for b in box)
    o = (rng.random((n, 3), chunks=(chunk, 3)) * (hi - lo) + lo).astype(np.float32)
    d = rng.standard_normal((n, 3), chunks=(chunk, 3)).astype(np.float32)
    return o, d


def main(argv: list[str] | None = None) -> None:
    import distributed

    import wtrace
    import wtrace.dask
    from wtrace.base.memory import process_memory, reset_peak
    from wtrace.tracing.on_dask import tree_bytes

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rays", type=int, default=2_000_000)
    p.add_argument("--chunk", type=int, default=1 << 18)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--scene", default="sponza")
    p.add_argument("--profiler", action="store_true",
                   help="leave Dask's statistical profiler on in the workers (it slows tracing ~1.5-1.8x)")
    args = p.parse_args(argv)
    import dask

    dask.config.set({"distributed.worker.profile.enabled": bool(args.profiler)})
    scene = wtrace.load_scene(args.scene)
    bvh = wtrace.build_bvh(scene.vertices, scene.faces)
    o, d = rays(args.rays, args.chunk, bvh.root_box)
    o_np, d_np = (np.asarray(a) for a in (o.compute(scheduler="sync"), d.compute(scheduler="sync")))
    wtrace.trace(bvh, o_np[:1000], d_np[:1000])  # kernels loaded
    with distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            distributed.Client(cluster) as client:
        wtrace.dask.trace(bvh, o[:1000], d[:1000]).compute(progress=False)  # tree shipped, kernels loaded
        client.run(reset_peak)
        base = client.run(lambda: process_memory()["rss"])
        best = {"one process": np.inf, f"{args.workers} workers": np.inf}
        for r in range(args.repeat):
            t0 = time.perf_counter()
            ref = wtrace.trace(bvh, o_np, d_np)
            best["one process"] = min(best["one process"], time.perf_counter() - t0)
            t0 = time.perf_counter()
            got = wtrace.dask.trace(bvh, o, d).compute(progress=False)
            best[f"{args.workers} workers"] = min(best[f"{args.workers} workers"], time.perf_counter() - t0)
            assert np.array_equal(got.triangle, ref.triangle) and np.array_equal(got.steps, ref.steps)
            print(f"repeat {r}: " + ", ".join(f"{k} {v:.3f} s" for k, v in best.items()), flush=True)
        peaks = client.run(lambda: process_memory()["peak"])
    one, many = best.values()
    print(f"{args.scene}, {args.rays} random rays, chunks of {args.chunk}: one process {one:.3f} s "
          f"({args.rays / one / 1e6:.2f} Mrays/s), {args.workers} workers {many:.3f} s "
          f"({args.rays / many / 1e6:.2f} Mrays/s): {one / many:.2f}x")
    print(f"tree {tree_bytes(bvh, False) / 2**20:.1f} MiB; worker RSS before -> peak: "
          + ", ".join(f"{base[k] / 2**20:.0f} -> {v / 2**20:.0f} MiB" for k, v in peaks.items()))


if __name__ == "__main__":
    main()
