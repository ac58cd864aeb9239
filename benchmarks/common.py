"""Shared command line of the benchmark scripts: the ``wtrace bench`` options with per-script defaults."""

from __future__ import annotations

import argparse
from pathlib import Path

from wtrace.bench import add_arguments, write_csv, write_report


def parse(argv, defaults: dict, description: str = "") -> tuple[dict, bool]:
    """Parse ``argv`` with the ``wtrace bench`` options; unset options take ``defaults``.

    Returns (config dict, progress).
    """
    p = argparse.ArgumentParser(description=description)
    add_arguments(p)
    p.add_argument("--plots-off", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    cfg = dict(defaults)
    for k in ("scenes", "orders", "opts", "sizes", "threads", "repeat", "out"):
        v = getattr(a, k)
        if v is not None:
            cfg[k] = v
    cfg["plots"] = a.plots or defaults.get("plots", False)
    return cfg, not a.no_progress


def merged(defaults: dict, overrides: dict) -> dict:
    cfg = dict(defaults)
    cfg.update({k: v for k, v in overrides.items() if v is not None})
    return cfg


def write_outputs(rows: list[dict], cfg: dict, title: str, sections: list[str] | None = None) -> Path:
    """Write ``results.csv`` and ``report.md`` into ``cfg["out"]``; return the report's path."""
    out = Path(cfg["out"])
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / "results.csv")
    return write_report(rows, out, title=title, sections=sections, plots=cfg.get("plots", False))
