"""Notes and progress bars on stderr that never cost the work.

stderr is for the person watching; when it is closed (``2>&-``: ``sys.stderr`` is
None), on a full device (``/dev/full``: every write fails with ENOSPC) or a pipe
whose reader left (EPIPE), a note or a bar is dropped, never raised, so the
trace and its files go on.
"""

from __future__ import annotations

import contextlib
import os
import sys
from typing import TextIO

__all__ = ["QuietStream", "note", "quiet_stderr", "to_devnull"]

#: What a write to a closed, full or broken stream raises.
_WRITE_ERRORS = (OSError, ValueError, AttributeError)


def to_devnull(stream: TextIO | None) -> None:
    """Point ``stream``'s descriptor at /dev/null, so that what is still in its buffer, and the interpreter's
    final flush, go nowhere instead of failing again (a failed flush at exit makes the exit status 120)."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, stream.fileno())  # type: ignore[union-attr]
        finally:
            os.close(devnull)


class QuietStream:
    """A text stream that drops what it cannot write: after its first failed write it writes nothing more
    (and the stream's descriptor goes to /dev/null: see :func:`to_devnull`)."""

    def __init__(self, stream: TextIO | None) -> None:
        self._stream = stream
        self.failed = stream is None

    def write(self, text: str) -> int:
        if not self.failed:
            try:
                self._stream.write(text)  # type: ignore[union-attr]
            except _WRITE_ERRORS:
                self._fail()
        return len(text)

    def flush(self) -> None:
        if not self.failed:
            try:
                self._stream.flush()  # type: ignore[union-attr]
            except _WRITE_ERRORS:
                self._fail()

    def _fail(self) -> None:
        self.failed = True
        to_devnull(self._stream)

    def isatty(self) -> bool:
        try:
            return not self.failed and bool(self._stream.isatty())  # type: ignore[union-attr]
        except _WRITE_ERRORS:
            return False

    def fileno(self) -> int:
        if self._stream is None:
            raise OSError("stderr is closed")
        return self._stream.fileno()


def quiet_stderr() -> QuietStream:
    """The current ``sys.stderr``, wrapped so that writing to it cannot fail."""
    return QuietStream(sys.stderr)


def note(text: str) -> None:
    """``text`` as one line on stderr, flushed; dropped when stderr cannot take it."""
    stream = quiet_stderr()
    stream.write(text + "\n")
    stream.flush()
