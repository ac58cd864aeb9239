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

__all__ = ["ReadOnlyState"]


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
