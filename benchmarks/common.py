"""Shared command line of the benchmark scripts: the ``wtrace bench`` options with per-script defaults."""

from __future__ import annotations

import argparse

from wtrace.bench import add_arguments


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
