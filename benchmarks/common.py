"""The one tail of every sweep script: ``wtrace bench SWEEP`` with the script's arguments."""

from __future__ import annotations

import sys


def sweep_main(sweep: str, argv: list[str] | None = None) -> int:
    """Run ``wtrace bench <sweep> <argv>`` (default ``sys.argv[1:]``); returns the exit status."""
    from wtrace.bench import main

    return main([sweep, *(sys.argv[1:] if argv is None else argv)])
