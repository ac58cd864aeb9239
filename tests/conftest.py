"""Shared pytest configuration.

Headless GL must be configured before anything imports vtk / pyvista, so this
runs at conftest import time (see wtrace.gl).
"""

from __future__ import annotations

import wtrace.gl

wtrace.gl.configure_headless()

import pyvista  # noqa: E402

pyvista.OFF_SCREEN = True
