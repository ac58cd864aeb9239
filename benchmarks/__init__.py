"""Benchmark scripts of wtrace: peers (Warp's mesh BVH, Embree), sweeps, and tables.

Each module runs on its own from the repository root::

    python -m benchmarks.trace      # raw ray throughput vs wp.Mesh and Embree, build times
    python -m benchmarks.table1     # coherence counts next to the thesis figures
    python -m benchmarks.ablation   # PET / seed / OCC / SET ablation
    python -m benchmarks.peers      # same-frame primary/shadow rays vs peers, against the targets
    python -m benchmarks.scaling    # resolution, triangle count and thread scaling

They share the sweep engine :func:`wtrace.bench.run_sweep` (also ``wtrace bench``).
"""
