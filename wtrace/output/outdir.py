"""One run writing into one ``--out`` folder: a lock, staged files swapped in together, a partial marker.

Each file wtrace writes is atomic (:func:`wtrace.output.io.atomic_write`); this
module makes the *set* of a run's files behave the same way.

* :func:`folder_lock` holds ``OUT/.wtrace.lock`` (an ``flock``, released by the
  kernel when the process dies, so a killed run never leaves a stale lock).
  A second run into the same folder is refused in one line that names the
  process holding it.
* :class:`Staging` collects a run's files in a hidden ``OUT/.wtrace-staging-*``
  folder and moves them in with :meth:`Staging.commit`, Ctrl-C and the
  termination signals held off during the moves.  An interrupted, terminated
  or failed run leaves ``OUT`` as it was.
* :data:`PARTIAL_MARKER` (``OUT/wtrace-partial.txt``) says that the folder
  mixes two runs: it stands while a commit moves files in (and stays only if
  the process died meanwhile), and while ``wtrace bench`` appends rows in place.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..base.signals import held
from .files import OutputError, WriteError, check_out_dir, open_own_file, printable, write_text

__all__ = ["AFTER_COMMIT", "LOCK_NAME", "PARTIAL_MARKER", "FolderBusy", "Staging", "clear_partial", "folder_lock", "mark_partial",
           "staged"]

#: The lock file of a folder being written.
LOCK_NAME = ".wtrace.lock"
#: The marker of a folder whose files come from more than one run (or from an unfinished one).
PARTIAL_MARKER = "wtrace-partial.txt"
_STAGING_PREFIX = ".wtrace-staging-"


class FolderBusy(OutputError):
    """Another process is writing into the output folder."""


def _describe_this_process() -> str:
    """``pid N (command line, started T)`` as text that encodes to UTF-8 (argv bytes that are not are shown as ``\\xNN``)."""
    started = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    argv = " ".join(printable(Path(a).name if i == 0 else a) for i, a in enumerate(sys.argv)) or "python"
    return f"pid {os.getpid()} ({argv}, started {started})"


def _try_flock(path: Path):
    """An open file holding an exclusive ``flock`` on ``path``, or None when another process holds it."""
    import fcntl

    while True:
        fd = open_own_file(path, os.O_RDWR | os.O_CREAT)  # never through a link: the folder may be shared
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        try:  # the holder before us may have unlinked the file between our open and our flock
            if os.fstat(fd).st_ino == os.lstat(path).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _holder(path: Path) -> str:
    try:
        text = path.read_text(errors="replace").strip()
    except OSError:
        text = ""
    return text or "another process"


@contextlib.contextmanager
def folder_lock(out: str | os.PathLike) -> Iterator[Path]:
    """Hold ``out``'s lock for the block; the folder is created (and checked) first.

    Stale staging folders of runs that died are removed once the lock is held.

    Raises
    ------
    FolderBusy
        One line naming the folder and the process (pid, command, start time) writing into it.
    OutputError
        The folder cannot be written.
    """
    out = check_out_dir(out)
    path = out / LOCK_NAME
    try:
        fd = _try_flock(path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot lock the output folder ({exc.strerror or exc})") from None
    except ImportError:  # no fcntl (Windows): no lock
        yield out
        return
    if fd is None:
        raise FolderBusy(f"{out}: another wtrace run is writing into this folder: {_holder(path)}; "
                         "wait for it to finish or use another --out")
    try:
        with contextlib.suppress(OSError):  # the pid is a courtesy; a full disk must not stop the run
            os.ftruncate(fd, 0)
            os.write(fd, (_describe_this_process() + "\n").encode())
        for stale in out.glob(_STAGING_PREFIX + "*"):
            shutil.rmtree(stale, ignore_errors=True)
        yield out
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)


def mark_partial(out: Path, why: str) -> Path:
    """Write :data:`PARTIAL_MARKER` into ``out`` saying ``why`` the folder is incomplete."""
    return write_text(Path(out) / PARTIAL_MARKER, f"This folder is incomplete: {why}\nWritten by {_describe_this_process()}.\n")


def clear_partial(out: Path) -> None:
    """Remove :data:`PARTIAL_MARKER` from ``out`` (the folder is one run's again)."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(Path(out) / PARTIAL_MARKER)


#: The argument of the ``KeyboardInterrupt`` (or :class:`~wtrace.base.signals.Terminated`) raised for a
#: Ctrl-C (or SIGTERM, SIGHUP) held off while a commit moved files in:
#: the run's files are in place (an interrupt message must not say otherwise).
AFTER_COMMIT = "interrupted after the files were moved in"


class Staging:
    """A run's output files, written beside ``out`` in a hidden folder and moved in together.

    Parameters
    ----------
    out : path
        The destination folder (created if missing).
    what : str
        What the run writes, for the messages ("Table 1", "the coherence map").
    replaces : iterable of str
        Names of files in ``out`` that belong to the kind of run being staged
        (an earlier sweep's charts): :meth:`commit` removes those this run did
        not write, so no earlier run's file is left beside the new ones.
    """

    def __init__(self, out: str | os.PathLike, what: str, replaces: Iterable[str] = ()):
        self.out = check_out_dir(out)
        self.what = what
        self.replaces = tuple(replaces)
        self.dir = Path(tempfile.mkdtemp(prefix=_STAGING_PREFIX, dir=self.out))
        self.committed: list[Path] = []

    def final(self, path: Path) -> Path:
        """Where a staged ``path`` lands in ``out``."""
        return self.out / Path(path).relative_to(self.dir)

    def commit(self) -> list[Path]:
        """Move every staged file into ``out`` (names sorted); returns their final paths.

        :data:`PARTIAL_MARKER` stands while files move, so a process killed in
        between leaves a folder that says it mixes two runs.
        """
        names = sorted(p.name for p in self.dir.iterdir())
        moved: list[Path] = []
        # Into another run's staging folder (a map of Table 1), the signals stay live: only the
        # outer commit puts files where the user sees them, so only it may report AFTER_COMMIT.
        nested = self.out.name.startswith(_STAGING_PREFIX)
        with contextlib.nullcontext() if nested else held(AFTER_COMMIT):
            try:
                mark_partial(self.out, f"a run writing {self.what} was stopped while moving its files in; "
                                       "some files are from that run, others from an earlier one")
            except OSError as exc:
                self.discard()
                raise WriteError(exc.errno or errno.EIO, f"{_reason(exc)}; nothing in {self.out} was changed",
                                 str(self.out / PARTIAL_MARKER)) from None
            for name in names:
                try:
                    os.replace(self.dir / name, self.out / name)
                except OSError as exc:
                    raise WriteError(exc.errno or errno.EIO, f"{_reason(exc)}; {len(moved)} of {len(names)} files "
                                     f"of {self.what} were moved in, so {self.out} mixes two runs (see "
                                     f"{PARTIAL_MARKER})", str(self.out / name)) from None
                moved.append(self.out / name)
            for name in sorted(set(self.replaces) - set(names)):
                try:
                    os.unlink(self.out / name)
                except FileNotFoundError:
                    pass
                except OSError as exc:
                    raise WriteError(exc.errno or errno.EIO, f"{_reason(exc)}; the files of {self.what} were moved in, "
                                     f"but this earlier one is left beside them (see {PARTIAL_MARKER})",
                                     str(self.out / name)) from None
            clear_partial(self.out)
            self.discard()
        return moved

    def discard(self) -> None:
        """Remove the staging folder and whatever it holds."""
        shutil.rmtree(self.dir, ignore_errors=True)


def _reason(exc: OSError) -> str:
    return getattr(exc, "reason", None) or exc.strerror or str(exc)


@contextlib.contextmanager
def staged(out: str | os.PathLike, what: str, replaces: Iterable[str] = ()) -> Iterator[Staging]:
    """A :class:`Staging` for the block, committed when the block ends, discarded if it raises.

    The caller writes into ``staging.dir``; :attr:`Staging.committed` lists the
    final paths afterwards; ``replaces`` as in :class:`Staging`.  A write that fails (a full disk) is re-raised as a
    :class:`~wtrace.output.io.WriteError` naming the destination file and saying
    that nothing in ``out`` changed.
    """
    staging = Staging(out, what, replaces)
    try:
        yield staging
    except OSError as exc:
        staging.discard()
        name = exc.filename
        where = staging.final(Path(name)) if name and Path(name).is_relative_to(staging.dir) else (name or staging.out)
        raise WriteError(exc.errno or errno.EIO, f"{_reason(exc)}; {what} was not written, nothing in {staging.out} "
                                                 "was changed", str(where)) from None
    except BaseException:
        staging.discard()
        raise
    staging.committed = staging.commit()
