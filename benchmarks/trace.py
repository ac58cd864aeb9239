"""Raw ray throughput: wtrace vs Warp's mesh BVH (wp.mesh_query_ray) and Embree, plus build times.

    python -m benchmarks.trace [--scenes ...] [--size 512] [--order hilbert] [--repeat 3] [--no-big]

For each scene, on the camera's primary rays (permuted into ``--order``) and
on the shadow rays of their hits toward the first light, Mrays/s of

* wtrace ``trace`` closest hit (PET) / any-hit, and wtrace's strand kernels
  (primary: PET+seed; shadow: OCC+SET), one CPU thread;
* ``wp.mesh_query_ray`` / ``wp.mesh_query_ray_anyhit`` (``wp.Mesh``, SAH, CPU);
* Embree closest hit / occluded (embreex, one ray at a time, calling thread);

the ratios wtrace/peer, the agreement of the answers, the BVH build times
and a >= 1M-triangle build (the bunny subdivided).  Times: median of
``--repeat`` runs after a warm-up.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path


import wtrace
from wtrace.bench import machine_info, markdown_table

from . import peers_embree, peers_warp
from .frames import make_frame, measure_peers, measure_wtrace, median_seconds
from .meshes import subdivided_scene

DEFAULTS = dict(scenes=None, size=512, order="hilbert", repeat=3, out="bench-out/trace", big=True,
                big_scene="bunny", big_triangles=1_000_000)


def measure_scene(name: str, size: int, order: str, repeat: int) -> dict:
    scene = wtrace.load_scene(name)
    frame = make_frame(scene, size, size, order)
    row = {"scene": name, "triangles": scene.triangle_count, "size": size, "order": order,
           "primary_rays": frame.primary_rays, "shadow_rays": frame.shadow_rays}
    row.update(measure_wtrace(frame, repeat))
    row.update(measure_peers(frame, repeat))
    return row


def big_build(name: str, min_triangles: int, repeat: int) -> dict:
    scene = subdivided_scene(name, min_triangles)
    v, f = scene.vertices, scene.faces
    peers_warp.warm_up()
    wt, _ = median_seconds(lambda: wtrace.build_bvh(v, f, threads=1), max(1, repeat - 1))
    wt2, _ = median_seconds(lambda: wtrace.build_bvh(v, f, threads=2), max(1, repeat - 1))
    wm, _ = median_seconds(lambda: peers_warp.WarpMeshPeer(v, f), max(1, repeat - 1))
    out = {"scene": scene.name, "triangles": len(f), "wtrace_build_s": wt, "wtrace_build2_s": wt2,
           "warp_mesh_build_s": wm}
    if peers_embree.available():
        out["embree_build_s"], _ = median_seconds(lambda: peers_embree.EmbreePeer(v, f), max(1, repeat - 1))
    return out


def tables(rows: list[dict], big: dict | None) -> str:
    nan = float("nan")
    g = lambda r, k: r.get(k, nan)  # noqa: E731
    parts = []
    parts.append("### Primary rays (closest hit), Mrays/s")
    parts.append("")
    parts.append(markdown_table(
        ["scene", "tris", "rays", "wtrace trace", "wtrace PET+seed", "wp.mesh_query_ray", "Embree",
         "trace/wp", "PET+seed/wp", "trace/Embree", "PET+seed/Embree", "steps/ray trace", "steps/ray PET+seed"],
        [[r["scene"], r["triangles"], r["primary_rays"], r["wtrace_trace_primary_mrays"], r["wtrace_primary_mrays"],
          r["warp_mesh_primary_mrays"], g(r, "embree_primary_mrays"),
          r["wtrace_trace_primary_mrays"] / r["warp_mesh_primary_mrays"],
          r["wtrace_primary_mrays"] / r["warp_mesh_primary_mrays"],
          r["wtrace_trace_primary_mrays"] / g(r, "embree_primary_mrays"),
          r["wtrace_primary_mrays"] / g(r, "embree_primary_mrays"),
          r["wtrace_trace_primary_steps"], r["wtrace_primary_steps"]] for r in rows]))
    parts.append("")
    parts.append("### Shadow rays to light 0 (any hit / occluded), Mrays/s")
    parts.append("")
    parts.append(markdown_table(
        ["scene", "rays", "blocked", "wtrace any-hit", "wtrace OCC+SET", "wp.mesh_query_ray_anyhit", "Embree occluded",
         "any-hit/wp", "OCC+SET/wp", "any-hit/Embree", "OCC+SET/Embree", "OCC hit rate"],
        [[r["scene"], r["shadow_rays"], r["shadow_blocked_fraction"], r["wtrace_trace_shadow_mrays"],
          r["wtrace_shadow_mrays"], r["warp_mesh_shadow_mrays"], g(r, "embree_shadow_mrays"),
          r["wtrace_trace_shadow_mrays"] / r["warp_mesh_shadow_mrays"],
          r["wtrace_shadow_mrays"] / r["warp_mesh_shadow_mrays"],
          r["wtrace_trace_shadow_mrays"] / g(r, "embree_shadow_mrays"),
          r["wtrace_shadow_mrays"] / g(r, "embree_shadow_mrays"),
          r["wtrace_shadow_occ_hit_rate"]] for r in rows]))
    parts.append("")
    parts.append("### Agreement with wtrace (fraction of rays)")
    parts.append("")
    parts.append(markdown_table(
        ["scene", "primary id wp", "primary hit/miss wp", "primary id Embree", "primary hit/miss Embree",
         "shadow wp", "shadow Embree", "PET+seed id = trace id"],
        [[r["scene"], r["warp_mesh_primary_agree"], r["warp_mesh_primary_hit_agree"], g(r, "embree_primary_agree"),
          g(r, "embree_primary_hit_agree"), r["warp_mesh_shadow_agree"], g(r, "embree_shadow_agree"),
          r["wtrace_primary_agree"]] for r in rows]))
    parts.append("")
    parts.append("### BVH build, seconds")
    parts.append("")
    def build_row(r: dict) -> list:
        return [r["scene"], r["triangles"], r["wtrace_build_s"], g(r, "wtrace_build2_s"), r["warp_mesh_build_s"],
                g(r, "embree_build_s"), r["wtrace_build_s"] / r["warp_mesh_build_s"],
                g(r, "wtrace_build2_s") / r["warp_mesh_build_s"], r["wtrace_build_s"] / g(r, "embree_build_s")]

    brows = [build_row(r) for r in rows] + ([build_row(big)] if big else [])
    parts.append(markdown_table(["scene", "tris", "wtrace 1 thread", "wtrace 2 threads", "wp.Mesh sah",
                                 "Embree commit", "wtrace 1t/wp", "wtrace 2t/wp", "wtrace 1t/Embree"], brows))
    if big:
        for label, key in (("1 thread", "wtrace_build_s"), ("2 threads", "wtrace_build2_s")):
            ratio = big[key] / big["warp_mesh_build_s"]
            verdict = "MET" if ratio <= 2.0 else f"SHORT by {ratio / 2.0:.2f}x"
            parts.append("")
            parts.append(f"1M build, wtrace {label}: {big['scene']} {big['triangles']} triangles: wtrace {big[key]:.2f} s, "
                         f"wp.Mesh sah {big['warp_mesh_build_s']:.2f} s: wtrace/wp = {ratio:.2f}x "
                         f"(target <= 2x: {verdict}).")
    parts.append("")
    parts.append("Embree's scene commit uses all cores (its own thread pool); 'wtrace 2 threads' builds the root's two "
                 "subtrees concurrently; every other figure is one thread.")
    return "\n".join(parts)


def main_from(overrides: dict, progress: bool = True) -> int:
    cfg = dict(DEFAULTS)
    for k, v in overrides.items():
        if v is None:
            continue
        if k == "sizes":
            cfg["size"] = int(v[0])
        elif k == "orders":
            cfg["order"] = v[0]
        elif k in cfg:
            cfg[k] = v
    scenes = cfg["scenes"] or wtrace.list_scenes()
    from tqdm.auto import tqdm

    rows = []
    for name in tqdm(scenes, desc="trace", disable=not progress):
        rows.append(measure_scene(name, cfg["size"], cfg["order"], cfg["repeat"]))
    big = big_build(cfg["big_scene"], cfg["big_triangles"], cfg["repeat"]) if cfg["big"] else None
    info = machine_info()
    text = (f"## Ray throughput, {cfg['size']}x{cfg['size']} {cfg['order']}, median of {cfg['repeat']}\n\n"
            f"Machine: " + "; ".join(f"{k} {v}" for k, v in info.items()) + "\n\n" + tables(rows, big))
    out = Path(cfg["out"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "trace.md").write_text(text + "\n")
    cols = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / "trace.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        w.writeheader()
        w.writerows(rows)
    print(text)
    print(f"\nwrote {out / 'trace.md'} and {out / 'trace.csv'}")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenes", nargs="+", default=None)
    p.add_argument("--size", type=int, default=DEFAULTS["size"])
    p.add_argument("--order", default=DEFAULTS["order"])
    p.add_argument("--repeat", type=int, default=DEFAULTS["repeat"])
    p.add_argument("--out", default=DEFAULTS["out"])
    p.add_argument("--no-big", action="store_true", help="skip the >= 1M-triangle build")
    p.add_argument("--big-scene", default=DEFAULTS["big_scene"])
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    return main_from(dict(scenes=a.scenes, size=a.size, order=a.order, repeat=a.repeat, out=a.out, big=not a.no_big,
                          big_scene=a.big_scene), progress=not a.no_progress)


if __name__ == "__main__":
    sys.exit(main())
