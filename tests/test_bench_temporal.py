"""``wtrace bench temporal``: rows of scenes x orbit speeds x seeding, their numbers equal to
frame_coherence_map's, the report's table and figure, and the CLI's checks (tiny images, few frames)."""

from __future__ import annotations

import csv

import pytest

import wtrace
from wtrace import bench
from wtrace.bench import sweeps
from wtrace.bench.temporal import SEEDINGS, TEMPORAL_COLUMNS


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    out = tmp_path_factory.mktemp("temporal")
    cfg = {"scenes": ["bunny"], "sizes": [12], "speeds": [1.0, 5.0], "frames": 3, "out": str(out)}
    rows, sections, path = bench.run_sweep_config("temporal", cfg, progress=False, plots=True)
    return out, rows, sections, path


def test_rows_cover_speeds_and_seedings_with_frame_coherence_map_numbers(measured) -> None:
    out, rows, sections, _ = measured
    assert len(rows) == 2 * len(SEEDINGS)
    with open(out / "results.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(rows) and set(TEMPORAL_COLUMNS) <= set(table[0])
    scene = wtrace.load_scene("bunny")
    for speed in (1.0, 5.0):
        path = wtrace.camera_path(scene, "orbit", 3, speed)
        ref = {s: wtrace.frame_coherence_map(scene, path, 12, 12, optimizations=o, frame_seed=f)
               for s, (o, f) in SEEDINGS.items()}
        for r in rows:
            if r["step_deg"] != speed:
                continue
            want = ref[r["seeding"]]
            assert r["temporal_coherence"] == pytest.approx(want.temporal_mean)  # the same for every seeding
            assert r["spatial_coherence"] == pytest.approx(want.spatial[1:].mean())
            assert r["steps_per_ray"] == pytest.approx(want.steps[1:].mean())
            assert r["ms_per_frame"] > 0 and r["frames"] == 3
    assert {r["seeding"] for r in rows} == set(SEEDINGS)
    assert rows[0]["temporal_coherence"] > 0.5


def test_report_has_the_table_and_the_figure(measured) -> None:
    out, rows, sections, path = measured
    text = path.read_text()
    assert "## Temporal coherence along orbits" in text and "steps/ray (frame)" in text
    assert "| bunny | 12 | hilbert | 1 |" in text
    assert (out / "temporal.png").stat().st_size > 5000 and "![temporal.png](temporal.png)" in text


def test_plan_keys_and_cli_checks(tmp_path, capsys) -> None:
    sw = sweeps.SWEEPS["temporal"]
    runs = sw.plan(sweeps.config(sw, {"scenes": ["bunny", "office"]}))
    assert len(runs) == 2 * 3 * 3 and len({r.key for r in runs}) == len(runs)
    assert {(r.step, r.seeding) for r in runs} == {(s, k) for s in (0.1, 1.0, 5.0) for k in SEEDINGS}
    with pytest.raises(ValueError, match="unknown seeding 'warp'"):
        sw.plan(sweeps.config(sw, {"scenes": ["bunny"], "seedings": ["warp"]}))
    for argv, message in ((["temporal", "--frames", "0"], "--frames must be >= 1"),
                          (["temporal", "--speeds", "nan"], "--speeds must be finite")):
        assert bench.main(argv + ["--scenes", "bunny", "--out", str(tmp_path), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "results.csv").exists()
