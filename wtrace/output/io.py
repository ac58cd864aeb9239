"""Output files: atomic writes, destination checks and safe file names.

Every file wtrace writes (PNG maps and renders, ``.npz``/``.npy`` arrays,
Table 1's Markdown and CSV) goes through :func:`atomic_write`: the bytes go to
a temporary file in the destination's folder, which is flushed, synced and
renamed over the destination with :func:`os.replace`.  A full disk or a crash
mid-write leaves the old file (or none), never a truncated one.

The command line checks its ``--out`` destination with :func:`check_out_dir` /
:func:`check_out_file` *before* computing anything, so an unwritable folder
costs one line and exit status 2, not a traceback after the work.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "OutputError",
    "WriteError",
    "atomic_write",
    "check_out_dir",
    "check_out_file",
    "safe_stem",
    "save_npy",
    "save_npz",
    "write_bytes",
    "write_text",
]

PathLike = str | os.PathLike


class OutputError(ValueError):
    """An output destination cannot be written; the message names the path and the reason."""


class WriteError(OSError):
    """Writing a file failed (a full disk, an I/O error); ``filename`` is the file, ``strerror`` what was left undone.

    ``reason`` is the bare cause ("No space left on device").
    """

    def __init__(self, code: int, message: str, filename: str, reason: str | None = None):
        super().__init__(code, message, filename)
        self.reason = reason or message


def _write_failed(exc: OSError, path: Path) -> WriteError:
    """``exc`` (raised while writing ``path``'s temporary file) as a :class:`WriteError` naming ``path``.

    numpy reports a short write without an errno ("12288 requested and 992
    written"): that is a full disk as far as the user can act on it.
    """
    if isinstance(exc, WriteError):
        return exc
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno is None and "requested and" in reason:
        reason = f"No space left on device? ({reason})"
    code = exc.errno or errno.ENOSPC
    return WriteError(code, f"{reason}; the file was not written (an earlier one is kept)", str(path), reason)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path: PathLike, mode: str = "wb", **open_kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it over ``path``.

    Parameters
    ----------
    path : str or PathLike
        Destination file.  Its folder must exist (see :func:`check_out_dir`).
    mode : {"wb", "w"}
        Binary or text.
    **open_kwargs
        Passed to :func:`open` (``encoding``, ``newline``).

    Yields
    ------
    file object
        Write to it; do not close it.  If the block raises, the temporary
        file is removed and ``path`` is untouched.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise _write_failed(exc, path) from None
    try:
        with open(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual mode
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _write_failed(exc, path) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_bytes(path: PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``Path(path)``."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def write_text(path: PathLike, text: str, *, newline: str | None = None) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically; returns ``Path(path)``."""
    with atomic_write(path, "w", encoding="utf-8", newline=newline) as fh:
        fh.write(text)
    return Path(path)


def save_npz(path: PathLike, arrays: Mapping[str, Any]) -> Path:
    """``numpy.savez_compressed`` of ``arrays`` to exactly ``path`` (no ``.npz`` appended), atomically."""
    with atomic_write(path, "wb") as fh:
        named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
        np.savez_compressed(fh, **named)
    return Path(path)


def save_npy(path: PathLike, array: np.ndarray) -> Path:
    """``numpy.save`` of one array to exactly ``path``, atomically."""
    with atomic_write(path, "wb") as fh:
        np.save(fh, np.asarray(array), allow_pickle=False)
    return Path(path)


def check_out_dir(path: PathLike) -> Path:
    """Make sure ``path`` is (or can become) a folder wtrace can write files into.

    Creates the folder (and its parents) if missing, then creates and removes
    a probe file in it.

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        One line naming the path: a file is in the way, permission denied,
        read-only file system, ...
    """
    p = Path(path)
    for parent in (p, *p.parents):
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{p}: cannot be used as an output folder ({parent} is a file)")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p, prefix=".wtrace-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{p}: output folder is not writable ({exc.strerror or exc})") from None
    return p


def check_out_file(path: PathLike, suffixes: tuple[str, ...]) -> Path:
    """Check an output file name: a supported extension and a writable folder.

    Parameters
    ----------
    path : str or PathLike
    suffixes : tuple of str
        Accepted extensions, lower case with the dot (``(".png", ".npz")``).

    Raises
    ------
    OutputError
        Unsupported extension (the message lists the supported ones), the
        path is a folder, or its folder cannot be written.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in suffixes:
        what = f"extension {p.suffix!r}" if p.suffix else "no extension"
        raise OutputError(f"{p}: {what} is not a supported output format (use {', '.join(suffixes)})")
    if p.is_dir():
        raise OutputError(f"{p}: is a folder, expected a file name")
    check_out_dir(p.parent if str(p.parent) else Path("."))
    return p


_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def safe_stem(name: str, default: str = "scene", max_length: int = 100) -> str:
    """A file-name stem made from a scene's ``name`` that cannot leave its folder, distinct for distinct names.

    A name that is already a safe stem (letters, digits, ``_ . + -``, not
    starting with a dot, at most ``max_length`` characters, as every loaded
    scene's name is) is its own stem.  Any other name has path separators
    and characters outside ``[A-Za-z0-9._+-]`` replaced by ``_``, leading
    dots dropped (no ``..``, no hidden files), and a hash of the full name
    appended, so two names never share a stem: ``網格`` and ``модель`` do not
    both become ``scene``.

    Examples
    --------
    >>> safe_stem("sponza")
    'sponza'
    >>> safe_stem("../../x")
    '_.._x-9bdbf20b'
    >>> safe_stem("網格")
    'scene-524cf932'
    """
    name = str(name)
    stem = _UNSAFE.sub("_", name).lstrip(".")
    if stem == name and 0 < len(stem) <= max_length:
        return stem
    digest = hashlib.sha1(name.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    stem = stem[: max_length - 9].rstrip(".")
    if not re.search(r"[A-Za-z0-9]", stem):
        stem = default
    return f"{stem}-{digest}"


# --------------------------------------------------------------------------- #
# Result files (formats documented in docs/formats.md)
# --------------------------------------------------------------------------- #
#: Extensions ``wtrace render --out`` writes.
RENDER_FORMATS: tuple[str, ...] = (".png", ".npz", ".npy")


def metadata(result: Any, *, kind: str, camera: Any = None, optimizations: str | None = None,
             strand: int | None = None) -> dict[str, np.ndarray]:
    """The metadata keys every wtrace ``.npz`` carries (see docs/formats.md).

    Parameters
    ----------
    result : CoherenceResult or RenderResult
    kind : {"coherence", "render"}
    camera : Camera, optional
        The camera the result was traced with (``eye``, ``target``, ``up``, ``fov``).
    optimizations : str, optional
        Canonical switch name; default ``result.optimizations``.
    strand : int, optional
        Rays per strand; default ``result.strand``; -1 when unknown (the
        renderer's default strand length).
    """
    import warp

    from .. import __version__

    opt = optimizations if optimizations is not None else str(result.optimizations)
    if strand is None:
        strand = int(result.strand) if hasattr(result, "strand") else -1
    meta: dict[str, Any] = {
        "kind": np.str_(kind),
        "scene": np.str_(result.scene),
        "order": np.str_(result.order),
        "width": np.int64(result.width),
        "height": np.int64(result.height),
        "strand": np.int64(strand),
        "optimizations": np.str_(opt),
        "wtrace_version": np.str_(__version__),
        "warp_version": np.str_(warp.__version__),
    }
    if camera is not None:
        meta.update(
            camera_eye=np.asarray(camera.eye, np.float64),
            camera_target=np.asarray(camera.target, np.float64),
            camera_up=np.asarray(camera.up, np.float64),
            camera_fov=np.float64(camera.fov),
        )
    return meta


def coherence_arrays(result: Any, *, camera: Any = None, optimizations: str = "pet+seed") -> dict[str, np.ndarray]:
    """Arrays and metadata of a ``CoherenceResult`` as saved in its ``.npz``.

    ``optimizations`` names the ``pet``/``seed`` switches it was traced with
    (``coherence_map``'s default is both).  The hit distance ``t`` is saved
    when the result carries one.
    """
    arrays = {k: getattr(result, k) for k in ("same", "triangle", "nodes", "leaves", "tests", "order_xy")}
    t = getattr(result, "t", None)  # CoherenceResult has no hit distance yet
    if t is not None:
        arrays["t"] = t
    return {**arrays, **metadata(result, kind="coherence", camera=camera, optimizations=optimizations)}


def render_arrays(result: Any, *, camera: Any = None, strand: int | None = None) -> dict[str, np.ndarray]:
    """Float image, per-pixel arrays and metadata of a ``RenderResult`` as saved in its ``.npz``."""
    keys = ("image", "triangle", "primary", "shadow", "secondary", "shadow_rays", "secondary_rays", "occ_hits")
    arrays = {k: getattr(result, k) for k in keys}
    t = getattr(result, "t", None)  # RenderResult has no hit distance yet
    if t is not None:
        arrays["t"] = t
    arrays["threads"] = np.int64(result.threads)
    arrays["seconds"] = np.float64(result.seconds)
    return {**arrays, **metadata(result, kind="render", camera=camera, strand=strand)}


def write_render(path: PathLike, result: Any, *, camera: Any = None, strand: int | None = None) -> Path:
    """Write a render to ``path`` in the format its extension names (:data:`RENDER_FORMATS`).

    ``.png``: the tone-mapped 8-bit image; ``.npy``: the (H, W, 3) float32
    linear image; ``.npz``: :func:`render_arrays`.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".png":
        from .png import to_rgb_uint8, write_png

        return write_png(p, to_rgb_uint8(result.image))
    if suffix == ".npy":
        return save_npy(p, np.asarray(result.image, np.float32))
    if suffix == ".npz":
        return save_npz(p, render_arrays(result, camera=camera, strand=strand))
    raise OutputError(f"{p}: extension {p.suffix!r} is not a supported output format (use {', '.join(RENDER_FORMATS)})")


def write_coherence(result: Any, out_dir: PathLike, *, camera: Any = None, png: bool = True,
                    optimizations: str = "pet+seed") -> list[Path]:
    """Write ``<scene>_<order>.npz`` and, when rendering works, the map ``<scene>_<order>.png``.

    The stem is :func:`safe_stem` of the scene name, so the files stay in
    ``out_dir`` whatever the name.  A machine without a GL library gets the
    ``.npz`` and a warning instead of a crash.

    Returns
    -------
    list of Path
        The files written.
    """
    stem = f"{safe_stem(result.scene)}_{safe_stem(result.order)}"
    arrays = coherence_arrays(result, camera=camera, optimizations=optimizations)

    def draw(path: Path) -> None:
        from .viz import coherence_plot

        coherence_plot(result, screenshot=path).close()

    return _write_npz_and_map(out_dir, stem, arrays, draw if png else None, "coherence map")


def shadow_coherence_arrays(result: Any, *, camera: Any = None) -> dict[str, np.ndarray]:
    """Arrays and metadata of a ``ShadowCoherenceResult`` as saved in its ``.npz``."""
    keys = ("sends", "same", "occluder", "blocked", "occ", "nodes", "leaves", "tests", "order_xy", "sequence",
            "trace_order")
    arrays = {k: getattr(result, k) for k in keys}
    arrays.update(light=np.int64(result.light), occ_cache=np.str_(result.occ_cache),
                  shadow_order=np.str_(result.shadow_order), seconds=np.float64(result.seconds))
    return {**arrays, **metadata(result, kind="shadow_coherence", camera=camera)}


def write_shadow_coherence(result: Any, out_dir: PathLike, *, camera: Any = None, png: bool = True) -> list[Path]:
    """Write ``<scene>_<order>_shadow<L>.npz`` and, when rendering works, its map ``.png`` (coherence beside OCC outcomes).

    Returns
    -------
    list of Path
        The files written.
    """
    stem = f"{safe_stem(result.scene)}_{safe_stem(result.order)}_shadow{int(result.light)}"

    def draw(path: Path) -> None:
        from .viz import shadow_coherence_plot

        shadow_coherence_plot(result, "both", screenshot=path).close()

    return _write_npz_and_map(out_dir, stem, shadow_coherence_arrays(result, camera=camera), draw if png else None,
                              "shadow coherence map")


def _write_npz_and_map(out_dir: PathLike, stem: str, arrays: dict, draw, what: str) -> list[Path]:
    """``<stem>.npz`` in ``out_dir``, then ``draw(<stem>.png)`` unless ``draw`` is None; the pair moves in together.

    Both files are written aside (:func:`wtrace.output.outdir.staged`), so an
    interrupted or failed write never leaves one run's ``.npz`` beside another
    run's ``.png``.  A machine without a GL library gets the ``.npz`` and a
    warning instead of a crash.
    """
    import warnings

    from .gl import RenderingUnavailable
    from .outdir import staged

    with staged(out_dir, f"the {what} ({stem}.npz, .png)") as st:
        written = [save_npz(st.dir / f"{stem}.npz", arrays)]
        if draw is not None:
            png = st.dir / f"{stem}.png"
            try:
                draw(png)
                written.append(png)
            except RenderingUnavailable as e:
                warnings.warn(f"{what} PNG skipped: {e}", stacklevel=3)
    return [st.final(p) for p in written]
