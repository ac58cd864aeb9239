"""The report of a sweep: Markdown tables, the targets, machine kinds and charts.

Nothing here measures: every function reads result rows (dicts, as
:func:`wtrace.bench.rows.read_rows` returns them).  Timings are compared only
between rows of the same machine kind (:func:`~wtrace.bench.rows.machine_kind`:
CPU model, logical CPUs, Warp version); the report lists the kinds and says so.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections import Counter
from pathlib import Path

import numpy as np

from ..base.optimizations import Optimizations
from .rows import machine_info, machine_kind

__all__ = ["CHART_NAMES", "chart_figures", "charts", "markdown_table", "mesh_figure", "target_lines", "write_report"]

#: Every chart a report may draw (:func:`charts`); those a report does not draw are removed from its folder.
CHART_NAMES = ("mrays.png", "steps.png", "triangles.png", "temporal.png")


def markdown_table(headers: list[str], rows: list[list]) -> str:
    """A GitHub Markdown table; floats get 3 significant digits, NaN prints as n/a."""

    def fmt(v) -> str:
        if isinstance(v, float):
            if math.isnan(v):
                return "n/a"
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def _num(r: dict, k: str) -> float:
    v = r.get(k, "")
    return float(v) if v not in ("", None) else float("nan")


def _ratio(a: float, b: float) -> float:
    return a / b if b and not math.isnan(b) else float("nan")


def render_rows(rows: list[dict]) -> list[dict]:
    """The rows of render runs (the ones with per-ray-kind counters)."""
    return [r for r in rows if r.get("run_kind", "render") == "render"]


def _switches(r: dict) -> frozenset:
    return Optimizations.parse(str(r["optimizations"])).names


def _frame_key(r: dict) -> tuple:
    return (machine_kind(r), r["scene"], r["triangles"], r["order"], r["size"], r["threads"])


# ------------------------------------------------------------------ targets
def target_lines(rows: list[dict]) -> list[str]:
    """The targets, each stated as met or short by how much, from the measured rows.

    Primary PET+seed >= 1.5x ``wp.mesh_query_ray``; shadow OCC+SET >= Embree
    occluded (both within one row: one task, one machine); two threads >= 1.8x
    one (between rows of the same machine kind).
    """
    rows = render_rows(rows)
    lines = []
    prim = [r for r in rows if _num(r, "warp_mesh_primary_mrays") > 0 and {"pet", "seed"} <= _switches(r)]
    for r in _one_per(prim):
        lines.append(_verdict(
            f"primary PET+seed vs wp.mesh_query_ray, {r['scene']} {r['order']} {r['size']}^2: "
            f"{_num(r, 'wtrace_primary_mrays'):.3g} vs {_num(r, 'warp_mesh_primary_mrays'):.3g} Mrays/s",
            _ratio(_num(r, "wtrace_primary_mrays"), _num(r, "warp_mesh_primary_mrays")), 1.5,
        ))
    sh = [r for r in rows if _num(r, "embree_shadow_mrays") > 0 and {"occ", "set"} <= _switches(r)]
    for r in _one_per(sh):
        lines.append(_verdict(
            f"shadow OCC+SET vs Embree occluded, {r['scene']} {r['order']} {r['size']}^2: "
            f"{_num(r, 'wtrace_shadow_mrays'):.3g} vs {_num(r, 'embree_shadow_mrays'):.3g} Mrays/s",
            _ratio(_num(r, "wtrace_shadow_mrays"), _num(r, "embree_shadow_mrays")), 1.0,
        ))

    def same_run(r):
        return (machine_kind(r), r["scene"], r["triangles"], r["order"], r["optimizations"], r["size"])

    one = {same_run(r): r for r in rows if r["threads"] == 1}
    for r in rows:
        base = one.get(same_run(r)) if r["threads"] == 2 else None
        if base is None or not _num(r, "seconds"):
            continue
        lines.append(_verdict(
            f"2 threads vs 1, {r['scene']} ({r['triangles']} tris) {r['order']} {r['optimizations']} {r['size']}^2: "
            f"{_num(base, 'seconds'):.3g} s -> {_num(r, 'seconds'):.3g} s",
            _num(base, "seconds") / _num(r, "seconds"), 1.8,
        ))
    return lines


def _one_per(rows: list[dict]) -> list[dict]:
    """The row with the most switches per frame (e.g. "all" over "pet+seed")."""
    best: dict = {}
    for r in rows:
        k = _frame_key(r)
        if k not in best or len(_switches(r)) > len(_switches(best[k])):
            best[k] = r
    return list(best.values())


def _verdict(what: str, ratio: float, target: float) -> str:
    if ratio >= target:
        return f"- MET: {what}: {ratio:.2f}x (target >= {target:g}x)"
    short = (1.0 - ratio / target) * 100.0
    return f"- SHORT: {what}: {ratio:.2f}x, target >= {target:g}x; short by {short:.0f}% (needs {target / ratio:.2f}x faster)"


# ------------------------------------------------------------------- tables
def machine_lines(rows: list[dict]) -> tuple[list[str], dict]:
    """Lines naming each machine kind (M1, M2, ...) with its hosts and row count; and kind -> label."""
    kinds = Counter(machine_kind(r) for r in rows)
    labels = {k: f"M{i + 1}" for i, (k, _) in enumerate(kinds.most_common())}
    lines = []
    for k, label in labels.items():
        hosts = sorted({str(r.get("host", "?")) for r in rows if machine_kind(r) == k})
        lines.append(f"- {label}: {k}; {kinds[k]} rows; hosts {', '.join(hosts)}")
    return lines, labels


def main_table(rows: list[dict], labels: dict | None = None) -> str:
    """One line per render run: counters per ray kind, OCC hit rate, coherence, time."""
    multi = labels is not None and len(labels) > 1
    headers = (["machine"] if multi else []) + [
        "scene", "tris", "order", "opts", "size", "thr", "rays P/S/2nd", "steps/ray P", "S", "2nd",
        "OCC hit", "coherent", "s", "Mrays/s"]
    body = [([labels[machine_kind(r)]] if labels is not None and multi else []) + [
        r["scene"], r["triangles"], r["order"], r["optimizations"], r["size"], r["threads"],
        f"{r['primary_rays']}/{r['shadow_rays']}/{r['secondary_rays']}",
        _num(r, "primary_steps_per_ray"), _num(r, "shadow_steps_per_ray"), _num(r, "secondary_steps_per_ray"),
        _num(r, "occ_hit_rate"), r["coherence_count"], _num(r, "seconds"), _num(r, "mrays_per_s"),
    ] for r in rows]
    return markdown_table(headers, body)


def relative_table(rows: list[dict]) -> str | None:
    """Speed-up and step ratios of each run over ``none`` on the same frame and machine kind."""
    base = {_frame_key(r): r for r in rows if r["optimizations"] == "none"}
    body = []
    for r in rows:
        b = base.get(_frame_key(r))
        if b is None or r is b:
            continue
        body.append([r["scene"], r["order"], r["optimizations"], r["size"], r["threads"],
                     _ratio(_num(b, "seconds"), _num(r, "seconds")),
                     *(_ratio(_num(b, k), _num(r, k)) for k in ("primary_steps", "shadow_steps", "secondary_steps"))])
    if not body:
        return None
    return markdown_table(
        ["scene", "order", "opts", "size", "thr", "speed-up", "primary steps none/opt", "shadow", "secondary"], body
    )


def peer_table(rows: list[dict]) -> str | None:
    """wtrace's strand kernels vs ``wp.Mesh`` and Embree on each row's frame (ratios within the row)."""
    pr = [r for r in rows if _num(r, "warp_mesh_primary_mrays") > 0]
    if not pr:
        return None
    body = []
    for r in pr:
        wp_p, wp_s = _num(r, "warp_mesh_primary_mrays"), _num(r, "warp_mesh_shadow_mrays")
        em_p, em_s = _num(r, "embree_primary_mrays"), _num(r, "embree_shadow_mrays")
        p, s = _num(r, "wtrace_primary_mrays"), _num(r, "wtrace_shadow_mrays")
        body.append([
            r["scene"], r["order"], r["optimizations"], r["size"], r["threads"],
            p, wp_p, em_p, _ratio(p, wp_p), _ratio(p, em_p), s, wp_s, em_s, _ratio(s, wp_s), _ratio(s, em_s),
            f"{_num(r, 'warp_mesh_primary_agree'):.4f}/{_num(r, 'embree_primary_agree'):.4f}",
        ])
    return markdown_table(
        ["scene", "order", "opts", "size", "thr", "wtrace P Mrays/s", "wp.Mesh P", "Embree P",
         "wtrace/wp P", "wtrace/Embree P", "wtrace S Mrays/s", "wp.Mesh S", "Embree S",
         "wtrace/wp S", "wtrace/Embree S", "id agree wp/Embree"],
        body,
    )


def variant_table(rows: list[dict]) -> str | None:
    """Every wtrace variant of :mod:`.frames` (Mrays/s and steps per ray) on each row's frame, vs ``wp.Mesh``."""
    from .frames import PRIMARY_VARIANTS, SHADOW_VARIANTS

    pr = [r for r in rows if _num(r, "warp_mesh_primary_mrays") > 0]
    if not pr:
        return None
    headers = ["scene", "order", "opts", "size"]
    for kind, variants in (("P", PRIMARY_VARIANTS), ("S", SHADOW_VARIANTS)):
        for v in variants:
            headers += [f"{v.name} {kind} Mrays/s", "steps/ray", "/wp"]
    body = []
    for r in pr:
        line = [r["scene"], r["order"], r["optimizations"], r["size"]]
        for kind, variants in (("primary", PRIMARY_VARIANTS), ("shadow", SHADOW_VARIANTS)):
            for v in variants:
                m = _num(r, f"{v.name}_{kind}_mrays")
                line += [m, _num(r, f"{v.name}_{kind}_steps"), _ratio(m, _num(r, f"warp_mesh_{kind}_mrays"))]
        body.append(line)
    return markdown_table(headers, body)


# ------------------------------------------------------------------- charts
def _label(r: dict) -> str:
    return f"{r['scene']} {r['order']} {r['optimizations']} {r['size']}² t{r['threads']}"


def chart_figures(rows: list[dict], title: str) -> dict:
    """Matplotlib figures of throughput and steps per ray per run, by file name (nothing is drawn on screen).

    Only rows of the most common machine kind are drawn (timings of different
    machines are not compared); the throughput chart names the kind.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    rows = render_rows(rows)
    if not rows:
        return {}
    kind = Counter(machine_kind(r) for r in rows).most_common(1)[0][0]
    rows = [r for r in rows if machine_kind(r) == kind]
    labels = [_label(r) for r in rows]
    y = np.arange(len(rows))
    size = (8, 2.4 + 0.3 * len(rows))
    ylabel = "run (scene, order, switches, size, threads)"
    figs = {}

    fig, ax = plt.subplots(figsize=size, layout="constrained")
    ax.barh(y, [_num(r, "mrays_per_s") for r in rows], color="#3b6ea8")
    ax.set_title(f"{title}: render throughput\n{kind}", fontsize=10)
    ax.set_xlabel(f"Mrays/s (all ray kinds, median of {rows[0]['repeat']} renders)")
    figs["mrays.png"] = (fig, ax)

    fig, ax = plt.subplots(figsize=size, layout="constrained")
    w = 0.27
    for i, (ray_kind, color) in enumerate((("primary", "#3b6ea8"), ("shadow", "#d08c2f"), ("secondary", "#5a9e5a"))):
        ax.barh(y + (i - 1) * w, [_num(r, f"{ray_kind}_steps_per_ray") for r in rows], height=w, color=color,
                label=ray_kind)
    ax.set_title(f"{title}: steps per ray, by ray kind", fontsize=10)
    ax.set_xlabel("traversal steps per ray (interior nodes + leaves + triangle tests)")
    ax.legend(title="ray kind", fontsize=8)
    figs["steps.png"] = (fig, ax)

    for _fig, ax in figs.values():
        ax.set_yticks(y, labels, fontsize=8)
        ax.invert_yaxis()
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(axis="x", alpha=0.3)
    return {name: fig for name, (fig, _ax) in figs.items()}


#: The tracers of :func:`mesh_figure`: (label, build column, trace column, colour).
_TRACERS = [
    ("wtrace, 1 thread", "wtrace_build_s", "wtrace_primary_mrays", "#3b6ea8"),
    ("wtrace, all threads", "wtrace_build_all_s", None, "#7fa6d6"),
    ("wtrace packets (trace_camera)", None, "wtrace_packet_mrays", "#1f3f66"),
    ("wp.Mesh (SAH)", "warp_mesh_build_s", "warp_mesh_primary_mrays", "#d08c2f"),
    ("Embree (commit: all cores)", "embree_build_s", "embree_primary_mrays", "#5a9e5a"),
    ("native Embree 4 (default build: all cores)", "embree_native_build_s", None, "#2e6b2e"),
]


def mesh_rows(rows: list[dict]) -> list[dict]:
    """The rows of ``mesh`` runs (the scaling sweep's triangle count), fewest triangles first."""
    return sorted((r for r in rows if r.get("run_kind") == "mesh"), key=lambda r: int(r["triangles"]))


def mesh_figure(rows: list[dict], title: str = "BVH build and trace speed vs triangle count"):
    """Build seconds and primary Mrays/s against triangles, log-log, for wtrace, ``wp.Mesh`` and Embree (or None).

    Drawn from the ``mesh`` rows of a results CSV (:func:`~wtrace.bench.rows.read_rows`),
    those of the most common machine kind only.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    rows = mesh_rows(rows)
    if not rows:
        return None
    kind = Counter(machine_kind(r) for r in rows).most_common(1)[0][0]
    rows = [r for r in rows if machine_kind(r) == kind]
    tris = [int(r["triangles"]) for r in rows]
    fig, (build, speed) = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
    for label, bcol, tcol, color in _TRACERS:
        b = [_num(r, bcol) for r in rows] if bcol is not None else []
        if b and not all(math.isnan(x) for x in b):
            build.plot(tris, b, "o-", color=color, label=label)
        if tcol is not None:
            t = [_num(r, tcol) for r in rows]
            if not all(math.isnan(x) for x in t):
                speed.plot(tris, t, "o-", color=color, label=label.split(",")[0].split(" (")[0])
    build.set_ylabel("BVH build, seconds")
    speed.set_ylabel(f"primary rays, Mrays/s (one thread, {rows[0]['size']}² {rows[0]['order']})")
    for ax, what in ((build, "build time"), (speed, "trace speed")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))  # 0.1, 1, 10, not 10^-1 ...
        ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _pos: f"{v:g}" if f"{v:.1g}"[0] in "25" else ""))
        ax.set_xlabel("triangles")
        ax.set_title(what, fontsize=10)
        ax.grid(which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{title}\n{kind}", fontsize=10)
    return fig


def charts(rows: list[dict], out: Path, title: str, extra: dict | None = None) -> list[str]:
    """Write :func:`chart_figures` (and :func:`mesh_figure` for mesh rows, and a sweep's ``extra`` figures by file
    name) as PNGs into ``out``; the file names."""
    import matplotlib.pyplot as plt

    from ..output.io import atomic_write

    made = []
    figs = chart_figures(rows, title)
    tri = mesh_figure(rows)
    if tri is not None:
        figs["triangles.png"] = tri
    figs.update(extra or {})
    for name, fig in figs.items():
        try:
            with atomic_write(Path(out) / name) as fh:
                fig.savefig(fh, format="png", dpi=120)
        finally:
            plt.close(fig)
        made.append(name)
    return made


# ------------------------------------------------------------------- report
def write_report(rows: list[dict], out_dir, *, title: str = "wtrace benchmark sweep",
                 sections: list[str] | None = None, plots: bool = False, figures: dict | None = None) -> Path:
    """Write ``report.md``: machines, run table, speed-ups over ``none``, peers, targets, extra sections, charts
    (with ``plots``; ``figures``: a sweep's own matplotlib figures by file name).

    Charts of :data:`CHART_NAMES` this report does not draw (an earlier
    report's) are removed from ``out_dir``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    parts = [f"# {title}", ""]
    parts.append("Report written on: " + "; ".join(f"{k} {v}" for k, v in info.items()))
    parts.append("")
    kinds, labels = machine_lines(rows)
    if kinds:
        parts += ["Rows measured on these machine kinds (CPU model, logical CPUs, Warp version); timings are "
                  "compared only between rows of the same kind:", ""] + kinds + [""]
    parts.append(
        "Times are the median of the timed runs after an untimed warm-up; a Warp CPU launch runs on one "
        "thread, `threads` splits the strands over Python threads. Steps = interior nodes + leaves + "
        "triangle tests. `coherent` = pixels whose primary ray hits the same triangle as the previous "
        "pixel of the order (coherence_map, one strand)."
    )
    parts.append("")
    rr = render_rows(rows)
    if rr:
        parts += ["## Runs", "", main_table(rr, labels), ""]
        rel = relative_table(rr)
        if rel:
            parts += ["## Relative to `none` (same scene, order, size, threads and machine kind)", "", rel, ""]
        peer = peer_table(rr)
        if peer:
            parts += ["## Peers on the same frame (primary = camera rays, S = shadow rays to light 0)", "",
                      "wtrace P/S use the strand kernels with the row's switches (PET+seed for P, OCC+SET for S); "
                      "each ratio is within one row (one task on one machine).", "", peer, ""]
        tl = target_lines(rr)
        if tl:
            parts += ["## Targets", ""] + tl + [""]
    for s in sections or []:
        parts += [s, ""]
    made: list[str] = []
    if plots and (rr or mesh_rows(rows) or figures):
        made = charts(rows, out, title, figures)
        parts += ["## Charts", ""] + [f"![{m}]({m})" for m in made] + [""]
    from ..output.io import write_text

    path = write_text(out / "report.md", "\n".join(parts))
    for stale in set(CHART_NAMES) - set(made):  # an earlier report's charts do not stay beside this one
        with contextlib.suppress(FileNotFoundError):
            os.unlink(out / stale)
    return path
