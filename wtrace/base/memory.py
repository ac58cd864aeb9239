"""Refuse work that cannot fit in memory, up front and with the numbers, instead of failing halfway."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import mmap
import os
from pathlib import Path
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


#: A cgroup v1 ``memory.limit_in_bytes`` at or above this means no limit (the kernel's "unlimited" is 2^63 - 4096).
CGROUP_V1_UNLIMITED = 1 << 62
#: Where the cgroup file systems are mounted: v2 (unified, or hybrid under ``unified/``) and v1's memory controller.
CGROUP_ROOT = Path("/sys/fs/cgroup")


def available_bytes() -> int | None:
    """Memory this process can still get, or None where unknown: the least of :func:`memory_rooms`."""
    rooms = memory_rooms()
    return min(rooms.values()) if rooms else None


def memory_rooms() -> dict[str, int]:
    """Bytes this process can still get under each known bound, named as the refusal message names them.

    The free memory (MemAvailable), the address-space limit (``ulimit -v``,
    RLIMIT_AS, less the address space in use) and the cgroup memory limit
    (v2 ``memory.max`` or v1 ``memory.limit_in_bytes``, less its usage, the
    tightest level of the hierarchy): a container or batch job refuses what
    the machine as a whole could give.
    """
    rooms = {"free memory": _mem_available(), "address-space limit (ulimit -v)": address_space_room(),
             "cgroup memory limit": cgroup_room()}
    return {name: max(room, 0) for name, room in rooms.items() if room is not None}


def _mem_available() -> int | None:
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


def address_space_room() -> int | None:
    """RLIMIT_AS's soft limit less this process's address space (VmSize), or None without a limit."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/status") as fh:
            used = next((int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:")), 0)
    except OSError:
        used = 0
    return soft - used


def cgroup_room(proc_cgroup: str | None = None, root: Path = CGROUP_ROOT) -> int | None:
    """Bytes left under this process's cgroup memory limits (v2 and v1), or None where none is set.

    ``proc_cgroup``: the text of ``/proc/self/cgroup`` (read when None);
    ``root``: where the cgroup file systems are mounted.  Every level from the
    process's group up to the root counts (a job's limit is often set on a
    parent); a group whose folder is not visible (another cgroup namespace)
    falls back to the mount's top, which is then the container's own group.
    """
    if proc_cgroup is None:
        try:
            proc_cgroup = Path("/proc/self/cgroup").read_text()
        except OSError:
            return None
    rooms = []
    for line in proc_cgroup.splitlines():
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, controllers, path = parts
        if controllers == "":  # v2: memory.max / memory.current
            for mount in (root, root / "unified"):
                rooms += _levels_room(mount, path, "memory.max", "memory.current")
        elif "memory" in controllers.split(","):  # v1: the memory controller's own hierarchy
            rooms += _levels_room(root / "memory", path, "memory.limit_in_bytes", "memory.usage_in_bytes")
    return min(rooms) if rooms else None


def _levels_room(mount: Path, path: str, limit_file: str, usage_file: str) -> list[int]:
    """``limit - usage`` at each level of ``path`` under ``mount`` that sets a limit."""
    group = mount / path.strip("/")
    if not group.is_dir():
        group = mount
    rooms = []
    for level in (group, *group.parents):
        if level != mount and mount not in level.parents:
            break
        limit, usage = _read_int(level / limit_file), _read_int(level / usage_file)
        if limit is not None and limit < CGROUP_V1_UNLIMITED:
            rooms.append(limit - (usage or 0))
    return rooms


def _read_int(path: Path) -> int | None:
    """The integer in a cgroup file; None when missing, unreadable or "max"."""
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


class NotEnoughMemory(MemoryError):
    """Work refused up front: its message names what it needs and what is available."""


def check_fits(what: str, width: int, height: int, bytes_per_pixel: int, extra: int = 0) -> None:
    """``MemoryError`` naming the estimate and what is available when ``width x height`` will not fit.

    ``extra``: bytes needed beyond the per-pixel ones (a streamed frame's one chunk).
    """
    check_bytes(f"{what} at {width}x{height}", width * height * bytes_per_pixel + extra,
                f"{bytes_per_pixel} B per pixel")


def check_bytes(what: str, need: int, per: str) -> None:
    """:class:`NotEnoughMemory` naming ``need`` bytes (``per`` says how they were counted) when they are not available."""
    have = available_bytes()
    if have is not None and need > have:
        raise NotEnoughMemory(f"{what} needs about {need / 2**30:.1f} GiB ({per}); {_gib(have)} is available"
                          f"{_bound(have)}")


def _gib(n: int) -> str:
    """Bytes for a message: GiB to one decimal, MiB below 1 GiB (a tight limit must not read "0.0 GiB")."""
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.4g} MiB"


def _bound(have: int) -> str:
    """`` under the <bound>`` naming what limits this process to ``have`` bytes (empty when it is the free memory)."""
    names = [name for name, room in memory_rooms().items() if room == have]
    return f" under the {names[0]}" if names and names[0] != "free memory" else ""


def out_of_memory(exc: BaseException) -> str:
    """The one-line message of an allocation that failed (``exc``: a MemoryError or Warp's allocation error)."""
    text = " ".join(str(exc).split())
    have = available_bytes()
    room = f"; {_gib(have)} is available{_bound(have)}" if have is not None else ""
    return f"out of memory ({text}){room}" if text else f"out of memory{room}"


def is_allocation_failure(exc: BaseException) -> bool:
    """Whether ``exc`` is a failed allocation: a ``MemoryError``, or the RuntimeError Warp raises for one."""
    return isinstance(exc, MemoryError) or (isinstance(exc, RuntimeError) and str(exc).startswith("Failed to allocate"))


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
