"""Termination signals take Ctrl-C's path: clean-up, one line, exit status 128 + N.

A SLURM time limit, ``docker stop`` or ``timeout`` sends SIGTERM, a closed
terminal SIGHUP; by default Python dies at once, leaving a run's hidden
staging folder and its lock's holder text.  Under :func:`as_interrupts` they
raise :class:`Terminated`, a ``KeyboardInterrupt``, so every ``finally`` and
``except KeyboardInterrupt`` that tidies up after Ctrl-C runs for them too.
:func:`held` holds all three off while a run's files move in.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["TERMINATING", "Terminated", "as_interrupts", "held"]

#: The signals that end a run from outside (besides Ctrl-C's SIGINT).
TERMINATING: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """A termination signal received by the main thread; ``signum`` says which (``name``: "SIGTERM")."""

    def __init__(self, signum: int, *args: object):
        super().__init__(*args)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(signum)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def as_interrupts() -> Iterator[None]:
    """For the block, SIGTERM and SIGHUP raise :class:`Terminated` in the main thread.

    A signal that is ignored (``nohup``) or already handled stays as it is.
    """
    previous: dict[int, Any] = {}
    if _main_thread():
        for sig in TERMINATING:
            if signal.getsignal(sig) == signal.SIG_DFL:
                previous[sig] = signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def held(after: str) -> Iterator[None]:
    """Hold off SIGINT, SIGTERM and SIGHUP for the block, then act on the first that came.

    Ctrl-C (under Python's own handler) raises ``KeyboardInterrupt(after)``, a
    signal :func:`as_interrupts` handles raises ``Terminated(signum, after)``
    (``after`` says the block was completed), another handler is called, and a
    signal under its default action is sent again (the process ends as it would
    have, after the block).  Outside the main thread nothing is held.
    """
    caught: list[int] = []
    previous: dict[int, Any] = {}
    if _main_thread():
        for sig in (signal.SIGINT, *TERMINATING):
            if signal.getsignal(sig) not in (signal.SIG_IGN, None):
                previous[sig] = signal.signal(sig, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if not caught:
        return
    first = caught[0]
    handler = previous[first]
    if handler is _raise_terminated:
        raise Terminated(first, after)
    if handler is signal.default_int_handler:
        raise KeyboardInterrupt(after)
    if handler == signal.SIG_DFL:
        os.kill(os.getpid(), first)
    elif callable(handler):
        handler(first, None)
