"""Argument checks shared by the layers above (plain numpy, no Warp)."""

from __future__ import annotations

import numpy as np

__all__ = ["as_numbers"]


def as_numbers(value, name: str) -> np.ndarray:
    """``value`` as a float64 array if it is a real number or an array of them (not bools, not strings)."""
    a = np.asarray(value) if not isinstance(value, (str, bytes)) else None
    if a is None or a.dtype == bool or not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r:.80}")
    return a.astype(np.float64)
