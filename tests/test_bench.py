"""The sweep engine: a tiny sweep's CSV and report are complete and self-consistent."""

from __future__ import annotations

import argparse
import csv

import pytest

from wtrace import bench
from wtrace.coherence import coherence_map

SIZE = 32


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    rows = bench.run_sweep(["bunny"], ["hilbert"], ["none", "all"], [SIZE], [1], 1, out, progress=False)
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
    assert [r["optimizations"] for r in table] == ["none", "all"]
    assert all(float(r["seconds"]) > 0 for r in table)


def test_rows_are_consistent(sweep):
    _, _, table = sweep
    none, opt = ({k: (float(v) if k not in ("scene", "order", "optimizations") else v) for k, v in r.items()}
                 for r in table)
    for r in (none, opt):
        assert r["primary_rays"] == SIZE * SIZE
        assert r["triangles"] > 0
        for k in ("primary", "shadow", "secondary"):
            assert r[f"{k}_steps"] == r[f"{k}_nodes"] + r[f"{k}_leaves"] + r[f"{k}_tests"]
    # The optimizations change the work, never the ray tree.
    assert none["shadow_rays"] == opt["shadow_rays"]
    assert none["secondary_rays"] == opt["secondary_rays"]
    assert none["shadow_rays"] > 0
    for k in ("primary", "shadow"):
        assert none[f"{k}_steps"] >= opt[f"{k}_steps"], k
    assert none["occ_hits"] == 0
    assert none["coherence_count"] == opt["coherence_count"]


def test_coherence_count_matches_coherence_map(sweep):
    _, rows, _ = sweep
    assert rows[0]["coherence_count"] == coherence_map("bunny", SIZE, SIZE, "hilbert").count


def test_report_mentions_the_scene(sweep):
    out, _, _ = sweep
    text = (out / "report.md").read_text()
    assert "bunny" in text
    assert "| scene |" in text  # a Markdown table
    assert "Python" in text or "python" in text


def test_cli_arguments_parse_and_reject_bad_values(capsys):
    p = argparse.ArgumentParser()
    bench.add_arguments(p)
    a = p.parse_args(["--scenes", "bunny", "office", "--opts", "none", "pet+seed", "--sizes", "32", "64",
                      "--threads", "1", "2", "--repeat", "2", "--sweep", "ablation"])
    assert a.scenes == ["bunny", "office"] and a.sizes == [32, 64] and a.threads == [1, 2] and a.sweep == "ablation"
    bad = p.parse_args(["--opts", "warp-speed"])
    assert bench.run(bad) == 2
    assert "unknown optimization" in capsys.readouterr().err


def test_markdown_table():
    t = bench.markdown_table(["a", "b"], [[1, 0.5], ["x", float("nan")]])
    assert t.splitlines()[0] == "| a | b |"
    assert "n/a" in t
