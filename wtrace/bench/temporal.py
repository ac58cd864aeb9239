"""The ``temporal`` sweep: coherence from one frame to the next along orbits, scenes x speeds x seeding.

One ``temporal`` run is one scene, one orbit speed (degrees per frame) and one
seeding (``none``: PET only; ``spatial``: the previous ray's triangle first, the
``seed`` switch; ``frame``: the pixel's triangle of the previous frame first),
traced by :func:`wtrace.frame_coherence_map`.  Its row holds the temporal and
spatial coherence and the steps per ray over the frames after the first, and
the time per frame (median of ``repeat`` passes over the path after an untimed
warm-up).
"""

from __future__ import annotations

import statistics

from .report import markdown_table

__all__ = ["SEEDINGS", "TEMPORAL_COLUMNS", "temporal_figure", "temporal_row", "temporal_sections"]

#: Seedings of a temporal run: (switches, frame_seed) of :func:`wtrace.frame_coherence_map`.
SEEDINGS: dict[str, tuple[str, bool]] = {"none": ("pet", False), "spatial": ("pet,seed", False), "frame": ("pet,seed", True)}

#: Columns of a ``temporal`` run, in order.
TEMPORAL_COLUMNS = ["scene", "triangles", "order", "optimizations", "seeding", "size", "threads", "repeat", "path_kind",
                    "step_deg", "frames", "temporal_coherence", "spatial_coherence", "steps_per_ray",
                    "seconds", "ms_per_frame"]


def temporal_row(run, scene) -> dict:
    """Measure one temporal run on ``scene`` (loaded): the row's body."""
    from ..study.temporal import camera_path, frame_coherence_map

    if run.seeding not in SEEDINGS:
        raise ValueError(f"unknown seeding {run.seeding!r}; valid: {', '.join(SEEDINGS)}")
    opts, frame_seed = SEEDINGS[run.seeding]
    path = camera_path(scene, "orbit", run.frames, run.step)

    def once():
        return frame_coherence_map(scene, path, run.size, run.size, run.order, threads=run.threads,
                                   optimizations=opts, frame_seed=frame_seed)

    r = once()  # warm-up: compile or cache load, uploads
    times = []
    for _ in range(max(1, run.repeat)):
        r = once()
        times.append(r.seconds)
    seconds = statistics.median(times)
    later = slice(1, None) if r.frames > 1 else slice(None)
    return {"scene": scene.name, "triangles": scene.triangle_count, "order": run.order, "optimizations": r.switches,
            "seeding": run.seeding, "size": run.size, "threads": run.threads, "repeat": run.repeat,
            "path_kind": "orbit", "step_deg": run.step, "frames": run.frames,
            "temporal_coherence": r.temporal_mean, "spatial_coherence": float(r.spatial[later].mean()),
            "steps_per_ray": float(r.steps[later].mean()), "seconds": seconds,
            "ms_per_frame": 1000.0 * seconds / r.frames}


def _rows(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r.get("run_kind") == "temporal"]


def temporal_sections(rows: list[dict], cfg: dict) -> list[str]:
    """The sweep's table: per scene and speed, the coherence and, per seeding, steps per ray and ms per frame."""
    rows = _rows(rows)
    seedings = [s for s in SEEDINGS if any(r["seeding"] == s for r in rows)]
    by: dict[tuple, dict] = {}
    for r in rows:
        by.setdefault((r["scene"], float(r["step_deg"]), r["size"], r["order"]), {})[r["seeding"]] = r
    body = []
    for (scene, step, size, order), runs in sorted(by.items()):
        first = next(iter(runs.values()))
        line = [scene, size, order, step, float(first["temporal_coherence"]), float(first["spatial_coherence"])]
        for s in seedings:
            got = runs.get(s)
            line += [float(got["steps_per_ray"]), float(got["ms_per_frame"])] if got else ["-", "-"]
        body.append(line)
    headers = ["scene", "size", "order", "deg/frame", "temporal", "spatial"]
    for s in seedings:
        headers += [f"steps/ray ({s})", f"ms/frame ({s})"]
    note = ("Temporal: pixels hitting the triangle their pixel hit in the previous frame (frames after the first); "
            "spatial: pixels hitting the previous pixel's triangle in the order. Seeding: none (PET only), "
            "spatial (the previous ray's triangle first), frame (the pixel's triangle of the previous frame first).")
    return ["## Temporal coherence along orbits", "", note, "", markdown_table(headers, body)]


def temporal_figure(rows: list[dict]):
    """Temporal and spatial coherence against orbit speed, one line per scene (log speed axis), or None."""
    rows = [r for r in _rows(rows) if r["seeding"] == "none"] or _rows(rows)
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), layout="constrained")
    for k, scene in enumerate(sorted({r["scene"] for r in rows})):
        mine = sorted((r for r in rows if r["scene"] == scene), key=lambda r: float(r["step_deg"]))
        x = [float(r["step_deg"]) for r in mine]
        color = f"C{k}"
        ax.plot(x, [float(r["temporal_coherence"]) for r in mine], "o-", color=color, label=f"{scene} temporal")
        ax.plot(x, [float(r["spatial_coherence"]) for r in mine], "s--", color=color, alpha=0.6, label=f"{scene} spatial")
    ax.set_xscale("log")
    ax.set_xlabel("orbit speed, degrees per frame")
    ax.set_ylabel("coherent pixels (fraction)")
    ax.set_ylim(0, 1)
    ax.grid(which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("temporal (same pixel, previous frame) vs spatial (previous pixel, same frame)", fontsize=9)
    return fig
