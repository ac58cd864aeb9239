"""Table 1 and its camera-pose study on a Dask cluster: :func:`table1_rows` (``wtrace table1 --poses N --workers M``).

One task per scene, each running :func:`wtrace.study.table1.table1` for that scene
on a worker (scene load, BVH build, the default view and every pose there), so
the rows -- counts, accepted poses, rejected candidates, maps -- are the serial
function's own.  Rows come back in the order of ``scenes``.
"""

from __future__ import annotations

from ..study.table1 import THESIS, Row, table1
from .runner import dask_client

__all__ = ["table1_rows"]


def _one_scene(name: str, size: int, poses: int, seed: int, threads, options: dict) -> Row:
    """The Table 1 row of one scene (a task)."""
    (row,) = table1([name], size=size, poses=poses, seed=seed, threads=threads, progress=False, **options)
    return row


def table1_rows(scenes: list[str] | None = None, size: int = 256, poses: int = 0, seed: int = 0,
                threads: int | None = 1, progress: bool | None = None, *, workers: int | None = None,
                scheduler: str | None = None, **options) -> list[Row]:
    """:func:`wtrace.study.table1.table1` with one task per scene on a Dask cluster.

    Parameters
    ----------
    scenes, size, poses, seed, threads, progress, **options
        As :func:`wtrace.study.table1.table1` (``threads`` is per task, on its worker).
    workers, scheduler
        A local cluster of ``workers`` processes or an existing cluster at
        ``scheduler``; neither: :func:`wtrace.study.table1.table1` in this process.

    Returns
    -------
    list of Row, in the order of ``scenes``.

    Raises
    ------
    wtrace.bench.BenchError
        Dask missing, ``workers`` < 1 or an unreachable scheduler (one line).
    """
    scenes = list(scenes or THESIS)
    if workers is None and not scheduler:
        return table1(scenes, size=size, poses=poses, seed=seed, threads=threads, progress=progress, **options)
    from distributed import as_completed

    from ..base.progress import bar as progress_bar

    with dask_client(workers, scheduler) as client:
        futures = [client.submit(_one_scene, name, size, poses, seed, threads, options, pure=False) for name in scenes]
        with progress_bar(len(scenes), "table1", progress, unit="scene") as bar:
            for _ in as_completed(futures):
                bar.update(1)
        return [f.result() for f in futures]
