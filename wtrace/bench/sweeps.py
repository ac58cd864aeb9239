"""The sweeps ``wtrace bench`` offers: each a set of defaults, a plan (a list of :class:`~.runs.Run`) and its tables.

=========  ==================================================================
sweep      what it measures
=========  ==================================================================
custom     the cross product scenes x sizes x threads x orders x switch sets
           (``wtrace bench`` without a sweep name)
table1     coherent primary rays, scanline vs Hilbert, next to the thesis
ablation   PET / seed / OCC / SET: steps per ray kind and time, per order
peers      the same frames by wtrace, ``wp.mesh_query_ray`` and Embree, with
           the targets (primary PET+seed >= 1.5x wp, shadow OCC+SET >= Embree)
scaling    resolution, triangle count (the bunny subdivided to 18.4M: builds,
           bytes per triangle and trace speed vs the peers), threads
trace      raw ray throughput vs the peers and BVH build times (1M triangles)
temporal   coherence from one frame to the next along orbits: scenes x orbit
           speeds (``speeds``, degrees per frame) x seeding (none, spatial,
           frame), ``frames`` frames each
=========  ==================================================================

A sweep's configuration is a dict (``scenes``, ``orders``, ``opts``, ``sizes``,
``threads``, ``repeat``, ``out`` and the sweep's own keys); the command-line
options override its defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from ..base.optimizations import Optimizations
from .report import markdown_table, target_lines
from .runs import Run, SceneSpec

__all__ = ["SWEEPS", "Sweep", "get_sweep"]


@dataclass(frozen=True)
class Sweep:
    """A predefined sweep.

    ``plan(cfg)`` lists its runs; ``sections(rows, cfg)`` gives its own Markdown
    sections (also printed at the end); ``needs_embree`` makes a missing embreex a one-line error;
    ``figures(rows)`` its own charts (``--plots``), by file name.
    """

    name: str
    title: str
    defaults: dict
    plan: Callable[[dict], list[Run]]
    sections: Callable[[list[dict], dict], list[str]] = field(default=lambda rows, cfg: [])
    needs_embree: bool = False
    print_report: bool = False  # print the whole report.md instead of the sections
    figures: Callable[[list[dict]], dict] = field(default=lambda rows: {})  # the sweep's own charts, by file name


def _all_scenes() -> list[str]:
    from ..scene import list_scenes

    return list_scenes()


def cross_product(sweep: str, cfg: dict, scenes=None, orders=None, opts=None, sizes=None, threads=None,
                  repeat=None, group: str = "") -> list[Run]:
    """Render runs of scenes x sizes x threads x orders x switch sets (defaults from ``cfg``)."""
    scenes = scenes if scenes is not None else (cfg.get("scenes") or _all_scenes())
    sizes = [int(s) for s in (sizes or cfg["sizes"])]
    opt_names = [str(Optimizations.parse(o)) for o in (opts or cfg["opts"])]
    return [
        Run(sweep, "render", sc if isinstance(sc, SceneSpec) else SceneSpec(str(sc)), order, o, size, int(th),
            int(repeat or cfg["repeat"]), int(cfg.get("max_depth", 4)), bool(cfg.get("peers", False)),
            group=group)
        for sc in scenes for size in sizes for th in (threads or cfg["threads"])
        for order in (orders or cfg["orders"]) for o in opt_names
    ]


# ------------------------------------------------------------------ custom
CUSTOM = Sweep(
    "custom", "wtrace benchmark sweep",
    dict(scenes=None, orders=["scanline", "hilbert"], opts=["none", "all"], sizes=[256], threads=[1], repeat=3,
         out="bench-out"),
    lambda cfg: cross_product("custom", cfg),
    print_report=True,
)


# ---------------------------------------------------------------- ablation
def _ablation_table(rows: list[dict], cfg: dict) -> list[str]:
    from .rows import machine_kind

    key = lambda r: (machine_kind(r), r["scene"], r["order"], r["size"], r["threads"])  # noqa: E731
    base = {key(r): r for r in rows if r["optimizations"] == "none"}
    body = []
    for r in rows:
        b = base.get(key(r))
        speed = float(b["seconds"]) / float(r["seconds"]) if b else math.nan
        body.append([r["scene"], r["order"], r["optimizations"], float(r["primary_steps_per_ray"]),
                     float(r["shadow_steps_per_ray"]), float(r["secondary_steps_per_ray"]), float(r["occ_hit_rate"]),
                     float(r["seconds"]), speed, float(r["mrays_per_s"])])
    return ["## Ablation", "", markdown_table(
        ["scene", "order", "opts", "primary steps/ray", "shadow steps/ray", "secondary steps/ray", "OCC hit", "s",
         "speed-up vs none", "Mrays/s"], body)]


ABLATION = Sweep(
    "ablation", "Ablation of PET / seed / OCC / SET",
    dict(scenes=["conference", "sponza"], orders=["scanline", "hilbert", "morton"],
         opts=["none", "pet", "pet+seed", "occ", "set", "occ+set", "all"], sizes=[512], threads=[1], repeat=3,
         out="bench-out/ablation"),
    lambda cfg: cross_product("ablation", cfg),
    _ablation_table,
)


# ------------------------------------------------------------------- peers
def _peer_sections(rows: list[dict], cfg: dict) -> list[str]:
    from .report import peer_table, variant_table

    t = peer_table(rows)
    out = ["## Peers on the same frames", "", t or "(no peer figures)", ""]
    v = variant_table(rows)
    if v:
        out += ["## Every wtrace variant on the same frames", "", v, ""]
    tl = target_lines(rows)
    out += ["## Targets", ""] + (tl or ["(no target could be evaluated: need rows with pet+seed / occ+set)"])
    return out


PEERS = Sweep(
    "peers", "wtrace vs wp.Mesh and Embree on the same frames",
    dict(scenes=["bunny", "conference", "office", "sibenik", "sponza"], orders=["hilbert"],
         opts=["none", "pet+seed", "all"], sizes=[256], threads=[1], repeat=3, out="bench-out/peers"),
    lambda cfg: cross_product("peers", {**cfg, "peers": True}),
    _peer_sections,
    needs_embree=True,
)


# ------------------------------------------------------------------ table1
def _table1_sections(rows: list[dict], cfg: dict) -> list[str]:
    from ..study.table1 import THESIS, THESIS_PIXELS

    by = {(r["scene"], r["order"], r["size"]): r for r in rows}
    body = []
    for (scene, order, size), r in sorted(by.items()):
        if order != "scanline" or (scene, "hilbert", size) not in by:
            continue
        h = by[(scene, "hilbert", size)]
        th = THESIS.get(scene)
        pixels = size * size
        at_thesis_size = th is not None and pixels == THESIS_PIXELS
        body.append([scene, size, r["coherence_count"], th[0] if th is not None and at_thesis_size else "-",
                     h["coherence_count"], th[1] if th is not None and at_thesis_size else "-",
                     h["coherence_count"] - r["coherence_count"], r["coherence_count"] / pixels,
                     h["coherence_count"] / pixels])
    return ["## Table 1 (coherent pixels; thesis figures are for 256x256)", "", markdown_table(
        ["scene", "size", "scanline", "thesis", "hilbert", "thesis", "hilbert - scanline", "scanline frac",
         "hilbert frac"], body)]


TABLE1 = Sweep(
    "table1", "Table 1: primary-ray coherence, scanline vs Hilbert",
    dict(scenes=["bunny", "conference", "sibenik", "office", "sponza"], orders=["scanline", "hilbert"],
         opts=["none", "all"], sizes=[256], threads=[1], repeat=1, out="bench-out/table1"),
    lambda cfg: cross_product("table1", cfg, orders=list(dict.fromkeys(["scanline", "hilbert"] + list(cfg["orders"])))),
    _table1_sections,
)


# ----------------------------------------------------------------- scaling
def _scaling_plan(cfg: dict) -> list[Run]:
    sc, orders, rep = cfg["scenes"][:1], cfg["orders"][:1], int(cfg["repeat"])
    meshes = [Run("scaling", "mesh", SceneSpec(cfg.get("tri_scene", "bunny"), levels=int(lv)), orders[0], "none",
                  int(cfg["tri_size"]), max(int(t) for t in cfg["threads"]), rep, group="triangles")
              for lv in cfg["tri_levels"]]
    return (
        cross_product("scaling", cfg, scenes=sc, orders=orders, threads=[1], group="resolution")
        + meshes
        + cross_product("scaling", cfg, scenes=sc, orders=orders, sizes=[cfg["thread_size"]],
                        threads=sorted(set(cfg["threads"]) | {1}), repeat=max(rep, 2), group="threads")
    )


def mesh_table(rows: list[dict]) -> str:
    """The triangle sweep: builds (1 and all threads), bytes per triangle, primary Mrays/s of the three tracers."""
    def g(r, k):
        v = r.get(k, "")
        return float(v) if v not in ("", None) else math.nan

    def unlike(r, peer):  # rays whose triangle id differs from wtrace's
        a = g(r, f"{peer}_primary_agree")
        return "n/a" if math.isnan(a) else str(round((1 - a) * int(r["primary_rays"])))

    body = [[r["triangles"], g(r, "wtrace_build_s"), f"{g(r, 'wtrace_build_all_s'):.3g} ({r['build_threads']})",
             g(r, "warp_mesh_build_s"), g(r, "embree_build_s"), g(r, "embree_native_build_s"),
             g(r, "wtrace_build_s") / g(r, "warp_mesh_build_s"), g(r, "wtrace_build_all_s") / g(r, "embree_build_s"),
             g(r, "wtrace_build_all_s") / g(r, "embree_native_build_s"),
             g(r, "wtrace_bytes_per_tri"), g(r, "wtrace_growth_bytes_per_tri"), g(r, "wtrace_primary_mrays"),
             g(r, "wtrace_packet_mrays"), g(r, "warp_mesh_primary_mrays"), g(r, "embree_primary_mrays"),
             f"{unlike(r, 'warp_mesh')} / {unlike(r, 'embree')} of {r['primary_rays']}"] for r in rows]
    return markdown_table(["triangles", "wtrace build 1t s", "wtrace build all s (threads)", "wp.Mesh build s",
                           "Embree commit s", "native Embree 4 build s", "wtrace 1t / wp", "wtrace all / Embree",
                           "wtrace all / native Embree 4", "tree B/tri",
                           "growth B/tri", "wtrace Mrays/s", "wtrace packets Mrays/s", "wp.Mesh Mrays/s", "Embree Mrays/s",
                           "ids unlike wtrace's (wp / Embree)"], body)


def _scaling_table(rows: list[dict]) -> str:
    body = [[r["scene"], r["triangles"], r["size"], r["threads"], r["optimizations"], r["rays"],
             float(r["primary_steps_per_ray"]), float(r["shadow_steps_per_ray"]), float(r["secondary_steps_per_ray"]),
             float(r["seconds"]), float(r["mrays_per_s"]), float(r["build_seconds"])] for r in rows]
    return markdown_table(["scene", "tris", "size", "thr", "opts", "rays", "P steps/ray", "S steps/ray",
                           "2nd steps/ray", "s", "Mrays/s", "BVH build s"], body)


def _scaling_sections(rows: list[dict], cfg: dict) -> list[str]:
    out = []
    tri = f"Triangle count ({cfg.get('tri_scene', 'bunny')} subdivided)"
    for group, heading in (("resolution", "Resolution"), ("triangles", tri), ("threads", "Threads")):
        g = [r for r in rows if r.get("group") == group]
        if g and group == "triangles":
            out += [f"## {heading}", "", mesh_table(g), "", MESH_NOTE, ""]
        elif g:
            out += [f"## {heading}", "", _scaling_table(g), ""]
    tl = target_lines([r for r in rows if r.get("group") == "threads"])
    if tl:
        out += ["## Target (two threads)", ""] + tl
    return out


#: What the triangle table's columns are.
MESH_NOTE = (
    "Primary rays of the scene's camera in the sweep's order, each tracer on one thread (`trace()`, "
    "`wp.mesh_query_ray`, embreex's ray loop); Embree's commit uses every core, `wp.Mesh` (SAH) one. "
    "Embree commit: embreex's upload + commit of a robust scene; native Embree 4 build: the library's default "
    "build (shared buffers, build quality MEDIUM) on every core, through ctypes (NaN where it is not found). "
    "tree B/tri: `Bvh.nbytes` / triangles after the first trace (mesh, tree and traversal copies); growth B/tri: "
    "the process's peak memory growth for build + upload + first trace (small meshes reuse memory the "
    "process already holds). Ids unlike wtrace's: rays for which a peer names another triangle than wtrace."
)

SCALING = Sweep(
    "scaling", "Scaling: resolution, triangles, threads",
    dict(scenes=["sponza"], orders=["hilbert"], opts=["all"], sizes=[128, 256, 512, 1024, 2048], threads=[1, 2],
         repeat=1, out="bench-out/scaling", tri_levels=[0, 1, 2, 3, 4], tri_scene="bunny", tri_size=512,
         thread_size=512),
    _scaling_plan,
    _scaling_sections,
)


# ------------------------------------------------------------------- trace
def _trace_plan(cfg: dict) -> list[Run]:
    scenes = cfg.get("scenes") or _all_scenes()
    size, order, rep = int(cfg["sizes"][0]), cfg["orders"][0], int(cfg["repeat"])
    runs = [Run("trace", "frame", SceneSpec(s), order, str(Optimizations.parse("thesis")), size, 1, rep,
                group="frame") for s in scenes]
    if cfg.get("big", True):
        runs.append(Run("trace", "build", SceneSpec(cfg["big_scene"], min_triangles=int(cfg["big_triangles"])),
                        order, "none", 0, 1, max(1, rep - 1), group="big"))
    return runs


def _trace_sections(rows: list[dict], cfg: dict) -> list[str]:
    nan = math.nan

    def g(r, k):
        v = r.get(k, "")
        return float(v) if v not in ("", None) else nan

    def ratio(a, b):
        return a / b if b and not math.isnan(b) else nan

    frames = [r for r in rows if r.get("run_kind") == "frame"]
    builds = [r for r in rows if r.get("run_kind") == "build"]
    parts = []
    if frames:
        f0 = frames[0]
        parts += [f"## Ray throughput, {f0['size']}x{f0['size']} {f0['order']}, median of {f0['repeat']}", ""]
        parts += ["### Primary rays (closest hit), Mrays/s", "", markdown_table(
            ["scene", "tris", "rays", "wtrace trace", "wtrace PET+seed", "wp.mesh_query_ray", "Embree",
             "trace/wp", "PET+seed/wp", "trace/Embree", "PET+seed/Embree", "steps/ray trace", "steps/ray PET+seed"],
            [[r["scene"], r["triangles"], r["primary_rays"], g(r, "wtrace_trace_primary_mrays"),
              g(r, "wtrace_primary_mrays"), g(r, "warp_mesh_primary_mrays"), g(r, "embree_primary_mrays"),
              ratio(g(r, "wtrace_trace_primary_mrays"), g(r, "warp_mesh_primary_mrays")),
              ratio(g(r, "wtrace_primary_mrays"), g(r, "warp_mesh_primary_mrays")),
              ratio(g(r, "wtrace_trace_primary_mrays"), g(r, "embree_primary_mrays")),
              ratio(g(r, "wtrace_primary_mrays"), g(r, "embree_primary_mrays")),
              g(r, "wtrace_trace_primary_steps"), g(r, "wtrace_primary_steps")] for r in frames]), ""]
        parts += ["### Shadow rays to light 0 (any hit / occluded), Mrays/s", "", markdown_table(
            ["scene", "rays", "blocked", "wtrace any-hit", "wtrace OCC+SET", "wp.mesh_query_ray_anyhit",
             "Embree occluded", "any-hit/wp", "OCC+SET/wp", "any-hit/Embree", "OCC+SET/Embree", "OCC hit rate"],
            [[r["scene"], r["shadow_rays"], g(r, "shadow_blocked_fraction"), g(r, "wtrace_trace_shadow_mrays"),
              g(r, "wtrace_shadow_mrays"), g(r, "warp_mesh_shadow_mrays"), g(r, "embree_shadow_mrays"),
              ratio(g(r, "wtrace_trace_shadow_mrays"), g(r, "warp_mesh_shadow_mrays")),
              ratio(g(r, "wtrace_shadow_mrays"), g(r, "warp_mesh_shadow_mrays")),
              ratio(g(r, "wtrace_trace_shadow_mrays"), g(r, "embree_shadow_mrays")),
              ratio(g(r, "wtrace_shadow_mrays"), g(r, "embree_shadow_mrays")),
              g(r, "wtrace_shadow_occ_hit_rate")] for r in frames]), ""]
        parts += ["### Agreement with wtrace (fraction of rays)", "", markdown_table(
            ["scene", "primary id wp", "primary hit/miss wp", "primary id Embree", "primary hit/miss Embree",
             "shadow wp", "shadow Embree", "PET+seed id = trace id"],
            [[r["scene"], g(r, "warp_mesh_primary_agree"), g(r, "warp_mesh_primary_hit_agree"),
              g(r, "embree_primary_agree"), g(r, "embree_primary_hit_agree"), g(r, "warp_mesh_shadow_agree"),
              g(r, "embree_shadow_agree"), g(r, "wtrace_primary_agree")] for r in frames]), ""]

    def build_row(r):
        return [r["scene"], r["triangles"], g(r, "wtrace_build_s"), g(r, "wtrace_build2_s"),
                g(r, "warp_mesh_build_s"), g(r, "embree_build_s"), g(r, "embree_native_build_s"),
                ratio(g(r, "wtrace_build_s"), g(r, "warp_mesh_build_s")),
                ratio(g(r, "wtrace_build2_s"), g(r, "warp_mesh_build_s")),
                ratio(g(r, "wtrace_build_s"), g(r, "embree_build_s")),
                ratio(g(r, "wtrace_build2_s"), g(r, "embree_native_build_s"))]

    if frames or builds:
        parts += ["### BVH build, seconds", "", markdown_table(
            ["scene", "tris", "wtrace 1 thread", "wtrace 2 threads", "wp.Mesh sah", "Embree commit",
             "native Embree 4", "wtrace 1t/wp", "wtrace 2t/wp", "wtrace 1t/Embree", "wtrace 2t/native Embree 4"],
            [build_row(r) for r in frames + builds])]
    for big in builds:
        for label, key in (("1 thread", "wtrace_build_s"), ("2 threads", "wtrace_build2_s")):
            rt = ratio(g(big, key), g(big, "warp_mesh_build_s"))
            verdict = "MET" if rt <= 2.0 else f"SHORT by {rt / 2.0:.2f}x"
            parts += ["", f"1M build, wtrace {label}: {big['scene']} {big['triangles']} triangles: wtrace "
                      f"{g(big, key):.2f} s, wp.Mesh sah {g(big, 'warp_mesh_build_s'):.2f} s: wtrace/wp = {rt:.2f}x "
                      f"(target <= 2x: {verdict})."]
    parts += ["", "Embree's scene commit uses all cores (its own thread pool); 'native Embree 4' is the library's "
              "default build on all cores (shared buffers, no robust flag); 'wtrace 2 threads' builds the root's "
              "two subtrees concurrently; every other figure is one thread."]
    return parts


TRACE = Sweep(
    "trace", "Raw ray throughput and BVH builds: wtrace vs wp.Mesh and Embree",
    dict(scenes=None, orders=["hilbert"], opts=["thesis"], sizes=[512], threads=[1], repeat=3, out="bench-out/trace",
         big=True, big_scene="bunny", big_triangles=1_000_000),
    _trace_plan,
    _trace_sections,
    needs_embree=True,
)

# ---------------------------------------------------------------- temporal
def _temporal_plan(cfg: dict) -> list[Run]:
    from .temporal import SEEDINGS

    scenes = cfg.get("scenes") or _all_scenes()
    for s in cfg["seedings"]:
        if s not in SEEDINGS:
            raise ValueError(f"unknown seeding {s!r}; valid: {', '.join(SEEDINGS)}")
    return [Run("temporal", "temporal", SceneSpec(str(sc)), order, SEEDINGS[seeding][0].replace(",", "+"), int(size),
                int(th), int(cfg["repeat"]), step=float(speed), frames=int(cfg["frames"]), seeding=seeding)
            for sc in scenes for size in cfg["sizes"] for th in cfg["threads"] for order in cfg["orders"]
            for speed in cfg["speeds"] for seeding in cfg["seedings"]]


def _temporal_sections(rows: list[dict], cfg: dict) -> list[str]:
    from .temporal import temporal_sections

    return temporal_sections(rows, cfg)


def _temporal_figures(rows: list[dict]) -> dict:
    from .temporal import temporal_figure

    fig = temporal_figure(rows)
    return {"temporal.png": fig} if fig is not None else {}


TEMPORAL = Sweep(
    "temporal", "Temporal coherence along orbits: scenes x speeds x seeding",
    dict(scenes=None, orders=["hilbert"], opts=[], sizes=[128], threads=[1], repeat=1, out="bench-out/temporal",
         speeds=[0.1, 1.0, 5.0], frames=8, seedings=["none", "spatial", "frame"]),
    _temporal_plan,
    _temporal_sections,
    figures=_temporal_figures,
)

#: The predefined sweeps by name (``custom`` is the one without a name).
SWEEPS: dict[str, Sweep] = {s.name: s for s in (TABLE1, ABLATION, PEERS, SCALING, TRACE, TEMPORAL)}


def get_sweep(name: str | None) -> Sweep:
    """The sweep called ``name`` (None: the custom cross product)."""
    if name is None or name == "custom":
        return CUSTOM
    try:
        return SWEEPS[name]
    except KeyError:
        raise ValueError(f"unknown sweep {name!r}; valid: {', '.join(SWEEPS)}") from None


def config(sweep: Sweep, overrides: dict | None = None) -> dict:
    """The sweep's defaults with the non-None ``overrides`` applied."""
    cfg = dict(sweep.defaults)
    cfg.update({k: v for k, v in (overrides or {}).items() if v is not None})
    return cfg
