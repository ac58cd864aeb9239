"""Table 1 and its camera-pose study as Dask tasks: :func:`table1_rows` (``wtrace table1 --poses N --workers M``).

The same rows as :func:`wtrace.table1.table1`, computed as one task per scene
(the default camera's scanline and Hilbert maps) and one task per candidate
pose.  Candidates are drawn exactly as the serial study draws them (the first
``5 * poses`` of :func:`~wtrace.table1.jittered_poses` with the seed) and
submitted in waves, each wave as many as poses are still missing, so the
accepted poses, the rejected count and every figure equal the serial study's.
"""

from __future__ import annotations

from ..table1 import THESIS, Row, degenerate_view, gain, jittered_poses, table1
from .runner import dask_client

__all__ = ["table1_rows"]

_SCENES: dict = {}


def _scene(name: str):
    if name not in _SCENES:
        from ..device import scene_bvh
        from ..scene import load_scene

        _SCENES[name] = load_scene(name)
        scene_bvh(_SCENES[name])
    return _SCENES[name]


def _default_view(name: str, size: int, threads) -> Row:
    """The row of one scene with the default camera's maps and no poses (a task)."""
    from ..coherence import coherence_map

    scene = _scene(name)
    maps = {o: coherence_map(scene, size, size, o, threads=threads) for o in ("scanline", "hilbert")}
    return Row(scene=scene.name, triangles=scene.triangle_count, pixels=size * size,
               scanline=maps["scanline"].count, hilbert=maps["hilbert"].count,
               scanline_hits=maps["scanline"].hit_count, hilbert_hits=maps["hilbert"].hit_count, maps=maps)


def _candidate(name: str, size: int, seed: int, candidates: int, i: int, threads):
    """(degenerate, scanline count, Hilbert count or None) of candidate pose ``i`` (a task)."""
    from ..coherence import coherence_map

    scene = _scene(name)
    cam = jittered_poses(scene.camera, candidates, seed=seed)[i]
    scan = coherence_map(scene, size, size, "scanline", camera=cam, threads=threads)
    if degenerate_view(scan.triangle):
        return True, scan.count, None
    return False, scan.count, coherence_map(scene, size, size, "hilbert", camera=cam, threads=threads).count


def _accepted(results: dict, poses: int, candidates: int) -> tuple[list, int, bool]:
    """Walk the evaluated prefix of candidates like the serial loop: (poses, rejected, finished)."""
    out, rejected, i = [], 0, 0
    while i in results and len(out) < poses:
        degenerate, scan, hilbert = results[i]
        if degenerate:
            rejected += 1
        else:
            out.append((scan, hilbert))
        i += 1
    return out, rejected, len(out) == poses or i >= candidates


def table1_rows(scenes: list[str] | None = None, size: int = 256, poses: int = 0, seed: int = 0,
                threads: int | None = 1, progress: bool = True, *, workers: int | None = None,
                scheduler: str | None = None) -> list[Row]:
    """:func:`wtrace.table1.table1` on a Dask cluster (``workers`` local processes or ``scheduler``).

    Without either it is :func:`wtrace.table1.table1` itself.  Returns the same
    list of :class:`~wtrace.table1.Row`, maps included.
    """
    scenes = list(scenes or THESIS)
    if workers is None and not scheduler:
        return table1(scenes, size=size, poses=poses, seed=seed, threads=threads, progress=progress)
    from distributed import as_completed
    from tqdm.auto import tqdm

    candidates = 5 * poses
    with dask_client(workers, scheduler) as client, \
            tqdm(total=len(scenes) * (1 + poses), desc="table1", unit="view", disable=not progress) as bar:
        base = {name: client.submit(_default_view, name, size, threads, pure=False) for name in scenes}
        results: dict = {name: {} for name in scenes}
        submitted = {name: 0 for name in scenes}
        tag: dict = {}
        pending = as_completed()

        def submit(name: str, count: int) -> None:
            for i in range(submitted[name], min(candidates, submitted[name] + count)):
                f = client.submit(_candidate, name, size, seed, candidates, i, threads, pure=False)
                tag[f.key] = (name, i)
                pending.add(f)
            submitted[name] = min(candidates, submitted[name] + count)

        for name in scenes:
            submit(name, poses)
        for f in pending:
            name, i = tag[f.key]
            results[name][i] = f.result()
            if not results[name][i][0]:
                bar.update(1)
            got, _, finished = _accepted(results[name], poses, candidates)
            if not finished and len(results[name]) == submitted[name]:  # a wave is in: draw the missing ones
                submit(name, poses - len(got))
        rows = []
        for name in scenes:
            row = base[name].result()
            bar.update(1)
            got, row.rejected_poses, _ = _accepted(results[name], poses, candidates)
            pixels = size * size
            row.poses = [(100.0 * h / pixels, gain(s, h)) for s, h in got]
            rows.append(row)
    return rows
