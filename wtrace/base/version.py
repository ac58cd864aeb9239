"""The installed wtrace version, for the layers that record it (output files) without importing the package's top."""

from __future__ import annotations


def installed_version() -> str:
    """The installed distribution's version; ``"0.1.0"`` for a source tree on sys.path that was never installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("wtrace")
    except PackageNotFoundError:  # a source tree on sys.path, never installed
        return "0.1.0"
