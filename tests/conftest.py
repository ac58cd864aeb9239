"""Shared pytest configuration: headless GL, hypothesis profiles, session-wide scene fixtures.

Headless GL must be configured before anything imports vtk / pyvista, so this
runs at conftest import time (see wtrace.output.gl).
"""

from __future__ import annotations

import pytest

import wtrace.output.gl

wtrace.output.gl.configure_headless()

import pyvista  # noqa: E402

pyvista.OFF_SCREEN = True

# trimesh_upstream/ holds the conftest and generic shim that test_trimesh_upstream.py copies next to
# trimesh's ray tests; its conftest swaps trimesh's ray engines, so our own session never loads it.
collect_ignore = ["trimesh_upstream"]

try:
    from hypothesis import HealthCheck, settings
except ModuleNotFoundError:  # the test extra is missing: only the property tests need it (and fail to import)
    settings = None
else:
    # "ci" (the default) keeps every property test to a few seconds on 2 cores; run the
    # long one locally with:  python -m pytest tests/test_properties_scene.py --hypothesis-profile=long
    settings.register_profile(
        "ci", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True
    )
    settings.register_profile("long", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    settings.load_profile("ci")


@pytest.fixture(scope="session")
def bundled_scene():
    """``bundled_scene(name)``: each bundled scene loaded once per session (scenes are read-only, so sharing is safe)."""
    from wtrace import load_scene

    cache: dict = {}

    def get(name: str):
        if name not in cache:
            cache[name] = load_scene(name)
        return cache[name]

    return get


@pytest.fixture(scope="session")
def ply_meshes():
    """``{name: (vertices, faces)}`` of the five bundled PLY files, read once per session by trimesh alone."""
    from oracles import SCENE_NAMES, load_ply

    return {name: load_ply(name) for name in SCENE_NAMES}
