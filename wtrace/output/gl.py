"""Headless OpenGL set-up for pyvista / VTK.

On a machine without a display VTK must render through EGL (or OSMesa).  The
VTK wheels ship no GL library of their own: if ``libEGL.so.1`` / ``libGL.so.1``
are missing, creating a render window *segfaults the whole process*.  This
module therefore

* :func:`configure_headless` -- sets ``VTK_DEFAULT_OPENGL_WINDOW`` and
  ``PYVISTA_OFF_SCREEN`` when there is no display.  Call it before a render
  window is made (VTK reads the variable then); :mod:`wtrace.output.viz` and
  the viewer call it where they make a plotter, never on import.
* :func:`probe_rendering` -- renders a tiny scene in a *subprocess* once per
  process, so a missing GL stack becomes a :class:`RenderingUnavailable`
  exception instead of a crash.

This module imports neither vtk nor pyvista.  On Debian/Ubuntu the needed
system packages are ``libegl1 libgl1-mesa-dri``.
"""

from __future__ import annotations

import ctypes.util
import os
import signal
import subprocess
import sys
import threading

__all__ = [
    "PictureScaled",
    "RenderingUnavailable",
    "APT_PACKAGES",
    "configure_headless",
    "has_display",
    "probe_rendering",
    "rendering_available",
]

#: Debian/Ubuntu packages providing a software (llvmpipe) EGL/GL stack.
APT_PACKAGES = ("libegl1", "libgl1-mesa-dri")

_HEADLESS_ENV = {
    "VTK_DEFAULT_OPENGL_WINDOW": "vtkEGLRenderWindow",
    "PYVISTA_OFF_SCREEN": "true",
}

# Executed by ``sys.executable -c``; prints PROBE_OK on success.
_PROBE_CODE = """\
import pyvista as pv
p = pv.Plotter(off_screen=True, window_size=(16, 16))
p.add_mesh(pv.Plane(), color="red", lighting=False)
img = p.screenshot(return_img=True)
p.close()
assert img.shape[:2] == (16, 16), img.shape
print("PROBE_OK", type(p.ren_win).__name__ if p.ren_win is not None else "")
"""

_lock = threading.Lock()
_probe_result: RenderingUnavailable | bool | None = None


class PictureScaled(UserWarning):
    """Maps too large for a window were drawn at 1/k of their size (the message says k and why); see :mod:`wtrace.output.viz`."""


class RenderingUnavailable(RuntimeError):
    """Off-screen OpenGL rendering does not work in this environment."""


def has_display() -> bool:
    """Whether a window system is available.

    Returns
    -------
    bool
        True on macOS / Windows, or when ``DISPLAY`` or ``WAYLAND_DISPLAY`` is
        set; False otherwise (headless Linux).
    """
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def configure_headless() -> bool:
    """Prepare VTK / pyvista for off-screen EGL rendering if headless.

    Sets ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` and
    ``PYVISTA_OFF_SCREEN=true`` (without overriding values the user already
    set) when :func:`has_display` is False.  Must run before a render window
    is created (VTK reads ``VTK_DEFAULT_OPENGL_WINDOW`` then); if pyvista is
    already imported its ``OFF_SCREEN`` flag is also set.

    Returns
    -------
    bool
        True if the headless configuration was applied.
    """
    if has_display():
        return False
    for key, value in _HEADLESS_ENV.items():
        os.environ.setdefault(key, value)
    pv = sys.modules.get("pyvista")
    if pv is not None:
        setattr(pv, "OFF_SCREEN", True)  # noqa: B010 - pyvista's module-level switch (not in its type stubs)
    return True


def _probe_command() -> list[str]:
    """Command line of the rendering probe (monkeypatched in tests)."""
    return [sys.executable, "-c", _PROBE_CODE]


def _missing_libraries() -> list[str]:
    return [name for name in ("EGL", "GL") if ctypes.util.find_library(name) is None]


def _describe_returncode(rc: int) -> str:
    if rc < 0:
        try:
            return f"killed by signal {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return f"exit status {rc}"


def _failure(reason: str, output: str = "") -> RenderingUnavailable:
    missing = _missing_libraries()
    parts = [f"Off-screen rendering with pyvista/VTK is unavailable: {reason}."]
    if missing:
        libs = ", ".join(f"lib{m}.so" for m in missing)
        parts.append(f"Missing system OpenGL libraries: {libs}.")
    parts.append(
        "On Debian/Ubuntu install them with "
        f"`apt-get install -y {' '.join(APT_PACKAGES)}`"
        " (headless runs also need VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow"
        " -- see wtrace.output.gl.configure_headless)."
    )
    tail = output.strip()[-1500:]
    if tail:
        parts.append("Probe output (tail):\n" + tail)
    return RenderingUnavailable("\n".join(parts))


def _run_probe(timeout: float) -> None:
    env = dict(os.environ)
    if not has_display():
        for key, value in _HEADLESS_ENV.items():
            env.setdefault(key, value)
    try:
        proc = subprocess.run(
            _probe_command(),
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            errors="replace",
            timeout=timeout,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        out = exc.output if isinstance(exc.output, str) else (exc.output or b"").decode(errors="replace")
        raise _failure(f"the probe render did not finish within {timeout:g} s", out) from None
    except OSError as exc:
        raise _failure(f"could not start the probe subprocess ({exc})") from None
    if proc.returncode != 0 or "PROBE_OK" not in proc.stdout:
        why = _describe_returncode(proc.returncode)
        if proc.returncode == 0:
            why = "the probe did not report success"
        raise _failure(f"a test render in a subprocess failed ({why})", proc.stdout)


def probe_rendering(timeout: float = 60, *, force: bool = False) -> None:
    """Check that off-screen rendering works, without risking a crash.

    Runs a 16x16 off-screen pyvista render in a subprocess
    (``sys.executable -c ...``).  The outcome -- success or failure -- is cached
    for the life of the process.

    Parameters
    ----------
    timeout : float
        Seconds to wait for the probe subprocess.
    force : bool
        Ignore the cached outcome and probe again.

    Raises
    ------
    RenderingUnavailable
        If the probe crashes, fails or times out.  The message names missing
        GL libraries and the packages to install.
    """
    global _probe_result
    with _lock:
        if force or _probe_result is None:
            try:
                _run_probe(timeout)
            except RenderingUnavailable as exc:
                _probe_result = exc
            else:
                _probe_result = True
        result = _probe_result
    if isinstance(result, RenderingUnavailable):
        raise RenderingUnavailable(str(result))


def rendering_available(timeout: float = 60) -> bool:
    """:func:`probe_rendering` as a boolean (handy for ``pytest.mark.skipif``)."""
    try:
        probe_rendering(timeout)
    except RenderingUnavailable:
        return False
    return True


def _reset_probe_cache() -> None:
    """Forget the cached probe outcome (for tests)."""
    global _probe_result
    with _lock:
        _probe_result = None
