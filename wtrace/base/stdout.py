"""A command's standard output that can neither lose its work nor end it in a traceback.

``wtrace info sponza | head -1`` closes the pipe after one line; every later
write (or the interpreter's last flush) raises ``BrokenPipeError``, which
would stop a run before its files are written, or end it with "Exception
ignored" and status 120.  Under :func:`guarded`, a closed stdout silences
the rest of the output and the command carries on, as a Unix tool goes
quiet when its reader leaves.  Text the stream cannot encode (undecodable
bytes of a file name under a strict UTF-8 stream) is written escaped.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any, TextIO

from .stderr import to_devnull

__all__ = ["GuardedStdout", "guarded"]


class GuardedStdout:
    """Wraps a text stream: a broken pipe silences it for good (``closed_pipe``), unencodable text is escaped."""

    def __init__(self, stream: TextIO):
        self._stream = stream
        self.closed_pipe = False

    def write(self, text: str) -> int:
        if not self.closed_pipe:
            try:
                try:
                    self._stream.write(text)
                except UnicodeEncodeError:
                    encoding = getattr(self._stream, "encoding", None) or "utf-8"
                    self._stream.write(text.encode(encoding, "backslashreplace").decode(encoding))
            except BrokenPipeError:
                self._silence()
        return len(text)

    def flush(self) -> None:
        if not self.closed_pipe:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._silence()

    def _silence(self) -> None:
        """Drop further output; the descriptor goes to /dev/null so that the interpreter's final flush is quiet too."""
        self.closed_pipe = True
        to_devnull(self._stream)

    def __getattr__(self, name: str) -> Any:  # encoding, isatty, fileno, ...
        return getattr(self._stream, name)


@contextlib.contextmanager
def guarded() -> Iterator[GuardedStdout | None]:
    """``sys.stdout`` as a :class:`GuardedStdout` for the block (flushed at its end, then restored).

    Without a stdout at all (descriptor 1 closed: ``sys.stdout`` is None, which ``print`` skips) nothing changes.
    """
    real = sys.stdout
    if real is None:
        yield None
        return
    guard = GuardedStdout(real)
    sys.stdout = guard  # type: ignore[assignment]
    try:
        yield guard
    finally:
        guard.flush()
        if sys.stdout is guard:
            sys.stdout = real
