"""Read-only containers that stay read-only, and leave their caches behind, through pickle and copy.

``Bvh``, ``Scene``, ``Light`` and ``Material`` hand out read-only arrays so
that in-place edits cannot make cached trees stale.  Pickle and
``copy.deepcopy`` rebuild an object from its ``__dict__``, which would bring
the arrays back writeable and drag Warp device arrays along (they cannot be
pickled).  This mixin drops the caches on the way out (they are rebuilt on
demand) and re-freezes every array on the way in.
"""

from __future__ import annotations

from typing import Any, Callable, ClassVar

import numpy as np

__all__ = ["ReadOnlyState", "frozen"]


class ReadOnlyState:
    """Mixin: pickle and copy without the attributes in ``_TRANSIENT``; arrays come back read-only.

    ``_TRANSIENT`` maps a cache attribute to the factory of its empty value on
    the copy (``None``: the attribute is simply absent, as before first use).
    """

    _TRANSIENT: ClassVar[dict[str, Callable[[], Any] | None]] = {}

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k not in self._TRANSIENT}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for value in state.values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        self.__dict__.update(state)
        for key, empty in self._TRANSIENT.items():
            if empty is not None:
                self.__dict__[key] = empty()


def frozen(value: object, dtype) -> np.ndarray:
    """``value`` as a read-only C-contiguous ``dtype`` array: itself when nothing can write to it, else a copy.

    Nothing can write to an array when it and every array it views are
    read-only and the memory at the bottom is its own (or immutable bytes).
    """
    if isinstance(value, np.ndarray) and value.dtype == dtype and value.flags.c_contiguous and _immutable(value):
        return value
    out = np.array(value, dtype=dtype, order="C")
    out.flags.writeable = False
    return out


def _immutable(arr: np.ndarray) -> bool:
    base: object = arr
    while isinstance(base, np.ndarray):
        if base.flags.writeable:
            return False
        base = base.base
    return base is None or isinstance(base, bytes)
