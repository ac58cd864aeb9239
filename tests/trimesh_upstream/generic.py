"""Our own stand-in for trimesh's ``tests/generic.py`` (imported by its test files as ``g``).

trimesh's ray tests (``tests/test_ray.py``, ``tests/test_ray_upstream.py``) are fetched from
trimesh's source distribution at test time (tests/test_trimesh_upstream.py); that sdist ships
neither trimesh's ``generic.py`` nor its ``models/`` folder. This module provides just what those
two files use: ``np``, ``trimesh``, ``log``, ``time``, ``random``, ``data["ray_data"]`` and
``get_mesh``.

Each model those files load is a binary STL of trimesh's repository that we cannot obtain, so
``get_mesh`` builds a stand-in with ``trimesh.creation`` that has the property the tests rely on:

* ``unit_sphere.STL``: icosphere of radius 1 (test_rps subdivides it; test_empty misses it).
* ``unit_cube.STL``: watertight unit cube centred at the origin, bounds [-0.5, 0.5]^3.
  test_contains scales the vertices about the origin by 1/1.5 (all inside) and by 1.5 (all
  outside), so the origin must be strictly inside: a cube with bounds [0, 1]^3 would put the
  vertex (0, 0, 0) in both sets.
* ``7_8ths_cube.stl``: watertight 10x10x10 cube centred at the origin with the (+x, +y, +z)
  octant [0, 5]^3 removed (volume 875), built from the 2x2x2 grid of 5-unit cells. test_on_edge
  checks contains() at points on the grid's inner planes and edges.
* ``teapot.stl``: a NON-watertight mesh (uv sphere of radius 10 with a few faces removed);
  test_contain_single runs contains() on an open mesh and must not crash.
* ``featuretype.STL``: a watertight mechanical-looking part (a thick-walled tube, an annulus);
  test_issue_1362 casts one ray back at every vertex, batched and one at a time.

``get_mesh`` passes ``use_embree`` on to ``trimesh.Trimesh`` like trimesh's loader does: it only
picks which of trimesh's two engine classes the mesh gets, and the harness's conftest replaces
both of them with the engine under test.
"""

from __future__ import annotations

import logging
import time  # noqa: F401  (test_rps times its queries with g.time)

import numpy as np
import trimesh

log = logging.getLogger("trimesh")

_rng = np.random.default_rng(20240917)


def random(shape=None):
    """Uniform [0, 1) floats of ``shape`` from one seeded generator (trimesh's is ``np.random.random``)."""
    return _rng.random(shape)


def _unit_sphere():
    return trimesh.creation.icosphere(subdivisions=2, radius=1.0)


def _unit_cube():
    return trimesh.creation.box(extents=[1.0, 1.0, 1.0])


# the six faces of an axis-aligned unit cell as (axis, side, quad corners in cell units),
# each quad wound counter-clockwise seen from outside the cell
_CELL_FACES = {
    (0, 0): [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)],
    (0, 1): [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)],
    (1, 0): [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)],
    (1, 1): [(0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0)],
    (2, 0): [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)],
    (2, 1): [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
}


def _seven_eighths_cube():
    """10x10x10 cube centred at the origin less the octant [0, 5]^3, from a 2x2x2 grid of cells."""
    filled = np.ones((2, 2, 2), dtype=bool)
    filled[1, 1, 1] = False  # the (+x, +y, +z) cell
    quads = []
    for cell in np.argwhere(filled):
        for (axis, side), corners in _CELL_FACES.items():
            neighbour = cell.copy()
            neighbour[axis] += 1 if side else -1
            inside = (neighbour >= 0).all() and (neighbour <= 1).all()
            if inside and filled[tuple(neighbour)]:
                continue  # a face between two solid cells is not on the surface
            quads.append((cell + np.array(corners)) * 5.0 - 5.0)
    quads = np.array(quads)  # (n, 4, 3)
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    mesh = trimesh.Trimesh(**trimesh.triangles.to_kwargs(triangles), process=True)
    mesh.merge_vertices()
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert np.isclose(mesh.volume, 875.0)
    return mesh


def _teapot():
    mesh = trimesh.creation.uv_sphere(radius=10.0, count=[24, 24])
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[[3, 40, 41, 200, 333]] = False  # a few holes: the mesh must not be watertight
    mesh.update_faces(keep)
    mesh.remove_unreferenced_vertices()
    assert not mesh.is_watertight
    return mesh


def _featuretype():
    mesh = trimesh.creation.annulus(r_min=2.0, r_max=5.0, height=4.0, sections=24)
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


_BUILDERS = {
    "unit_sphere.STL": _unit_sphere,
    "unit_cube.STL": _unit_cube,
    "7_8ths_cube.stl": _seven_eighths_cube,
    "teapot.stl": _teapot,
    "featuretype.STL": _featuretype,
}
_CACHE: dict = {}


def get_mesh(file_name, *args, **kwargs):
    """A fresh stand-in mesh for the model ``file_name`` of trimesh's ``models/`` folder."""
    if file_name not in _BUILDERS:
        raise KeyError(f"generic.py shim has no stand-in for {file_name!r}: add one to _BUILDERS")
    if file_name not in _CACHE:
        _CACHE[file_name] = _BUILDERS[file_name]()
    base = _CACHE[file_name]
    mesh = trimesh.Trimesh(
        vertices=base.vertices.copy(),
        faces=base.faces.copy(),
        process=False,
        use_embree=kwargs.get("use_embree", True),
    )
    mesh.source.file_path = f"models/{file_name}"
    return mesh


def _ray_data(count=100):
    """trimesh's models/ray_data.json, synthesised: each mesh listed twice, seeded random rays."""
    rng = np.random.default_rng(7)
    rays = {}
    for name, build in _BUILDERS.items():
        bounds = build().bounds
        centre, size = bounds.mean(axis=0), np.ptp(bounds, axis=0)
        origins = centre + (rng.random((count, 3)) - 0.5) * size * 3.0
        # half aim at a point of the box, half anywhere
        targets = centre + (rng.random((count, 3)) - 0.5) * size
        directions = targets - origins
        directions[count // 2 :] = rng.random((count - count // 2, 3)) - 0.5
        rays[name] = {
            "ray_origins": origins.tolist(),
            "ray_directions": trimesh.unitize(directions).tolist(),
        }
    load_kwargs = [{"file_name": name} for name in _BUILDERS for _ in range(2)]
    return {"load_kwargs": load_kwargs, "rays": rays}


data = {"ray_data": _ray_data()}
