"""The worker plugin that ships one object to every worker of a ``distributed`` cluster (imports ``distributed``)."""

from __future__ import annotations

from distributed import WorkerPlugin

from .held import HELD

__all__ = ["Holder"]


class Holder(WorkerPlugin):
    """Keeps one shipped object on each worker under its name (:func:`wtrace.base.held.arrived` finds it).

    The scheduler keeps the plugin and gives it to every worker that joins,
    so a worker restarted after a crash holds the object before its first task.
    """

    def __init__(self, name: str, obj: object) -> None:
        self.name, self.obj = name, obj

    def setup(self, worker=None) -> None:
        HELD[self.name] = self.obj

    def teardown(self, worker=None) -> None:
        HELD.pop(self.name, None)
