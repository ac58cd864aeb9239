"""Benchmark sweeps: the engine behind ``wtrace bench`` and ``benchmarks/``.

:func:`run_sweep` renders the cross product scenes x orders x optimizations x
sizes x threads, records the work of every ray kind, the occluder-cache hit
rate, the primary-ray coherence of the order, the median time of ``repeat``
timed renders (a warm-up render of each scene and thread count, at the
smallest size, is not timed) and, on request, the Warp-mesh and Embree figures of the same frame.
It writes ``results.csv`` (one row per run) and ``report.md`` (Markdown
tables, machine information, the targets and, where off-screen rendering
works, PNG charts) into ``out_dir``.

The CLI (registered by ``wtrace.cli``)::

    wtrace bench [--scenes ...] [--orders ...] [--opts ...] [--sizes ...]
                 [--threads ...] [--repeat N] [--out DIR]
                 [--sweep table1|ablation|peers|scaling|trace]

``--sweep`` runs one of the predefined sweeps of the repository's
``benchmarks/`` folder (the other options then override its defaults).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import importlib
import math
import os
import platform
import statistics
import sys
from pathlib import Path

import numpy as np

__all__ = [
    "COLUMNS",
    "add_arguments",
    "machine_info",
    "markdown_table",
    "run",
    "run_sweep",
    "target_lines",
    "write_csv",
    "write_report",
]

KINDS = ("primary", "shadow", "secondary")
COUNTERS = ("nodes", "leaves", "tests", "steps")

#: Columns of ``results.csv``, in order; peer columns are filled where measured.
COLUMNS = (
    ["scene", "triangles", "order", "optimizations", "size", "width", "height", "threads", "repeat", "max_depth"]
    + ["primary_rays", "shadow_rays", "secondary_rays", "rays"]
    + [f"{k}_{c}" for k in KINDS for c in COUNTERS]
    + [f"{k}_steps_per_ray" for k in KINDS]
    + ["occ_hits", "occ_hit_rate", "coherence_count", "coherence_hit_count", "coherence_fraction"]
    + ["seconds", "seconds_min", "seconds_max", "mrays_per_s", "build_seconds"]
)

#: Peer columns (``peers=True``): same-frame primary / shadow rays by wtrace's strand kernels
#: (with the row's switches), Warp's mesh BVH and Embree.
PEER_COLUMNS = [
    "wtrace_primary_mrays", "wtrace_primary_steps", "wtrace_shadow_mrays", "wtrace_shadow_steps",
    "wtrace_shadow_occ_hit_rate", "wtrace_trace_primary_mrays", "wtrace_trace_shadow_mrays",
    "warp_mesh_primary_mrays", "warp_mesh_shadow_mrays", "embree_primary_mrays", "embree_shadow_mrays",
    "warp_mesh_primary_agree", "warp_mesh_shadow_agree", "embree_primary_agree", "embree_shadow_agree",
    "peer_shadow_rays", "wtrace_build_s", "wtrace_build2_s", "warp_mesh_build_s", "embree_build_s",
]

SWEEPS = ("table1", "ablation", "peers", "scaling", "trace")
DEFAULTS = dict(orders=["scanline", "hilbert"], opts=["none", "all"], sizes=[256], threads=[1], repeat=3, out="bench-out")


# ------------------------------------------------------------------ helpers
def _benchmarks_module(name: str):
    """Import ``benchmarks.<name>`` from the repository (not installed with the package)."""
    try:
        return importlib.import_module(f"benchmarks.{name}")
    except ModuleNotFoundError as exc:
        if exc.name not in ("benchmarks", f"benchmarks.{name}"):
            raise
    root = str(Path(__file__).resolve().parent.parent)
    if root not in sys.path:
        sys.path.insert(0, root)
    return importlib.import_module(f"benchmarks.{name}")


def markdown_table(headers: list[str], rows: list[list]) -> str:
    """A GitHub Markdown table; floats get 3 significant decimals."""

    def fmt(v) -> str:
        if isinstance(v, float):
            if math.isnan(v):
                return "n/a"
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    """CPU model, cores, Python / NumPy / Warp / Embree versions, date."""
    import warp as wp

    info = {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "warp": wp.__version__,
        "platform": platform.platform(),
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
    }
    try:
        from importlib.metadata import version

        info["embreex"] = version("embreex")
    except Exception:  # noqa: BLE001
        info["embreex"] = "not installed"
    return info


# -------------------------------------------------------------------- sweep
def run_sweep(
    scenes,
    orders=("scanline", "hilbert"),
    opts=("none", "all"),
    sizes=(256,),
    threads=(1,),
    repeat: int = 3,
    out_dir=None,
    progress: bool = True,
    *,
    peers: bool = False,
    plots: bool = False,
    max_depth: int = 4,
    title: str = "wtrace benchmark sweep",
    sections: list[str] | None = None,
) -> list[dict]:
    """Render the cross product and return one dict per run (also written to ``out_dir``).

    Parameters
    ----------
    scenes : names or ``Scene`` objects (a subdivided mesh for scaling studies, say).
    orders, opts, sizes, threads : lists of traversal orders, optimization sets
        ("none", "all", "pet+seed", ...), square image sizes and CPU thread counts.
    repeat : timed renders per run; ``seconds`` is their median.
    out_dir : folder for results.csv / report.md (None: write nothing).
    peers : also measure Warp's mesh BVH and Embree on the same frame's primary
        and shadow rays, and wtrace's strand kernels with each row's switches.
    plots : add PNG charts to the report when off-screen rendering works.
    sections : extra Markdown appended to report.md.
    """
    from tqdm.auto import tqdm

    from .coherence import coherence_map
    from .device import scene_bvh
    from .optimizations import Optimizations
    from .renderer import render
    from .scene import as_scene

    scenes = [as_scene(s) for s in scenes]
    opt_sets = [Optimizations.parse(o) for o in opts]
    repeat = max(1, int(repeat))
    combos = [
        (sc, order, o, int(size), int(th))
        for sc in scenes for size in sizes for th in threads for order in orders for o in opt_sets
    ]
    rows: list[dict] = []
    warm_size = min(int(s) for s in sizes)
    warmed: set = set()
    coherence: dict = {}
    frames: dict = {}
    peer_figs: dict = {}
    bar = tqdm(combos, desc="bench", unit="run", disable=not progress, dynamic_ncols=True)
    for sc, order, o, size, th in bar:
        name = str(o)
        bar.set_postfix_str(f"{sc.name} {order} {name} {size}px t{th}")
        bvh = scene_bvh(sc)
        if (id(sc), th) not in warmed:  # compile, BVH build and upload: not timed
            render(sc, warm_size, warm_size, order, name, max_depth, threads=th)
            warmed.add((id(sc), th))
        times = []
        for _ in range(repeat):
            r = render(sc, size, size, order, name, max_depth, threads=th)
            times.append(r.seconds)
        st = r.stats
        key = (id(sc), order, size)
        if key not in coherence:
            coherence[key] = coherence_map(sc, size, size, order)
        cm = coherence[key]
        seconds = statistics.median(times)
        row = {
            "scene": sc.name, "triangles": sc.triangle_count, "order": order, "optimizations": name,
            "size": size, "width": size, "height": size, "threads": th, "repeat": repeat, "max_depth": max_depth,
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
        if peers:
            fr = _benchmarks_module("frames")
            if key not in frames:
                frames[key] = fr.make_frame(sc, size, size, order)
                peer_figs[key] = fr.measure_peers(frames[key], repeat)
            row.update(peer_figs[key])
            row["peer_shadow_rays"] = frames[key].shadow_rays
            row.update(fr.measure_wtrace(
                frames[key], repeat, pet="pet" in o, seed="seed" in o, occ="occ" in o, set_="set" in o, threads=th,
            ))
        rows.append(row)
    bar.close()
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(rows, out / "results.csv")
        write_report(rows, out, title=title, sections=sections, plots=plots)
    return rows


def write_csv(rows: list[dict], path) -> None:
    """One line per row; the :data:`COLUMNS` first, then any extra keys in first-seen order."""
    cols = list(COLUMNS)
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        w.writeheader()
        for r in rows:
            w.writerow(r)


# ------------------------------------------------------------------- report
def _same_frame(r: dict) -> tuple:
    return (r["scene"], r["triangles"], r["order"], r["size"], r["threads"])


def target_lines(rows: list[dict]) -> list[str]:
    """The three targets, each stated as met or short by how much, from the measured rows."""
    lines = []
    # 1. Primary rays with PET+seed >= 1.5x wp.mesh_query_ray.
    prim = [r for r in rows if r.get("warp_mesh_primary_mrays") and {"pet", "seed"} <= _opt_set(r)]
    for r in _one_per(prim, ("scene", "triangles", "order", "size", "threads")):
        ratio = r["wtrace_primary_mrays"] / r["warp_mesh_primary_mrays"]
        lines.append(_verdict(
            f"primary PET+seed vs wp.mesh_query_ray, {r['scene']} {r['order']} {r['size']}^2: "
            f"{r['wtrace_primary_mrays']:.3g} vs {r['warp_mesh_primary_mrays']:.3g} Mrays/s",
            ratio, 1.5,
        ))
    # 2. Shadow rays with OCC+SET >= Embree occluded.
    sh = [r for r in rows if r.get("embree_shadow_mrays") and {"occ", "set"} <= _opt_set(r)]
    for r in _one_per(sh, ("scene", "triangles", "order", "size", "threads")):
        ratio = r["wtrace_shadow_mrays"] / r["embree_shadow_mrays"]
        lines.append(_verdict(
            f"shadow OCC+SET vs Embree occluded, {r['scene']} {r['order']} {r['size']}^2: "
            f"{r['wtrace_shadow_mrays']:.3g} vs {r['embree_shadow_mrays']:.3g} Mrays/s",
            ratio, 1.0,
        ))
    # 3. Two threads >= 1.8x one (render time).
    one = {(r["scene"], r["triangles"], r["order"], r["optimizations"], r["size"]): r for r in rows if r["threads"] == 1}
    for r in rows:
        if r["threads"] != 2:
            continue
        base = one.get((r["scene"], r["triangles"], r["order"], r["optimizations"], r["size"]))
        if base is None or not r["seconds"]:
            continue
        ratio = base["seconds"] / r["seconds"]
        lines.append(_verdict(
            f"2 threads vs 1, {r['scene']} ({r['triangles']} tris) {r['order']} {r['optimizations']} {r['size']}^2: "
            f"{base['seconds']:.3g} s -> {r['seconds']:.3g} s",
            ratio, 1.8,
        ))
    return lines


def _opt_set(r: dict) -> set:
    name = r["optimizations"]
    if name == "all":
        return {"pet", "seed", "occ", "set"}
    return set() if name == "none" else set(name.split("+"))


def _one_per(rows: list[dict], keys: tuple) -> list[dict]:
    """The row with the most switches per key (e.g. "all" over "pet+seed")."""
    best: dict = {}
    for r in rows:
        k = tuple(r[x] for x in keys)
        if k not in best or len(_opt_set(r)) > len(_opt_set(best[k])):
            best[k] = r
    return list(best.values())


def _verdict(what: str, ratio: float, target: float) -> str:
    if ratio >= target:
        return f"- MET: {what}: {ratio:.2f}x (target >= {target:g}x)"
    short = (1.0 - ratio / target) * 100.0
    return f"- SHORT: {what}: {ratio:.2f}x, target >= {target:g}x; short by {short:.0f}% (needs {target / ratio:.2f}x faster)"


def _main_table(rows: list[dict]) -> str:
    headers = ["scene", "tris", "order", "opts", "size", "thr", "rays P/S/2nd", "steps/ray P", "S", "2nd",
               "OCC hit", "coherent", "s", "Mrays/s"]
    body = [[
        r["scene"], r["triangles"], r["order"], r["optimizations"], r["size"], r["threads"],
        f"{r['primary_rays']}/{r['shadow_rays']}/{r['secondary_rays']}",
        float(r["primary_steps_per_ray"]), float(r["shadow_steps_per_ray"]), float(r["secondary_steps_per_ray"]),
        float(r["occ_hit_rate"]), r["coherence_count"], float(r["seconds"]), float(r["mrays_per_s"]),
    ] for r in rows]
    return markdown_table(headers, body)


def _relative_table(rows: list[dict]) -> str | None:
    base = {_same_frame(r): r for r in rows if r["optimizations"] == "none"}
    body = []
    for r in rows:
        b = base.get(_same_frame(r))
        if b is None or r is b:
            continue

        def ratio(k):
            return b[k] / r[k] if r[k] else float("nan")

        body.append([r["scene"], r["order"], r["optimizations"], r["size"], r["threads"],
                     ratio("seconds"), ratio("primary_steps"), ratio("shadow_steps"), ratio("secondary_steps")])
    if not body:
        return None
    return markdown_table(
        ["scene", "order", "opts", "size", "thr", "speed-up", "primary steps none/opt", "shadow", "secondary"], body
    )


def _peer_table(rows: list[dict]) -> str | None:
    pr = [r for r in rows if r.get("warp_mesh_primary_mrays")]
    if not pr:
        return None
    nan = float("nan")
    body = []
    for r in pr:
        wp_p, wp_s = r["warp_mesh_primary_mrays"], r["warp_mesh_shadow_mrays"]
        em_p, em_s = r.get("embree_primary_mrays", nan), r.get("embree_shadow_mrays", nan)
        body.append([
            r["scene"], r["order"], r["optimizations"], r["size"], r["threads"],
            r["wtrace_primary_mrays"], wp_p, em_p, r["wtrace_primary_mrays"] / wp_p, r["wtrace_primary_mrays"] / em_p,
            r["wtrace_shadow_mrays"], wp_s, em_s, r["wtrace_shadow_mrays"] / wp_s, r["wtrace_shadow_mrays"] / em_s,
            f"{r['warp_mesh_primary_agree']:.4f}/{r.get('embree_primary_agree', nan):.4f}",
        ])
    return markdown_table(
        ["scene", "order", "opts", "size", "thr", "wtrace P Mrays/s", "wp.Mesh P", "Embree P",
         "wtrace/wp P", "wtrace/Embree P", "wtrace S Mrays/s", "wp.Mesh S", "Embree S",
         "wtrace/wp S", "wtrace/Embree S", "id agree wp/Embree"],
        body,
    )


def _plots(rows: list[dict], out: Path) -> list[str]:
    """PNG charts through pyvista's Chart2D; [] when off-screen rendering is unavailable."""
    try:
        from . import gl

        gl.configure_headless()
        gl.probe_rendering()
        import pyvista as pv

        made = []
        labels = [f"{r['scene']}/{r['order']}/{r['optimizations']}/{r['size']}/t{r['threads']}" for r in rows]
        for col, fname, ylabel in (("mrays_per_s", "mrays.png", "Mrays/s"),
                                   ("primary_steps_per_ray", "primary_steps.png", "primary steps / ray")):
            chart = pv.Chart2D(x_label="run", y_label=ylabel)
            x = np.arange(len(rows), dtype=float)
            y = np.array([float(r[col]) for r in rows])
            chart.bar(x, y)
            chart.x_axis.tick_locations = x
            chart.x_axis.tick_labels = [str(i) for i in range(len(rows))]
            chart.show(off_screen=True, screenshot=str(out / fname), window_size=(1000, 500))
            made.append(fname)
        with open(out / "plots.txt", "w") as fh:
            fh.write("\n".join(f"{i}: {label}" for i, label in enumerate(labels)) + "\n")
        return made
    except Exception:  # noqa: BLE001 - plots are optional
        return []


def write_report(rows: list[dict], out_dir, *, title: str = "wtrace benchmark sweep",
                 sections: list[str] | None = None, plots: bool = False) -> Path:
    """Write ``report.md``: machine info, run table, speed-ups over "none", peers, targets, extras."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    parts = [f"# {title}", ""]
    parts.append("Machine: " + "; ".join(f"{k} {v}" for k, v in info.items()))
    parts.append("")
    parts.append(
        "Times are the median of the timed runs after an untimed warm-up; a Warp CPU launch runs on one "
        "thread, `threads` splits the strands over Python threads. Steps = interior nodes + leaves + "
        "triangle tests. `coherent` = pixels whose primary ray hits the same triangle as the previous "
        "pixel of the order (coherence_map, one strand)."
    )
    parts.append("")
    if rows:
        parts += ["## Runs", "", _main_table(rows), ""]
        rel = _relative_table(rows)
        if rel:
            parts += ["## Relative to `none` (same scene, order, size, threads)", "", rel, ""]
        peer = _peer_table(rows)
        if peer:
            parts += ["## Peers on the same frame (primary = camera rays, S = shadow rays to light 0)", "",
                      "wtrace P/S use the strand kernels with the row's switches (PET+seed for P, OCC+SET for S).",
                      "", peer, ""]
        tl = target_lines(rows)
        if tl:
            parts += ["## Targets", ""] + tl + [""]
    for s in sections or []:
        parts += [s, ""]
    if plots and rows:
        made = _plots(rows, out)
        if made:
            parts += ["## Charts", "", "Run numbers are listed in plots.txt.", ""]
            parts += [f"![{m}]({m})" for m in made] + [""]
        else:
            parts += ["(charts skipped: off-screen rendering unavailable)", ""]
    path = out / "report.md"
    path.write_text("\n".join(parts))
    return path


# ---------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``wtrace bench``."""
    parser.add_argument("sweep_name", nargs="?", choices=SWEEPS, metavar="SWEEP",
                        help=f"a predefined sweep of benchmarks/ ({', '.join(SWEEPS)}); same as --sweep")
    parser.add_argument("--scenes", nargs="+", default=None, help="scene names (default: all bundled)")
    parser.add_argument("--orders", nargs="+", default=None, help="traversal orders (default: scanline hilbert)")
    parser.add_argument("--opts", nargs="+", default=None,
                        help="optimization sets: none, all, or e.g. pet+seed occ+set (default: none all)")
    parser.add_argument("--sizes", nargs="+", type=int, default=None, help="square image sizes (default: 256)")
    parser.add_argument("--threads", nargs="+", type=int, default=None, help="CPU thread counts (default: 1)")
    parser.add_argument("--repeat", type=int, default=None, help="timed runs per setting; median reported (default 3)")
    parser.add_argument("--out", default=None, help="output folder for results.csv and report.md (default bench-out)")
    parser.add_argument("--sweep", choices=SWEEPS, default=None, help="run a predefined sweep of benchmarks/")
    parser.add_argument("--peers", action="store_true", help="also measure wp.Mesh and Embree on the same frames")
    parser.add_argument("--plots", action="store_true", help="add PNG charts (needs off-screen rendering)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _validate(args) -> None:
    from .orders import ORDERS
    from .optimizations import Optimizations
    from .scene import list_scenes

    for o in args.orders or []:
        if o not in ORDERS:
            raise ValueError(f"unknown order {o!r}; valid: {', '.join(ORDERS)}")
    for o in args.opts or []:
        Optimizations.parse(o)
    for name, vals in (("sizes", args.sizes), ("threads", args.threads)):
        if vals and any(v < 1 for v in vals):
            raise ValueError(f"--{name} must be positive")
    if args.repeat is not None and args.repeat < 1:
        raise ValueError("--repeat must be >= 1")
    known = set(list_scenes())
    for s in args.scenes or []:
        if s not in known and not Path(s).exists():
            raise ValueError(f"unknown scene {s!r}; bundled: {', '.join(sorted(known))}")


def run(args) -> int:
    """Run ``wtrace bench`` with parsed ``args``; returns the exit status."""
    try:
        _validate(args)
    except ValueError as exc:
        print(f"wtrace bench: {exc}", file=sys.stderr)
        return 2
    sweep = args.sweep or getattr(args, "sweep_name", None)
    if sweep:
        mod = _benchmarks_module(sweep)
        overrides = {k: getattr(args, k) for k in ("scenes", "orders", "opts", "sizes", "threads", "repeat", "out")
                     if getattr(args, k, None) is not None}
        return int(mod.main_from(overrides, progress=not args.no_progress) or 0)
    from .scene import list_scenes

    out = args.out or DEFAULTS["out"]
    rows = run_sweep(
        args.scenes or list_scenes(),
        args.orders or DEFAULTS["orders"],
        args.opts or DEFAULTS["opts"],
        args.sizes or DEFAULTS["sizes"],
        args.threads or DEFAULTS["threads"],
        args.repeat or DEFAULTS["repeat"],
        out,
        progress=not args.no_progress,
        peers=args.peers,
        plots=args.plots,
    )
    print((Path(out) / "report.md").read_text())
    print(f"wrote {len(rows)} rows to {Path(out) / 'results.csv'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m wtrace.bench`` (the same options as ``wtrace bench``)."""
    parser = argparse.ArgumentParser(prog="wtrace bench", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
