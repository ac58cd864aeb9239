"""Progress bars (tqdm) for long builds and frames: on a terminal only, unless asked.

Every function that can take long takes ``progress: bool | None = None``,
as scikit-learn's ``verbose`` or pooch's ``progressbar`` do, with tqdm's own
rule for the default (``disable=None``: no bar when stderr is not a terminal):

* ``None`` (auto): a bar on stderr when it is a terminal, shown only once
  the work has run ``delay`` seconds (short calls print nothing);
  the ``WTRACE_PROGRESS`` environment variable (``0`` / ``1``) overrides
  auto for the whole process (a notebook, a log file, a CI job);
* ``True``: a bar from the start, terminal or not;
* ``False``: never a bar.

A bar never changes a result: it only counts work already done.  Nor can it cost
the work: it writes through :class:`~wtrace.base.stderr.QuietStream`, so a closed
or full stderr drops the bar instead of raising (none is drawn without a stderr).
"""

from __future__ import annotations

import os

__all__ = ["AUTO_DELAY", "ENV", "bar", "check_progress", "wanted"]

#: Seconds an auto bar waits before it first draws (tqdm ``delay``): "longer than a few seconds".
AUTO_DELAY = 3.0
#: The environment variable that turns auto bars on (``1``) or off (``0``) for the whole process.
ENV = "WTRACE_PROGRESS"


def check_progress(progress: object) -> bool | None:
    """``progress`` as True, False or None (auto); ``ValueError`` for anything else."""
    if progress is None or isinstance(progress, bool):
        return progress
    raise ValueError(f"progress must be True, False or None (auto), got {progress!r}")


def wanted(progress: bool | None) -> bool | None:
    """True (forced on), False (off) or None (auto: a terminal decides), after ``WTRACE_PROGRESS``."""
    progress = check_progress(progress)
    if progress is not None:
        return progress
    env = os.environ.get(ENV, "").strip().lower()
    if env in ("1", "true", "yes", "on"):
        return True
    if env in ("0", "false", "no", "off"):
        return False
    return None


def bar(total: int | None, desc: str, progress: bool | None = None, *, unit: str = "it",
        delay: float = AUTO_DELAY, **options):
    """A ``tqdm`` bar on stderr following the ``progress`` rule above (a disabled one prints nothing).

    Auto bars wait ``delay`` seconds before drawing and vanish when closed;
    a forced bar draws at once and leaves its last line.  Use it as a context
    manager or close it.
    """
    from tqdm import tqdm

    from .stderr import quiet_stderr

    want = wanted(progress)
    stream = quiet_stderr()
    if stream.failed:  # stderr closed: nowhere to draw
        want = False
    options.setdefault("leave", want is True)
    return tqdm(total=total, desc=desc, unit=unit, disable=None if want is None else not want,
                delay=delay if want is None else 0.0, dynamic_ncols=True, file=stream, **options)
