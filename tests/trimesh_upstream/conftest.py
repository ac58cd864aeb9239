"""Our own conftest for trimesh's ray test files (copied next to them by tests/test_trimesh_upstream.py).

``WTRACE_TRIMESH_ENGINE`` picks the ray engine every trimesh mesh gets:
``wtrace`` puts ``wtrace.RayMeshIntersector`` in place of BOTH
``trimesh.ray.ray_pyembree.RayMeshIntersector`` and ``trimesh.ray.ray_triangle.RayMeshIntersector``
(``Trimesh.__init__`` and the tests look them up as module attributes, so this reaches every mesh);
``native`` keeps trimesh's own classes, to validate the generic.py shim.
Inert where the variable is unset (e.g. when our own suite collects this folder).
"""

from __future__ import annotations

import os
import sys
import types

import pytest
import trimesh.ray

ENGINE = os.environ.get("WTRACE_TRIMESH_ENGINE", "")


def _wtrace_engine():
    try:
        from wtrace import RayMeshIntersector
    except ImportError as exc:
        raise pytest.UsageError(
            f"WTRACE_TRIMESH_ENGINE=wtrace, but wtrace.RayMeshIntersector cannot be imported ({exc})"
        ) from None
    return RayMeshIntersector


if ENGINE == "wtrace":
    STAND_IN = _wtrace_engine()
    if not trimesh.ray.has_embree:  # no embreex: give trimesh an importable ray_pyembree for wtrace
        stub = types.ModuleType("trimesh.ray.ray_pyembree")
        sys.modules[stub.__name__] = trimesh.ray.ray_pyembree = stub
        trimesh.ray.has_embree = True
    trimesh.ray.ray_pyembree.RayMeshIntersector = STAND_IN
    trimesh.ray.ray_triangle.RayMeshIntersector = STAND_IN
elif ENGINE not in ("native", ""):
    raise pytest.UsageError(f"WTRACE_TRIMESH_ENGINE must be 'wtrace' or 'native', not {ENGINE!r}")


def _engines():
    embree = trimesh.ray.ray_pyembree.RayMeshIntersector if trimesh.ray.has_embree else None
    return embree, trimesh.ray.ray_triangle.RayMeshIntersector


EXPECTED = _engines()


@pytest.fixture(autouse=True)
def _engine_still_in_place():
    """After each test: both engine attributes still name the engine under test."""
    yield
    if ENGINE:
        assert _engines() == EXPECTED, f"a test replaced trimesh's ray engine classes: {_engines()}"
