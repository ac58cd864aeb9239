"""Files: atomic writes, destination checks and safe file names (a leaf: imports nothing of wtrace).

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
import stat
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..base.signals import held

__all__ = [
    "OutputError",
    "WriteError",
    "atomic_write",
    "check_out_dir",
    "check_out_file",
    "open_own_file",
    "printable",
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
    """Write ``text`` to ``path`` as UTF-8, atomically; returns ``Path(path)``.

    Undecodable bytes of a file name or argument are written as ``\\xNN``
    escapes (:func:`printable`), so the file is valid UTF-8 whatever the locale.
    """
    with atomic_write(path, "w", encoding="utf-8", newline=newline) as fh:
        fh.write(printable(text))
    return Path(path)


def save_npz(path: PathLike, arrays: Mapping[str, Any]) -> Path:
    """``numpy.savez_compressed`` of ``arrays`` to exactly ``path`` (no ``.npz`` appended), atomically.

    Ctrl-C, SIGTERM and SIGHUP are held until the file is written (:func:`~wtrace.base.signals.held`): numpy's
    ``ZipFile`` is finalised inside, and an interrupt raised in a finaliser is ignored by Python, so it was lost.
    """
    with held("interrupted after a file was written"), atomic_write(path, "wb") as fh:
        named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
        np.savez_compressed(fh, **named)
    return Path(path)


def save_npy(path: PathLike, array: np.ndarray) -> Path:
    """``numpy.save`` of one array to exactly ``path``, atomically."""
    with atomic_write(path, "wb") as fh:
        np.save(fh, np.asarray(array), allow_pickle=False)
    return Path(path)


def open_own_file(path: PathLike, flags: int, mode: int = 0o666) -> int:
    """``os.open`` of a file wtrace keeps writing in place (a lock, an appended CSV), never through a link.

    An output folder may be shared, so a symbolic link there could point
    writes at any file the user can write: ``O_NOFOLLOW`` refuses a link as
    the last component, and a file with other hard links (or not a regular
    file) is refused after opening, before anything is written.  Files
    replaced whole go through :func:`atomic_write` instead, whose rename
    replaces a link rather than its target.

    Returns
    -------
    int
        The open file descriptor (close-on-exec).

    Raises
    ------
    OutputError
        One line naming ``path``: a symbolic link, a hard link or not a regular file.
    OSError
        Opening failed otherwise (permission denied, ...).
    """
    p = Path(path)
    try:  # O_NONBLOCK: a FIFO put there must not hang the run (it changes nothing for a regular file)
        fd = os.open(p, flags | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK, mode)
    except OSError:
        _refuse_foreign(p, os.lstat(p).st_mode if os.path.lexists(p) else stat.S_IFREG, 1)
        raise
    st = os.fstat(fd)
    try:
        _refuse_foreign(p, st.st_mode, st.st_nlink)
    except OutputError:
        os.close(fd)
        raise
    os.set_blocking(fd, True)
    return fd


def _refuse_foreign(p: Path, st_mode: int, links: int) -> None:
    """OutputError unless ``p`` (of ``st_mode`` with ``links`` hard links) is a plain file wtrace may write in place."""
    problem = ("is a symbolic link" if stat.S_ISLNK(st_mode) else "is not a regular file" if not stat.S_ISREG(st_mode)
               else f"has {links} hard links" if links != 1 else "")
    if problem:
        raise OutputError(f"{p}: {problem}; wtrace does not write through links or special files in an output folder "
                          "(remove it)")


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
        if parent.is_symlink() and not parent.exists():
            raise OutputError(f"{p}: cannot be used as an output folder ({parent} is a symbolic link to "
                              f"{os.readlink(parent)}, which does not exist; create that folder or remove the link)")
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


def printable(text: str) -> str:
    """``text`` as valid Unicode: the undecodable bytes Python keeps as lone surrogates in a file name or argument
    (a Latin-1 name under a UTF-8 locale) become ``\\xNN`` escapes, so it can be written to any UTF-8 file.

    >>> printable("caf\\udce9")
    'caf\\\\xe9'
    """
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a surrogate that no byte stands for
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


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
