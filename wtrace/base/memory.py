"""Refuse work that cannot fit in memory, up front and with the numbers, instead of failing halfway."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import mmap
import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

#: Peak bytes per pixel, measured at 2048^2 (render: ~140 B strands only, packets add
#: per-light shadow arrays), rounded up.
RENDER_BYTES_PER_PIXEL = 220
#: coherence_map streams its rays and makes its order a block at a time, so it grows by its
#: outputs: 21 B of per-pixel results and the (x, y) int32 order it returns (8 B), rounded up.
COHERENCE_BYTES_PER_PIXEL = 32
#: ... plus one chunk's working set: its rays (float32 origins and directions), their float64
#: making in ``Camera.rays_at`` and the chunk's pixel ids, per ray of the chunk, rounded up.
COHERENCE_BYTES_PER_CHUNK_RAY = 160
#: The wavefront pass (``sort``): per bounce-ray slot (two per parent ray: origin, direction,
#: weight, parent, live flag and the packing scan's index), ...
WAVEFRONT_BYTES_PER_SLOT = 48
#: ... and per ray of a bounce batch (its rays, trace order and sort pairs, its answers and links,
#: kept until the pixels are summed and copied once for that sum), rounded up.
WAVEFRONT_BYTES_PER_RAY = 256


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


def check_fits(what: str, width: int, height: int, bytes_per_pixel: int, extra: int = 0) -> None:
    """``MemoryError`` naming the estimate and what is available when ``width x height`` will not fit.

    ``extra``: bytes needed beyond the per-pixel ones (a streamed frame's one chunk).
    """
    check_bytes(f"{what} at {width}x{height}", width * height * bytes_per_pixel + extra,
                f"{bytes_per_pixel} B per pixel")


def check_bytes(what: str, need: int, per: str) -> None:
    """``MemoryError`` naming ``need`` bytes (``per`` says how they were counted) when they are not available."""
    have = available_bytes()
    if have is not None and need > have:
        raise MemoryError(f"{what} needs about {need / 2**30:.1f} GiB ({per}); {have / 2**30:.1f} GiB is available")


def process_memory() -> dict[str, int]:
    """This process's resident bytes now (``rss``) and at most so far (``peak``), from /proc/self/status.

    Raises ``OSError`` where /proc is not there (not Linux).
    """
    keys = {"VmRSS:": "rss", "VmHWM:": "peak"}
    with open("/proc/self/status") as fh:
        found = {keys[w[0]]: int(w[1]) * 1024 for w in (line.split() for line in fh) if w and w[0] in keys}
    if len(found) != len(keys):
        raise OSError("/proc/self/status has no VmRSS / VmHWM")
    return found


def reset_peak() -> None:
    """Start the ``peak`` of :func:`process_memory` again from the resident bytes now (Linux 4.0+)."""
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")


@functools.lru_cache(maxsize=1)
def _libc():
    """The C library, or None where none is found."""
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name) if name else None
    except OSError:
        return None


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    """glibc's ``malloc_trim``, or None (another C library, or none found)."""
    return getattr(_libc(), "malloc_trim", None)


@functools.lru_cache(maxsize=1)
def _madvise():
    """The C library's ``madvise``, declared, or None where it or ``MADV_DONTNEED`` is missing."""
    fn = getattr(_libc(), "madvise", None)
    if fn is None or not hasattr(mmap, "MADV_DONTNEED"):
        return None
    fn.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    return fn


def release_free_memory() -> None:
    """Give memory freed inside the C heap back to the OS (glibc ``malloc_trim(0)``; a no-op elsewhere).

    A big build frees many temporaries of a few MiB; glibc keeps such blocks
    (holes in its heaps, per thread too) for reuse, so without this the process
    stays as large as its peak.
    """
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


def release_unwritten(arr: np.ndarray, written: int) -> None:
    """Give the OS back the whole pages of ``arr``'s buffer past its first ``written`` bytes (a no-op off Linux).

    For a C-contiguous buffer sized for the worst case of which only the front
    was written: its bytes past the front are dropped (they read as zeros
    after).  Without it, the huge pages numpy asks for on large arrays keep up
    to 2 MiB of the never-written rest resident, and the OS may later fill in
    more (``khugepaged``); the rest is also kept off huge pages from now on.
    """
    madvise = _madvise()
    if madvise is None:
        return
    page = mmap.PAGESIZE
    start = -(-(arr.ctypes.data + written) // page) * page
    end = (arr.ctypes.data + arr.nbytes) // page * page
    if end > start:
        if hasattr(mmap, "MADV_NOHUGEPAGE"):
            madvise(start, end - start, mmap.MADV_NOHUGEPAGE)
        madvise(start, end - start, mmap.MADV_DONTNEED)


def held_bytes(*roots: object) -> int:
    """Bytes of the numpy and Warp arrays reachable from ``roots``, each byte of memory counted once.

    Walks dicts, lists, tuples and Warp structs.  A CPU Warp array that wraps a
    numpy array's memory (or a view into it) shares its bytes, so spans are
    merged by address before they are summed.
    """
    spans: list[tuple[int, int]] = []
    stack = list(roots)
    seen: set[int] = set()
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        span = _span(obj)
        if span is not None:
            spans.append(span)
        elif isinstance(obj, dict):
            stack.extend(obj.values())
        elif isinstance(obj, (list, tuple)):
            stack.extend(obj)
        elif hasattr(obj, "_cls") and hasattr(obj._cls, "vars"):  # a Warp struct instance
            stack.extend(getattr(obj, name) for name in obj._cls.vars)
    total, end = 0, -1
    for lo, hi in sorted(spans):
        if hi > end:
            total += hi - max(lo, end)
            end = hi
    return total


def _span(obj: object) -> tuple[int, int] | None:
    """(first, last + 1) address of an array's memory, or None for anything else (or an empty array)."""
    import numpy as np

    if isinstance(obj, np.ndarray):
        if obj.nbytes == 0:
            return (0, 0)
        lo = obj.__array_interface__["data"][0]
        return (lo, lo + obj.nbytes)
    ptr, capacity = getattr(obj, "ptr", None), getattr(obj, "capacity", None)
    if type(obj).__name__ == "array" and isinstance(ptr, int) and isinstance(capacity, int):
        return (ptr, ptr + capacity) if ptr else (0, 0)
    return None
