"""Argument checks shared by every layer (plain numpy, no Warp).

The convention they keep: a value of the wrong *kind* of number, or an array
of the wrong dtype, is a ``ValueError`` naming the argument (as numpy's own
casts would say); an object of the wrong *class* (a ``Camera`` expected) is a
``TypeError``.  A bool is never a number here: ``True`` as a count or a size
is a slip, not a 1.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["as_array", "as_numbers", "check_instance", "check_int", "is_int", "is_number"]

#: dtype kinds of :func:`as_array`: real numbers and integers.
REAL, INTEGER = "fiu", "iu"


def is_int(value: object) -> bool:
    """True for a Python or numpy integer, not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def is_number(value: object) -> bool:
    """True for a Python or numpy real number (integers included), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_int(value: object, name: str, lo: int | None = None, hi: int | None = None) -> int:
    """``value`` as an int in ``lo..hi`` (either end open when None), else ``ValueError`` naming it."""
    if is_int(value) and (lo is None or value >= lo) and (hi is None or value <= hi):  # type: ignore[operator]
        return int(value)  # type: ignore[call-overload]
    if lo is not None and hi is not None:
        span = f" in {lo}..{hi}"
    else:
        span = f" >= {lo}" if lo is not None else f" <= {hi}" if hi is not None else ""
    raise ValueError(f"{name} must be an int{span}, got {value!r:.80}")


def check_instance(value: object, name: str, cls: type | tuple[type, ...], what: str) -> None:
    """``TypeError`` naming ``name`` unless ``value`` is an instance of ``cls`` (``what`` says which)."""
    if not isinstance(value, cls):
        raise TypeError(f"{name} must be {what}, got {type(value).__name__}")


def as_array(value: object, name: str, kinds: str = REAL) -> np.ndarray:
    """``value`` as a numpy array (a number included) whose dtype kind is in ``kinds`` (:data:`REAL`, :data:`INTEGER`).

    No copy is made.  Strings, bools, objects, complex numbers and ragged
    lists are refused with a ``ValueError`` naming the argument, so no cast
    of numpy's truncates floats to ints or turns ``None`` into NaN.
    """
    what = "integers" if kinds == INTEGER else "real numbers"
    try:
        arr = None if isinstance(value, (str, bytes)) else np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting, or an object numpy cannot read
        arr = None
    if arr is None:
        raise ValueError(f"{name} must be {what}, got {value!r:.80}")
    if arr.dtype.kind not in kinds and not (arr.size == 0 and arr.dtype.kind == "f"):  # [] is float64 to numpy
        got = f"{value!r:.80}" if arr.ndim == 0 else f"dtype {arr.dtype}"
        raise ValueError(f"{name} must be {what}, got {got}")
    return arr


def as_numbers(value, name: str) -> np.ndarray:
    """``value`` as a float64 array if it is a real number or an array of them (not bools, not strings)."""
    return as_array(value, name).astype(np.float64)
