"""The checks of the mesh a tree is built over: shapes, types, finite values, the traceable range.

Each check is a reduction (per-axis min and max over the vertices faces use),
not a copy: on a mesh of millions of triangles the checks add no memory that
stays behind and only a few passes of time.
"""

from __future__ import annotations

import numpy as np

from ..base.checks import INTEGER, REAL, as_array
from ..base.limits import MAX_COORDINATE, MIN_EXTENT_RATIO, traceable

__all__ = ["check_mesh", "range_problem", "referenced"]


def check_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert a mesh to (float32 (V, 3), int32 (F, 3)); raise ``ValueError`` naming the argument.

    Only the vertices that faces reference are checked (a vertex no face uses
    can never be hit, so a NaN or a far-away point there changes nothing).
    Values are checked after the cast: float64 vertices beyond float32's range
    would become inf and their triangles would silently vanish.
    """
    vertices = as_array(vertices, "vertices", REAL)
    faces = as_array(faces, "faces", INTEGER)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (F, 3), got {faces.shape}")
    if len(faces) == 0:
        raise ValueError("faces is empty: a BVH needs at least one triangle")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError(f"faces index vertices out of range 0..{len(vertices) - 1}")
    lo, hi = _used_bounds(vertices, referenced(len(vertices), faces))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("vertices that faces use contain NaN or infinite values")
    with np.errstate(over="ignore", invalid="ignore"):
        v32 = np.ascontiguousarray(vertices, np.float32)
        # Rounding to float32 keeps order, so the bounds of the cast are the cast bounds.
        lo, hi = lo.astype(np.float32), hi.astype(np.float32)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("vertices overflow float32 (|coordinate| > 3.4e38)")
    problem = _bounds_problem(lo, hi)
    if problem:
        raise ValueError(f"vertices out of the traceable range: {problem}")
    return v32, np.ascontiguousarray(faces, np.int32)


def referenced(n_vertices: int, faces: np.ndarray) -> np.ndarray:
    """(V,) bool mask of the vertices that ``faces`` use (a mask, not a gather of 3F rows)."""
    used = np.zeros(n_vertices, bool)
    used[np.asarray(faces).reshape(-1)] = True
    return used


def _used_bounds(vertices: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis min and max of the used rows, in the vertices' dtype (NaN wins, as in ``np.min``); no gather.

    Reduced one column at a time: numpy's reduction over axis 0 of an (N, 3) array is ~10x slower.
    """
    cols = [vertices[:, k] for k in range(vertices.shape[1])]
    if used.all():
        return np.array([c.min() for c in cols]), np.array([c.max() for c in cols])
    big = np.inf if vertices.dtype.kind == "f" else np.iinfo(vertices.dtype).max
    small = -np.inf if vertices.dtype.kind == "f" else np.iinfo(vertices.dtype).min
    return (np.array([np.minimum.reduce(c, where=used, initial=big) for c in cols], vertices.dtype),
            np.array([np.maximum.reduce(c, where=used, initial=small) for c in cols], vertices.dtype))


def range_problem(points: np.ndarray) -> str | None:
    """Why the float32 tracer would lose hits on a mesh with these (finite) vertices, or None.

    The tracer's rule, measured in :mod:`wtrace.base.limits`: |coordinates| up to
    ``MAX_COORDINATE`` and an extent of at least ``MIN_EXTENT_RATIO`` times
    the largest |coordinate|.  A mesh of extent 0 passes: all its triangles
    have zero area and are never hit anyway.
    """
    p = np.asarray(points)
    return _bounds_problem(p.min(axis=0), p.max(axis=0))


def _bounds_problem(lo: np.ndarray, hi: np.ndarray) -> str | None:
    """:func:`range_problem` of points with these per-axis bounds (the largest |coordinate| is a bound's)."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    extent, biggest = float((hi - lo).max()), float(max(np.abs(lo).max(), np.abs(hi).max()))
    if traceable(extent, biggest):
        return None
    return (
        f"extent {extent:.3g}, largest |coordinate| {biggest:.3g}; the tracer keeps every hit only for "
        f"|coordinates| <= {MAX_COORDINATE:g} and extent >= {MIN_EXTENT_RATIO:g} x the largest |coordinate|: "
        "recentre or rescale the mesh (wtrace.RayMeshIntersector traces in such a local frame)"
    )
