"""Refuse work that cannot fit in memory, up front and with the numbers, instead of failing halfway."""

from __future__ import annotations

import os

#: Peak bytes per pixel, measured at 2048^2 (render: ~140 B strands only, packets add
#: per-light shadow arrays; coherence_map: ~110 B), rounded up.
RENDER_BYTES_PER_PIXEL = 220
COHERENCE_BYTES_PER_PIXEL = 130


def available_bytes() -> int | None:
    """Memory the OS can still give this process (MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_fits(what: str, width: int, height: int, bytes_per_pixel: int) -> None:
    """``MemoryError`` naming the estimate and what is available when ``width x height`` will not fit."""
    need = width * height * bytes_per_pixel
    have = available_bytes()
    if have is not None and need > have:
        raise MemoryError(
            f"{what} at {width}x{height} needs about {need / 2**30:.1f} GiB "
            f"({bytes_per_pixel} B per pixel); {have / 2**30:.1f} GiB is available"
        )
