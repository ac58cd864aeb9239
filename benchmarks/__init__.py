"""Benchmark scripts of wtrace, thin wrappers over :mod:`wtrace.bench` (the package never imports these).

Each runs from the repository root and takes the ``wtrace bench`` options::

    python -m benchmarks.trace      # raw ray throughput vs wp.Mesh and Embree, build times
    python -m benchmarks.table1     # coherence counts next to the thesis figures
    python -m benchmarks.ablation   # PET / seed / OCC / SET ablation
    python -m benchmarks.peers      # same-frame primary/shadow rays vs peers, against the targets
    python -m benchmarks.scaling    # resolution, triangle count and thread scaling
    python -m benchmarks.cluster    # serial vs Dask wall time of a sweep, per-task overhead

The first five are the same as ``wtrace bench trace|table1|ablation|peers|scaling``.
"""
