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
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "OutputError",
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
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with open(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual mode
        os.replace(tmp, path)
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
        np.savez_compressed(fh, **{k: np.asarray(v) for k, v in arrays.items()})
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
    """A file-name stem made from a scene's ``name`` that cannot leave its folder.

    Path separators and any character outside ``[A-Za-z0-9._+-]`` become
    ``_``; leading dots and underscores are dropped (no ``..``, no hidden
    files); an empty result becomes ``default``.

    Examples
    --------
    >>> safe_stem("../../x")
    'x'
    >>> safe_stem("/etc/passwd")
    'etc_passwd'
    """
    stem = _UNSAFE.sub("_", str(name)).lstrip("._")[:max_length].rstrip("._")
    return stem or default
