"""Waiting in tests that drive wtrace in another process: poll a condition, fail with what was awaited."""

from __future__ import annotations

import time


def wait_for(condition, timeout: float = 120.0, what: str = "") -> None:
    """Poll ``condition()`` every 5 ms until it holds; an AssertionError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)
