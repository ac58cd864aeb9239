"""Read-only containers that stay read-only, and leave their caches behind, through pickle and copy.

``Bvh``, ``Scene``, ``Light`` and ``Material`` are immutable: their arrays
are read-only and their attributes cannot be assigned once built, so that
nothing derived from them (a scene's tree, uploads and bounds, a tree's
device copies and wide tree) can go stale.  To change one, make a new one.

Pickle and ``copy.deepcopy`` rebuild an object from its ``__dict__``, which
would bring the arrays back writeable and drag Warp device arrays along (they
cannot be pickled).  This mixin drops the caches on the way out (they are rebuilt on
demand) and re-freezes every array on the way in.
"""

from __future__ import annotations

from dataclasses import FrozenInstanceError
from typing import Any, Callable, ClassVar

import numpy as np

__all__ = ["ReadOnlyState", "frozen"]


class ReadOnlyState:
    """Mixin: attributes fixed once ``_seal`` is called; pickle and copy leave ``_TRANSIENT`` behind.

    A copy's arrays come back read-only and the copy sealed, as the original.

    ``_TRANSIENT`` maps a cache attribute to the factory of its empty value on
    the copy (``None``: the attribute is simply absent, as before first use).
    """

    _TRANSIENT: ClassVar[dict[str, Callable[[], Any] | None]] = {}
    #: What to do instead of an assignment, for the message that refuses it.
    _INSTEAD: ClassVar[str] = "make a new one"

    def _seal(self) -> None:
        """End of construction: from now on every assignment is refused (caches use ``object.__setattr__``)."""
        object.__setattr__(self, "_sealed", True)

    def __setattr__(self, key: str, value: Any) -> None:
        if self.__dict__.get("_sealed"):
            raise FrozenInstanceError(f"cannot assign to {type(self).__name__}.{key}: {self._INSTEAD}")
        object.__setattr__(self, key, value)

    def __delattr__(self, key: str) -> None:
        if self.__dict__.get("_sealed"):
            raise FrozenInstanceError(f"cannot delete {type(self).__name__}.{key}: {self._INSTEAD}")
        object.__delattr__(self, key)

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k not in self._TRANSIENT}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update({k: _arrived(v) if isinstance(v, np.ndarray) else v for k, v in state.items()})
        for key, empty in self._TRANSIENT.items():
            if empty is not None:
                self.__dict__[key] = empty()


def frozen(value: object, dtype) -> np.ndarray:
    """``value`` as a read-only C-contiguous ``dtype`` array: itself when nothing can write to it, else a copy.

    Nothing can write to an array when it and every array it views are
    read-only and the memory at the bottom is its own (or immutable bytes).
    An array that owns its memory is handed out as a view of itself, so that
    ``flags.writeable = True`` cannot turn it back on (numpy refuses that on
    a view of a read-only array).
    """
    if isinstance(value, np.ndarray) and value.dtype == dtype and value.flags.c_contiguous and _immutable(value):
        out = value
    else:
        out = np.array(value, dtype=dtype, order="C")
        out.flags.writeable = False
    return out.view() if out.base is None else out


def _arrived(arr: np.ndarray) -> np.ndarray:
    """An array fresh from pickle or deepcopy (no one else holds it): made read-only in place, not copied."""
    arr.flags.writeable = False
    return frozen(arr, arr.dtype)


def _immutable(arr: np.ndarray) -> bool:
    base: object = arr
    while isinstance(base, np.ndarray):
        if base.flags.writeable:
            return False
        base = base.base
    return base is None or isinstance(base, bytes)
