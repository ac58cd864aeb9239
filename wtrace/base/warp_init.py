"""Warp start-up: initialise without the CPU-only CUDA warning; load kernels with a notice.

On a machine without an NVIDIA driver, ``wp.init()`` writes "Warp CUDA
warning: Could not find or load the NVIDIA CUDA driver. GPU execution will
not be available." from native code straight to file descriptor 2; no Warp
setting turns it off.  :func:`init` sends descriptor 2 to a temporary file
while Warp initialises and writes back everything except that one line, so
real errors stay visible.

:func:`configure` sets Warp's options (no backward pass, quiet log) before
any kernel module is declared.

:func:`load_kernels` loads (and on the first run compiles) kernel modules up
front, saying once on stderr how long a compile will take, so the pause is
explained and compile time never lands inside a timed section.
"""

from __future__ import annotations

import glob
import os
import sys
import tempfile
import time
from collections.abc import Iterable
from typing import cast

import warp as wp

__all__ = ["CUDA_WARNING", "COMPILE_SECONDS", "configure", "filter_cuda_warning", "init", "load_kernels",
           "needs_compile"]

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
        print(
            f"wtrace: compiling Warp kernels, once, about {COMPILE_SECONDS * len(cold)} s "
            f"({len(cold)} module{'s' if len(cold) > 1 else ''}; cached in {wp.config.kernel_cache_dir})",
            file=sys.stderr,
            flush=True,
        )
    start = time.perf_counter()
    for m in modules:
        wp.load_module(m, device=device)
    return time.perf_counter() - start
