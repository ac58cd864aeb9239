"""One run of a sweep: its definition (:class:`Run`, picklable, a few strings and ints) and :func:`execute`.

:func:`execute` measures a run in the calling process -- the sweep's own
process or a Dask worker -- and returns one result row.  It loads the scene
and builds its BVH on first use, and warms each variant (scene, order,
switches, size, threads, depth) with one untimed render of exactly the timed
work, once per process: compile or cache load of its kernels, uploads and
first launches never land in a timed render, on a Dask worker as in the
sweep's own process.  Caches live for the life of the process.

Run kinds:

* ``render``: a Whitted render (``repeat`` timed renders, median), its counters
  per ray kind, the OCC hit rate and the primary-ray coherence of the order;
  with ``peers`` also the same frame traced by the wtrace variants, ``wp.Mesh``
  and Embree.
* ``frame``: raw throughput on one frame (the ``trace`` sweep): the wtrace
  variants with the thesis switches, the peers and the BVH build times.
* ``build``: BVH build times of a (subdivided) mesh.
* ``temporal``: one orbit speed and seeding of the temporal sweep (:mod:`.temporal`).
* ``mesh``: one mesh size of the scaling sweep: builds on 1 and ``threads``
  threads, bytes per triangle and primary-ray throughput of wtrace, ``wp.Mesh``
  and Embree (:mod:`.meshes`).
"""

from __future__ import annotations

import dataclasses
import statistics
from dataclasses import dataclass

import numpy as np

from ..output.files import printable
from .peers import time_build
from .rows import COUNTERS, KINDS, RENDER_COLUMNS, row_machine

__all__ = ["Run", "SceneSpec", "execute", "subdivided_scene"]


@dataclass(frozen=True)
class SceneSpec:
    """A scene a worker can load: a bundled name or a path, subdivided ``levels`` times (or to ``min_triangles``)."""

    name: str
    levels: int = 0
    min_triangles: int = 0

    @property
    def label(self) -> str:
        if self.min_triangles:
            return f"{self.name}>={self.min_triangles}"
        return f"{self.name}-l{self.levels}" if self.levels else self.name

    def load(self):
        """The ``Scene``, loaded (and subdivided) in this process."""
        from ..scene import load_scene

        scene = load_scene(self.name)
        if self.levels or self.min_triangles:
            scene = subdivided_scene(scene, self.min_triangles or 0, self.levels if not self.min_triangles else None)
        return scene


@dataclass(frozen=True)
class Run:
    """Everything a worker needs to measure one row."""

    sweep: str
    kind: str  # "render", "frame", "build", "mesh" or "temporal"
    scene: SceneSpec
    order: str = "hilbert"
    optimizations: str = "all"
    size: int = 256
    threads: int = 1
    repeat: int = 3
    max_depth: int = 4
    peers: bool = False
    group: str = ""
    step: float = 0.0  # temporal: orbit degrees per frame
    frames: int = 0  # temporal: frames of the path
    seeding: str = ""  # temporal: none, spatial or frame (wtrace.bench.temporal.SEEDINGS)

    @property
    def key(self) -> str:
        """The row key: unique within a sweep, the same every time the sweep is planned."""
        parts = [self.sweep, self.group or "-", self.kind, self.scene.label, self.order, self.optimizations,
                 f"{self.size}px", f"t{self.threads}", f"r{self.repeat}", f"d{self.max_depth}"]
        if self.peers:
            parts.append("peers")
        if self.kind == "temporal":
            parts += [f"step{self.step:g}", f"f{self.frames}", self.seeding]
        return printable("/".join(parts))  # as results.csv holds it: a file name's undecodable bytes escaped


def subdivided_scene(scene, min_triangles: int = 1_000_000, levels: int | None = None):
    """``scene`` with every triangle split in four until it has ``min_triangles`` (or ``levels`` times).

    Camera, lights and materials are kept; material ids follow their parent
    triangle (trimesh puts a face's four children at rows 4i..4i+3).
    """
    import trimesh

    from ..scene import as_scene

    scene = as_scene(scene)
    v = np.asarray(scene.vertices, np.float64)
    f = np.asarray(scene.faces, np.int64)
    mat = np.asarray(scene.material_ids, np.int32)
    done = 0
    while (levels is None and len(f) < min_triangles) or (levels is not None and done < levels):
        v, f = trimesh.remesh.subdivide(v, f)
        mat = np.repeat(mat, 4)
        done += 1
    return dataclasses.replace(
        scene,
        name=f"{scene.name}-x{4 ** done}" if done else scene.name,
        vertices=np.ascontiguousarray(v, np.float32),
        faces=np.ascontiguousarray(f, np.int32),
        material_ids=mat,
        mesh_triangles=len(f),
    )


# ------------------------------------------------------- per-process state
_SCENES: dict = {}
_WARM: set = set()
_COHERENCE: dict = {}
_FRAMES: dict = {}
_PEER_FIGS: dict = {}


def _scene(spec: SceneSpec):
    """The scene of ``spec`` with its BVH, built once per process after a warm-up build."""
    if spec not in _SCENES:
        from ..accel.bvh import build_bvh
        from ..accel.device import scene_bvh

        if "build" not in _WARM:  # compile / load the build kernel before the first timed build
            build_bvh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]], np.int32))
            _WARM.add("build")
        scene = spec.load()
        scene_bvh(scene)
        _SCENES[spec] = scene
    return _SCENES[spec]


def clear_caches() -> None:
    """Forget this process's scenes, frames and warm-ups (tests, long-lived workers)."""
    for c in (_SCENES, _WARM, _COHERENCE, _FRAMES, _PEER_FIGS):
        c.clear()


def _worker() -> tuple[str, int]:
    """(name, threads) of the Dask worker running this task, or ("local", 1)."""
    try:
        from distributed import get_worker

        w = get_worker()
    except (ImportError, ValueError):
        return "local", 1
    return f"{w.name}@{w.address}", int(w.state.nthreads)


def execute(run: Run, sweep_id: str = "") -> dict:
    """Measure ``run`` in this process; one row (meta columns first)."""
    name, nthreads = _worker()
    row = {"sweep": run.sweep, "sweep_id": sweep_id, "row_key": run.key, "run_kind": run.kind, "group": run.group}
    if run.kind == "render":
        body = _render_row(run)
    elif run.kind == "frame":
        body = _frame_row(run)
    elif run.kind == "build":
        body = _build_row(run)
    elif run.kind == "mesh":
        from .meshes import mesh_row

        body = mesh_row(run.scene.load(), run.size, run.order, run.repeat, run.threads)  # not cached: big
    elif run.kind == "temporal":
        from .temporal import temporal_row

        body = temporal_row(run, _scene(run.scene))
    else:
        raise ValueError(f"unknown run kind {run.kind!r}")
    row.update(row_machine(name, nthreads))
    row.update(body)
    return row


def _render_row(run: Run) -> dict:
    from ..study.coherence import coherence_map
    from ..accel.device import scene_bvh
    from ..rendering.renderer import render

    sc = _scene(run.scene)
    bvh = scene_bvh(sc)

    def once():
        return render(sc, run.size, run.size, run.order, run.optimizations, run.max_depth, threads=run.threads, stats=True)

    variant = ("render", run.scene, run.order, run.optimizations, run.size, run.threads, run.max_depth)
    if variant not in _WARM:  # this variant's kernels (compile or cache load), uploads, first launch: not timed
        once()
        _WARM.add(variant)
    times = []
    for _ in range(max(1, run.repeat)):
        r = once()
        times.append(r.seconds)
    st = r.stats
    key = (run.scene, run.order, run.size)
    if key not in _COHERENCE:
        _COHERENCE[key] = coherence_map(sc, run.size, run.size, run.order)
    cm = _COHERENCE[key]
    seconds = statistics.median(times)
    row = {
        "scene": sc.name, "triangles": sc.triangle_count, "order": run.order, "optimizations": r.optimizations,
        "size": run.size, "width": run.size, "height": run.size, "threads": run.threads, "repeat": run.repeat,
        "max_depth": run.max_depth,
    }
    for k in KINDS:
        row[f"{k}_rays"] = st[f"{k}_rays"]
        for c in COUNTERS:
            row[f"{k}_{c}"] = st[f"{k}_{c}"]
        row[f"{k}_steps_per_ray"] = st[f"{k}_steps"] / st[f"{k}_rays"] if st[f"{k}_rays"] else 0.0
    row.update(
        rays=st["rays"], occ_hits=st["occ_hits"], occ_hit_rate=st["occ_hit_rate"],
        coherence_count=cm.count, coherence_hit_count=cm.hit_count, coherence_fraction=cm.fraction,
        seconds=seconds, seconds_min=min(times), seconds_max=max(times),
        mrays_per_s=st["rays"] / seconds / 1e6 if seconds > 0 else float("nan"),
        build_seconds=bvh.build_seconds,
    )
    if set(row) != set(RENDER_COLUMNS):  # the CSV header is written before any row exists
        raise RuntimeError("render row and RENDER_COLUMNS disagree")
    if run.peers:
        from .frames import make_frame, measure_peers, measure_wtrace

        if key not in _FRAMES:
            _FRAMES[key] = make_frame(sc, run.size, run.size, run.order)
            _PEER_FIGS[key] = measure_peers(_FRAMES[key], run.repeat)
        row.update(_PEER_FIGS[key])
        row.update(measure_wtrace(_FRAMES[key], run.repeat, run.optimizations, run.threads))
    return row


#: Columns of a ``frame`` run before the frame columns.
FRAME_HEAD = ["scene", "triangles", "order", "optimizations", "size", "threads", "repeat", "primary_rays", "shadow_rays"]
#: Columns of a ``build`` run.
BUILD_COLUMNS = ["scene", "triangles", "repeat", "wtrace_build_s", "wtrace_build2_s", "warp_mesh_build_s", "embree_build_s",
                 "embree_native_build_s"]


def _frame_row(run: Run) -> dict:
    from .frames import make_frame, measure_peers, measure_wtrace

    sc = _scene(run.scene)
    frame = make_frame(sc, run.size, run.size, run.order)
    row = {"scene": sc.name, "triangles": sc.triangle_count, "order": run.order, "optimizations": run.optimizations,
           "size": run.size, "threads": run.threads, "repeat": run.repeat,
           "primary_rays": frame.primary_rays, "shadow_rays": frame.shadow_rays}
    row.update(measure_wtrace(frame, run.repeat, run.optimizations, run.threads))
    row.update(measure_peers(frame, run.repeat))
    return row


def _build_row(run: Run) -> dict:
    sc = run.scene.load()  # not cached: a big mesh, built only to be timed
    builds, _, _ = time_build(sc.vertices, sc.faces, run.repeat)
    return {"scene": sc.name, "triangles": sc.triangle_count, "repeat": run.repeat, **builds}


def empty_task(i: int = 0) -> int:
    """A task that does nothing (the cluster path's round-trip overhead)."""
    return i
