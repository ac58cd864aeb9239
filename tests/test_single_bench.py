"""``python -m benchmarks.single``: its rows run and its answer check sees the wide walks agree."""

from __future__ import annotations

import pytest

pytest.importorskip("embreex")


def test_single_ray_benchmark_runs_and_checks_its_answers(capsys) -> None:
    from benchmarks.single import main

    assert main(["--sets", "rand:office", "--rays", "512", "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    assert "256-bit" in out or "-bit vectors" in out
    row = [line for line in out.splitlines() if line.startswith("| rand:office")]
    assert len(row) == 1 and row[0].endswith("| same |")
    with pytest.raises(SystemExit):
        main(["--sets", "pano:office"])
