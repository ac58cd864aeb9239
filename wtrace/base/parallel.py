"""Run a strand kernel on several cores.

Warp runs a CPU launch on one thread, in thread-id order.  Independent
slices of strands launched from Python threads run concurrently (Warp
releases the GIL) and give bit-identical results.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from .checks import is_int


def resolve_threads(threads: int | None) -> int:
    """``None`` means every core; otherwise an int >= 1."""
    if threads is None:
        return max(1, os.cpu_count() or 1)
    if not is_int(threads) or threads < 1:  # type: ignore[operator]
        raise ValueError(f"threads must be a positive int or None, got {threads!r}")
    return int(threads)


def check_strand(strand, n_rays: int) -> int:
    """A strand length as an int in 1..n_rays; ``ValueError`` unless a positive int."""
    if not is_int(strand) or strand < 1:
        raise ValueError(f"strand must be a positive int or None, got {strand!r}")
    return min(int(strand), n_rays)


def launch_strands(kernel, n_strands: int, inputs: list, outputs: list, threads: int, device: str = "cpu") -> None:
    """Launch ``kernel`` over ``n_strands`` strands dealt round-robin to ``threads`` launches.

    The kernel's last two inputs are ``strand_offset`` and ``strand_stride``
    (appended here): launch ``j`` runs strands ``j, j + T, j + 2T, ...`` so
    neighbouring, similarly costly strands land on different cores.
    """
    if n_strands <= 0:
        return
    slices = min(threads, n_strands) if str(device).startswith("cpu") else 1

    def run(j: int) -> None:
        wp.launch(kernel, dim=-(-(n_strands - j) // slices), inputs=inputs + [j, slices], outputs=outputs, device=device)

    if slices == 1:
        run(0)
        return
    wp.load_module(kernel.module, device=device)  # compile before threads start
    with ThreadPoolExecutor(max_workers=slices) as pool:
        list(pool.map(run, range(slices)))


def launch_chunked(kernel, n_jobs: int, scratch, inputs: list, outputs: list, threads: int,
                   chunk: int = 512, device: str = "cpu") -> None:
    """Launch ``kernel`` over ``n_jobs`` jobs dealt round-robin to ``threads``, ``chunk`` jobs per launch.

    ``scratch(dim)`` returns the per-launch scratch arrays (inserted between
    ``inputs`` and ``outputs``); each thread reuses its own, so memory stays
    bounded whatever the image size.  The kernel's inputs end with
    ``first_job, job_stride`` (appended here): launch ``m`` of thread ``j``
    runs jobs ``j + T * (m * chunk + tid)``.
    """
    if n_jobs <= 0:
        return
    slices = min(threads, n_jobs) if str(device).startswith("cpu") else 1

    def run(j: int) -> None:
        mine = -(-(n_jobs - j) // slices)
        dim = min(chunk, mine)
        work = scratch(dim)
        for start in range(0, mine, chunk):
            wp.launch(kernel, dim=min(chunk, mine - start), inputs=inputs + [j + start * slices, slices] + work,
                      outputs=outputs, device=device)

    wp.load_module(kernel.module, device=device)  # compile before threads start
    if slices == 1:
        run(0)
        return
    with ThreadPoolExecutor(max_workers=slices) as pool:
        list(pool.map(run, range(slices)))


def map_slices(fn, n: int, threads: int, device: str = "cpu", per_thread: int = 1) -> list:
    """``[fn(a, b), ...]`` over contiguous slices ``[a, b)`` of ``range(n)``, ``threads`` at once.

    For work that is split by input rows (independent rays) rather than
    strands; on a GPU device, or with one thread, it is a single ``fn(0, n)``.
    ``per_thread`` > 1 cuts ``threads * per_thread`` slices that the threads
    take in turn, so a costly stretch of rays (a camera's busy rows) is shared.
    """
    workers = max(1, min(threads, n)) if str(device).startswith("cpu") else 1
    if workers == 1:
        return [fn(0, n)]
    slices = max(1, min(workers * per_thread, n))
    cuts = np.linspace(0, n, slices + 1).astype(int)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda j: fn(int(cuts[j]), int(cuts[j + 1])), range(slices)))
