"""Warp start-up: initialise without the CPU-only CUDA warning; load kernels with a notice.

On a machine without an NVIDIA driver, ``wp.init()`` writes "Warp CUDA
warning: Could not find or load the NVIDIA CUDA driver. GPU execution will
not be available." from native code straight to file descriptor 2; no Warp
setting turns it off.  :func:`init` sends descriptor 2 to a temporary file
while Warp initialises and writes back everything except that one line, so
real errors stay visible.

:func:`configure` sets Warp's options (no backward pass, quiet log) before
any kernel module is declared, and makes the kernel cache ready
(:func:`prepare_cache`): where Warp's own choice cannot be written (a
read-only HOME, an unwritable ``WARP_CACHE_PATH``: HPC nodes, containers),
a temporary cache for this run, with a one-line warning, instead of a
traceback at import.

:func:`load_kernels` loads (and on the first run compiles) kernel modules up
front, saying once on stderr how long a compile will take, so the pause is
explained and compile time never lands inside a timed section.
"""

from __future__ import annotations

import atexit
import glob
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterable
from typing import cast

import warp as wp

from .stderr import note

__all__ = ["CUDA_WARNING", "COMPILE_SECONDS", "CacheError", "configure", "filter_cuda_warning", "init",
           "load_kernels", "needs_compile", "prepare_cache"]

#: Start of the line dropped from Warp's start-up output.
CUDA_WARNING = b"Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"
#: Rough compile time of one kernel module on one core (3-10 s measured).
COMPILE_SECONDS = 5


def configure() -> None:
    """Warp's settings for wtrace, the one place they are set (``wtrace/__init__.py`` calls it first).

    A Warp module copies ``wp.config.enable_backward`` into its options when
    its first kernel is declared, so this runs before any kernel module is
    imported; the kernel modules themselves change no setting.
    """
    wp.config.enable_backward = False  # never differentiated; compiles a third faster
    wp.config.log_level = getattr(wp, "LOG_WARNING", 30)  # no start-up banner or per-module load lines
    prepare_cache()


class CacheError(OSError):
    """No folder can hold Warp's kernel cache: neither Warp's choice nor a temporary one is writable."""


def _writable_dir(path: str) -> None:
    """``OSError`` unless a file can be made (and removed) in ``path``, which is created if missing."""
    os.makedirs(path, exist_ok=True)
    with tempfile.TemporaryFile(dir=path):
        pass


def prepare_cache() -> str:
    """Make Warp's kernel cache ready before ``wp.init()``, and return its folder.

    Warp's choice (``WARP_CACHE_PATH``, else the user cache folder under
    HOME) when a file can be written there; otherwise a temporary folder,
    removed at exit, and one ``wtrace: warning:`` line naming the folder,
    why, and ``WARP_CACHE_PATH`` (kernels then compile again each run).
    :class:`CacheError` when not even a temporary folder can be written.
    Safe to call more than once.
    """
    from warp._src import build  # Warp's own resolution of the cache folder (what wp.init() calls)

    if _initialised():
        return cast(str, wp.config.kernel_cache_dir)
    try:
        build.init_kernel_cache(wp.config.kernel_cache_dir)
        _writable_dir(cast(str, wp.config.kernel_cache_dir))
        return cast(str, wp.config.kernel_cache_dir)
    except OSError as exc:
        where = wp.config.kernel_cache_dir or exc.filename or os.environ.get("WARP_CACHE_PATH", "")
        why = exc.strerror or str(exc)
    try:
        tmp = tempfile.mkdtemp(prefix="wtrace-warp-cache-")
        build.init_kernel_cache(tmp)
        _writable_dir(cast(str, wp.config.kernel_cache_dir))
    except OSError as exc:
        raise CacheError(f"Warp's kernel cache {where} is not writable ({why}), nor is a temporary folder "
                         f"({exc.strerror or exc}); set WARP_CACHE_PATH to a writable folder") from None
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    note(f"wtrace: warning: Warp's kernel cache {where} is not writable ({why}); kernels compile into {tmp} "
         f"for this run only (set WARP_CACHE_PATH to a writable folder to keep them)")
    return cast(str, wp.config.kernel_cache_dir)


def filter_cuda_warning(data: bytes) -> bytes:
    """``data`` without the lines that start with :data:`CUDA_WARNING`."""
    return b"".join(line for line in data.splitlines(keepends=True) if not line.startswith(CUDA_WARNING))


def _initialised() -> bool:
    from warp._src import context

    return context.runtime is not None


def init() -> None:
    """``wp.init()`` with the CPU-only CUDA warning removed from its stderr output.

    Safe to call more than once.  If file descriptor 2 cannot be redirected
    (closed, exotic platforms) Warp initialises unfiltered.
    """
    if _initialised():
        return
    try:
        saved = os.dup(2)
    except OSError:
        wp.init()
        return
    with tempfile.TemporaryFile() as tmp:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, OSError, ValueError):
                pass
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            try:
                sys.stderr.flush()
            except (AttributeError, OSError, ValueError):
                pass
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            kept = filter_cuda_warning(tmp.read())
            if kept:
                os.write(2, kept)


def needs_compile(module, device: str = "cpu") -> bool:
    """Whether ``module`` (a Warp module, e.g. ``kernel.module``) has no compiled binary in the kernel cache yet."""
    init()
    block_dim = 1 if wp.get_device(device).is_cpu else None  # Warp compiles CPU modules with block_dim 1
    folder = os.path.join(cast(str, wp.config.kernel_cache_dir), module.get_module_identifier(block_dim=block_dim))
    return not glob.glob(os.path.join(glob.escape(folder), "*.o"))


def load_kernels(kernels: Iterable, device: str = "cpu", *, notice: bool = True) -> float:
    """Load the modules of ``kernels`` now, compiling those not cached yet.

    Parameters
    ----------
    kernels : iterable of Warp kernels
        One kernel per module is enough.
    device : str
    notice : bool
        When something must compile, print once on stderr
        ``wtrace: compiling Warp kernels, once, about N s`` first.

    Returns
    -------
    float
        Seconds spent loading.
    """
    init()
    modules = list({id(k.module): k.module for k in kernels}.values())
    cold = [m for m in modules if needs_compile(m, device)]
    if cold and notice:
        note(f"wtrace: compiling Warp kernels, once, about {COMPILE_SECONDS * len(cold)} s "
             f"({len(cold)} module{'s' if len(cold) > 1 else ''}; cached in {wp.config.kernel_cache_dir})")
    start = time.perf_counter()
    for m in modules:
        wp.load_module(m, device=device)
    return time.perf_counter() - start
