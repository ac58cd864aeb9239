"""``wtrace coherence --shadow LIGHT --occ-keep first|closest|light``: the blocker OCC keeps, from the command line."""

from __future__ import annotations

import pytest

from wtrace.app.cli import main
from wtrace.study.shadow_coherence import shadow_coherence_map


@pytest.mark.parametrize("keep", ["closest", "light"])
def test_cli_occ_keep_reports_that_cache(capsys, keep: str) -> None:
    assert main(["coherence", "sponza", "--shadow", "0", "--size", "24", "--occ-keep", keep]) == 0
    text = capsys.readouterr().out
    ref = shadow_coherence_map("sponza", 24, 24, "hilbert", 0, occ_keep=keep)
    assert f"keeps {keep}) answered {100 * ref.occ_hit_rate:.1f}% of the rays" in text
    assert f"{ref.count} / {ref.rays} shadow rays coherent" in text


@pytest.mark.parametrize("argv, match", [
    (["coherence", "sponza", "--shadow", "0", "--occ-keep", "last"], "invalid choice: 'last'"),
    (["coherence", "sponza", "--shadow", "0", "--occ-keep", ""], "invalid choice"),
    (["coherence", "sponza", "--occ-keep", "closest"], "need --shadow LIGHT"),
])
def test_cli_bad_occ_keep_is_one_line_exit_2(capsys, argv, match: str) -> None:
    try:
        code = main(argv)
    except SystemExit as e:  # argparse usage errors
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err and match in err
