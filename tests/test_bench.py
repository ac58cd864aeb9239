"""The sweep engine: rows, CSV, report, sweep definitions and the CLI; the package stands without benchmarks/."""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import wtrace
from wtrace import bench
from wtrace.bench import report, sweeps
from wtrace.bench.rows import META_COLUMNS, ResultsFile, cpu_model, machine_kind, machine_line, read_rows, vector_width
from wtrace.study.coherence import coherence_map
from wtrace.study.table1 import THESIS

SIZE = 32
REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    rows = bench.run_sweep(["bunny"], ["hilbert"], ["none", "thesis"], [SIZE], [1], 1, out, progress=False)
    with open(out / "results.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    return out, rows, table


def test_csv_has_the_required_columns(sweep):
    out, rows, table = sweep
    assert len(rows) == len(table) == 2
    required = {
        "scene", "triangles", "order", "optimizations", "size", "threads", "occ_hit_rate", "coherence_count",
        "seconds", "mrays_per_s",
    }
    required |= {f"{k}_{c}" for k in ("primary", "shadow", "secondary") for c in ("rays", "nodes", "leaves", "tests")}
    assert required <= set(table[0]), required - set(table[0])
    assert list(table[0])[: len(META_COLUMNS)] == META_COLUMNS
    assert [r["optimizations"] for r in table] == ["none", "pet+seed+occ+set"]
    assert all(float(r["seconds"]) > 0 for r in table)


def test_every_row_says_where_it_was_measured(sweep):
    _, _, table = sweep
    import warp as wp

    for r in table:
        assert r["warp"] == wp.__version__
        assert r["cpu"] and r["host"] and int(r["host_cpus"]) >= 1
        assert int(r["vector_bits"]) == vector_width() and f"{r['vector_bits']}-bit vectors" in machine_kind(r)
        assert r["worker"] == "local" and r["worker_threads"] == "1"
        assert r["row_key"].startswith("custom/") and len(r["sweep_id"]) == 12
    assert len({r["row_key"] for r in table}) == len(table)
    assert len({r["sweep_id"] for r in table}) == 1
    assert f"{vector_width()}-bit vectors" in (sweep[0] / "report.md").read_text()  # its machine-kind lines


def test_vector_width_is_the_widest_unit_the_cpu_flags_name():
    assert vector_width(["fpu", "sse2", "avx", "avx2", "avx512f", "avx512bw"]) == 512
    assert vector_width(["sse2", "avx", "fma", "avx2", "bmi2"]) == 256  # AMD Zen 3, Intel before AVX-512
    assert vector_width(["sse2", "avx"]) == 256
    assert vector_width(["sse", "sse2", "ssse3"]) == 128
    assert vector_width(["fp", "asimd", "aes"]) == 128  # ARM's /proc/cpuinfo "Features"
    assert vector_width([]) == 0 and vector_width(["sse"]) == 0
    if os.path.exists("/proc/cpuinfo"):  # this machine, read independently of the helper's parser
        with open("/proc/cpuinfo") as fh:
            flags = next((line.split(":", 1)[1].split() for line in fh if line.startswith(("flags", "Features"))), [])
        assert vector_width() == vector_width(flags)


def test_machine_kind_tells_vector_widths_apart():
    import warp as wp

    row = {"cpu": "Some CPU", "host_cpus": 2, "warp": "1.19.0"}
    assert machine_kind(dict(row, vector_bits=256)) != machine_kind(dict(row, vector_bits=512))
    assert machine_line() == "Machine: " + machine_kind(
        {"cpu": cpu_model(), "vector_bits": vector_width(), "host_cpus": os.cpu_count(), "warp": wp.__version__})


def test_rows_are_consistent(sweep):
    _, rows, _ = sweep
    none, opt = rows
    for r in (none, opt):
        assert r["primary_rays"] == SIZE * SIZE
        assert r["triangles"] > 0
        for k in ("primary", "shadow", "secondary"):
            assert r[f"{k}_steps"] == r[f"{k}_nodes"] + r[f"{k}_leaves"] + r[f"{k}_tests"]
    # The optimizations change the work, never the ray tree.
    assert none["shadow_rays"] == opt["shadow_rays"] > 0
    assert none["secondary_rays"] == opt["secondary_rays"]
    for k in ("primary", "shadow"):
        assert none[f"{k}_steps"] >= opt[f"{k}_steps"], k
    assert none["occ_hits"] == 0
    assert none["coherence_count"] == opt["coherence_count"]


def test_coherence_count_matches_coherence_map(sweep):
    _, rows, _ = sweep
    assert rows[0]["coherence_count"] == coherence_map("bunny", SIZE, SIZE, "hilbert").count


def test_report_mentions_the_scene_and_the_machine(sweep):
    out, _, _ = sweep
    text = (out / "report.md").read_text()
    assert "bunny" in text
    assert "| scene |" in text  # a Markdown table
    assert "compared only between rows of the same kind" in text
    assert "- M1: " in text and "- M2: " not in text


def test_report_compares_timings_only_within_a_machine_kind(sweep):
    _, rows, _ = sweep
    other = [dict(r, cpu="Other CPU", host="elsewhere", seconds=r["seconds"] * (10 if r["optimizations"] != "none"
                                                                                     else 0.1)) for r in rows]
    mixed = rows + other
    lines, labels = report.machine_lines(mixed)
    assert len(lines) == 2 and "Other CPU" in "".join(lines) and "elsewhere" in "".join(lines)
    rel = report.relative_table(mixed).splitlines()[2:]
    speedups = sorted(float(line.split("|")[6]) for line in rel)
    own = rows[0]["seconds"] / rows[1]["seconds"]
    # One speed-up per machine: "all" against "none" of its own machine, never across.
    assert speedups == pytest.approx(sorted([own, own * 0.1 / 10]), rel=1e-2)  # the table prints 3 digits
    assert "| machine |" in report.main_table(mixed, labels)


def test_charts_have_titles_and_labelled_axes(sweep):
    _, rows, _ = sweep
    import matplotlib.pyplot as plt

    figs = report.chart_figures(rows, "tiny sweep")
    assert set(figs) == {"mrays.png", "steps.png"}
    for name, fig in figs.items():
        ax = fig.axes[0]
        assert ax.get_title().startswith("tiny sweep")
        assert ("Mrays/s" if name == "mrays.png" else "steps per ray") in ax.get_xlabel()
        assert ax.get_ylabel().startswith("run")
        assert [t.get_text() for t in ax.get_yticklabels()] == [f"bunny hilbert {o} {SIZE}² t1" for o in ("none", "pet+seed+occ+set")]
        plt.close(fig)


def test_cli_plots_write_pngs(tmp_path, capsys):
    rc = bench.main(["--scenes", "bunny", "--sizes", "8", "--orders", "hilbert", "--opts", "all", "--repeat", "1",
                     "--out", str(tmp_path), "--plots", "--no-progress"])
    assert rc == 0
    for name in ("mrays.png", "steps.png"):
        assert (tmp_path / name).stat().st_size > 5000
        assert f"![{name}]({name})" in (tmp_path / "report.md").read_text()


def test_cli_arguments_parse_and_reject_bad_values(capsys):
    p = argparse.ArgumentParser()
    bench.add_arguments(p)
    a = p.parse_args(["--scenes", "bunny", "office", "--opts", "none", "pet+seed", "--sizes", "32", "64",
                      "--threads", "1", "2", "--repeat", "2", "--sweep", "ablation", "--workers", "2", "--resume"])
    assert a.scenes == ["bunny", "office"] and a.sizes == [32, 64] and a.threads == [1, 2] and a.sweep == "ablation"
    assert a.workers == 2 and a.resume
    for argv, message in ((["--opts", "warp-speed"], "unknown optimization"),
                          (["--orders", "zigzag"], "unknown order"),
                          (["--scenes", "nowhere"], "unknown scene")):
        assert bench.run(p.parse_args(argv)) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err


def test_peers_without_embreex_is_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "embreex", None)  # import embreex now raises ImportError
    for argv in (["--peers"], ["peers"], ["trace"]):
        rc = bench.main(argv + ["--scenes", "bunny", "--sizes", "8", "--out", str(tmp_path), "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 2 and "needs Embree: pip install embreex" in err and err.count("\n") == 1, err
    assert not (tmp_path / "results.csv").exists()


def test_markdown_table():
    t = bench.markdown_table(["a", "b"], [[1, 0.5], ["x", float("nan")]])
    assert t.splitlines()[0] == "| a | b |"
    assert "n/a" in t


def test_sweep_plans_have_unique_stable_keys():
    for name, sw in sweeps.SWEEPS.items():
        cfg = sweeps.config(sw, {"scenes": ["bunny", "office"]})
        runs = sw.plan(cfg)
        keys = [r.key for r in runs]
        assert runs and len(set(keys)) == len(keys), name
        assert keys == [r.key for r in sw.plan(cfg)], name
    scaling = sweeps.SWEEPS["scaling"].plan(sweeps.config(sweeps.SWEEPS["scaling"]))
    assert {r.group for r in scaling} == {"resolution", "triangles", "threads"}
    assert [r.scene.label for r in scaling if r.group == "triangles"] == ["bunny", "bunny-l1", "bunny-l2", "bunny-l3", "bunny-l4"]
    trace = sweeps.SWEEPS["trace"].plan(sweeps.config(sweeps.SWEEPS["trace"], {"scenes": ["bunny"]}))
    assert [r.kind for r in trace] == ["frame", "build"] and trace[1].scene.min_triangles == 1_000_000


def test_table1_sweep_uses_the_package_thesis_figures():
    rows = [{"scene": s, "order": o, "size": 256, "coherence_count": c}
            for s in ("bunny", "sibenik") for o, c in (("scanline", 100), ("hilbert", 110))]
    text = "\n".join(sweeps.SWEEPS["table1"].sections(rows, {}))
    for s in ("bunny", "sibenik"):
        assert f"| {s} | 256 | 100 | {THESIS[s][0]} | 110 | {THESIS[s][1]} | 10 |" in text


def test_results_file_appends_flushes_and_resumes(tmp_path):
    path = tmp_path / "results.csv"
    cols = ["row_key", "x"]
    with ResultsFile(path, cols) as rf:
        assert rf.append({"row_key": "a", "x": 1})
        assert read_rows(path) == [{"row_key": "a", "x": 1}]  # on disk before close
        assert not rf.append({"row_key": "a", "x": 2})  # a key is written once
        with pytest.raises(ValueError):
            rf.append({"row_key": "b", "x": 1, "surprise": 3})  # never drops a column silently
    with open(path, "a") as fh:
        fh.write("c,")  # a torn last line (killed mid-write)
    rf = ResultsFile(path, cols, resume=True)
    assert rf.done == {"a"}
    rf.append({"row_key": "d", "x": 4.5})
    rf.close()
    assert read_rows(path) == [{"row_key": "a", "x": 1}, {"row_key": "d", "x": 4.5}]
    with pytest.raises(bench.BenchError, match="another sweep"):
        ResultsFile(path, ["row_key", "y"], resume=True)


def test_package_never_imports_benchmarks():
    for p in (REPO / "wtrace").rglob("*.py"):
        text = p.read_text()
        assert "import benchmarks" not in text and "from benchmarks" not in text, p
        assert "sys.path.insert" not in text and "sys.path.append" not in text, p


@pytest.mark.slow
def test_bench_sweeps_work_from_a_copy_outside_the_repository(tmp_path):
    """As after a normal install: only the wtrace package on the path, another working folder."""
    site = tmp_path / "site"
    shutil.copytree(REPO / "wtrace", site / "wtrace", ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(site))
    if (REPO / "scenes").is_dir():  # scenes beside the package (today) rather than inside it
        env["WTRACE_SCENES"] = str(REPO / "scenes")
    code = (
        "import sys, wtrace.bench as b; assert 'benchmarks' not in sys.modules; "
        "common = ['--scenes', 'bunny', '--sizes', '8', '--repeat', '1', '--no-progress']; "
        "assert b.main(['trace', '--no-big', '--out', 'tr'] + common) == 0; "
        "assert b.main(['--peers', '--out', 'pe', '--opts', 'all'] + common) == 0; "
        "assert 'benchmarks' not in sys.modules; print(b.__file__)"
    )
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip().splitlines()[-1].startswith(str(site))
    tr = read_rows(tmp_path / "tr" / "results.csv")
    assert tr[0]["run_kind"] == "frame" and tr[0]["embree_primary_agree"] == 1.0
    pe = read_rows(tmp_path / "pe" / "results.csv")
    assert pe[0]["wtrace_primary_agree"] == 1.0 and pe[0]["warp_mesh_primary_mrays"] > 0
    assert pe[0]["wtrace_trace_primary_steps"] > 0
    assert wtrace.__file__  # the test process itself is untouched


def test_a_new_wtrace_variant_gets_its_columns_and_report_line(monkeypatch, tmp_path):
    """The hook for more ways of tracing a frame (tile packets, BVH4): append a Variant."""
    from wtrace.bench import frames

    def no_pet(frame, bvh, opts, threads):
        h = wtrace.trace(bvh, frame.origins, frame.directions, optimizations="none")
        return h.triangle, h.steps

    monkeypatch.setattr(frames, "PRIMARY_VARIANTS", frames.PRIMARY_VARIANTS + [frames.Variant("nopet", no_pet)])
    rows, sections, path = bench.run_sweep_config("peers", {"scenes": ["bunny"], "sizes": [8], "opts": ["all"],
                                                           "repeat": 1, "out": str(tmp_path)}, progress=False)
    r = rows[0]
    assert r["nopet_primary_agree"] == 1.0 and r["nopet_primary_mrays"] > 0
    assert r["nopet_primary_steps"] >= r["wtrace_trace_primary_steps"]  # PET only removes work
    assert "nopet P Mrays/s" in "\n".join(sections) and "nopet P Mrays/s" in path.read_text()


def test_benchmark_scripts_are_thin_wrappers(tmp_path, capsys):
    from benchmarks import ablation, trace

    assert ablation.main(["--scenes", "bunny", "--sizes", "8", "--orders", "hilbert", "--opts", "none", "pet",
                          "--repeat", "1", "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    assert "## Ablation" in capsys.readouterr().out
    assert [r["optimizations"] for r in read_rows(tmp_path / "a" / "results.csv")] == ["none", "pet"]
    # The trace script keeps its own spellings --size / --order.
    assert trace.main(["--scenes", "office", "--size", "8", "--order", "morton", "--repeat", "1", "--no-big",
                       "--out", str(tmp_path / "t"), "--no-progress"]) == 0
    (row,) = read_rows(tmp_path / "t" / "results.csv")
    assert (row["scene"], row["size"], row["order"], row["run_kind"]) == ("office", 8, "morton", "frame")
    assert row["wtrace_primary_agree"] == 1.0 and row["primary_rays"] == 64


def test_each_variant_is_warmed_by_its_own_work_before_it_is_timed():
    """The first timed row of a variant carries no one-off cost: an untimed render of exactly that work comes first."""
    from probes import timed_render_probe

    from wtrace.bench import runs

    runs.clear_caches()
    plan = sweeps.cross_product("custom", dict(orders=["scanline", "hilbert"], opts=["none", "all", "pet+packet"],
                                               sizes=[8], threads=[1], repeat=2), scenes=["bunny"])
    for run, seen in zip(plan, timed_render_probe(plan)):
        calls = seen["calls"]
        assert len(calls) == run.repeat + 1, run.key  # one warm-up, then the timed renders
        assert all(c == calls[0] for c in calls), run.key  # the warm-up is the timed work itself
        assert calls[0][0][:3] == (8, 8, run.order) and seen["timed_loads"] == [], (run.key, seen["timed_loads"])
    again = timed_render_probe(plan[:1])[0]  # the same variant once more: already warm in this process
    assert len(again["calls"]) == plan[0].repeat


def test_the_triangle_sweep_builds_and_traces_each_mesh_with_the_three_tracers(tmp_path):
    """The scaling sweep's mesh runs: builds on 1 and all threads, bytes per triangle, Mrays/s of wtrace, wp, Embree."""
    from wtrace.bench.native_embree import native_embree_available
    from wtrace.bench.report import mesh_figure

    cfg = {"scenes": ["office"], "sizes": [8], "thread_size": 8, "tri_levels": [0, 1], "tri_scene": "office",
           "tri_size": 12, "threads": [1, 2], "out": str(tmp_path)}
    rows, sections, _ = bench.run_sweep_config("scaling", cfg, progress=False, plots=True)
    mesh = [r for r in rows if r["run_kind"] == "mesh"]
    office = wtrace.load_scene("office").triangle_count
    assert [r["triangles"] for r in mesh] == [office, 4 * office]  # trimesh splits each triangle in four
    on_disk = [r for r in read_rows(tmp_path / "results.csv") if r["run_kind"] == "mesh"]
    assert [r["row_key"] for r in on_disk] == [r["row_key"] for r in mesh]
    for r in on_disk:
        assert r["build_threads"] == 2 and r["primary_rays"] == 12 * 12
        for tracer in ("wtrace", "warp_mesh", "embree"):
            assert r[f"{tracer}_primary_mrays"] > 0 and r[f"{tracer}_build_s" if tracer != "wtrace" else
                                                           "wtrace_build_all_s"] > 0, tracer
        assert r["warp_mesh_primary_agree"] == 1.0 and r["embree_primary_agree"] == 1.0
        assert (r["embree_native_build_s"] > 0) if native_embree_available() else r["embree_native_build_s"] == ""
        assert r["wtrace_bytes_per_tri"] > 24  # at least the mesh itself: 12 B of vertex ids, >= 12 B of points
        assert r["wtrace_growth_bytes_per_tri"] > 0
        assert r["wtrace_packet_mrays"] > 0
    scene = wtrace.load_scene("office")
    tree = wtrace.build_bvh(scene.vertices, scene.faces)
    assert tree.nbytes / office <= mesh[0]["wtrace_bytes_per_tri"]  # the traced tree holds its traversal copies too
    text = "\n".join(sections)
    assert "## Triangle count (office subdivided)" in text and f"| {4 * office} |" in text
    assert text.count("| 0 / 0 of 144 |") == 2  # every ray names the triangle wtrace names, in both peers
    assert (tmp_path / "triangles.png").stat().st_size > 5000
    fig = mesh_figure(rows)
    build, speed = fig.axes
    assert build.get_xscale() == speed.get_xscale() == build.get_yscale() == "log"
    assert [line.get_label() for line in speed.get_lines()] == ["wtrace", "wtrace packets", "wp.Mesh", "Embree"]
    builds = 5 if native_embree_available() else 4  # native Embree 4: a build line, no trace line
    assert len(build.get_lines()) == builds and list(build.get_lines()[0].get_xdata()) == [office, 4 * office]


def test_sweep_bars_follow_the_progress_rule(capsys):
    from wtrace.bench.runner import run_plan

    plan = sweeps.cross_product("custom", dict(orders=["hilbert"], opts=["none"], sizes=[8], threads=[1], repeat=1),
                                scenes=["office"])
    quiet = run_plan(plan)  # auto: stderr is not a terminal here
    assert capsys.readouterr().err == ""
    shown = run_plan(plan, progress=True)
    assert "custom" in capsys.readouterr().err
    assert shown[0]["coherence_count"] == quiet[0]["coherence_count"]
