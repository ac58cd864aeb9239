"""What a worker holds of the objects shipped to it (:func:`wtrace.base.cluster.ship`), by name."""

from __future__ import annotations

__all__ = ["HELD", "Shipped", "arrived"]

#: On a worker: the objects shipped to it, by name.
HELD: dict[str, object] = {}


class Shipped:
    """The name of an object every worker holds (:class:`~.cluster_plugin.Holder`); :func:`arrived` turns it back into the object."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"Shipped({self.name!r})"

    def __dask_tokenize__(self) -> str:
        return self.name


def arrived(obj):
    """``obj`` itself, or for a :class:`Shipped` name the object this worker holds under it."""
    if not isinstance(obj, Shipped):
        return obj
    try:
        return HELD[obj.name]
    except KeyError:
        raise RuntimeError(f"this worker does not hold {obj.name} (was it shipped with this client?)") from None
