"""Bigger meshes for scaling studies: a bundled scene subdivided (vectorised, trimesh) to >= N triangles."""

from __future__ import annotations

import dataclasses

import numpy as np

import wtrace


def subdivided_scene(name: str = "bunny", min_triangles: int = 1_000_000, levels: int | None = None):
    """The scene ``name`` with every triangle split in four until it has ``min_triangles`` (or ``levels`` times).

    Camera, lights and materials are kept; material ids follow their parent
    triangle (trimesh puts a face's four children at rows 4i..4i+3).
    """
    import trimesh

    scene = wtrace.load_scene(name) if isinstance(name, str) else name
    v = np.asarray(scene.vertices, np.float64)
    f = np.asarray(scene.faces, np.int64)
    mat = np.asarray(scene.material_ids, np.int32)
    done = 0
    while (levels is None and len(f) < min_triangles) or (levels is not None and done < levels):
        v, f = trimesh.remesh.subdivide(v, f)
        mat = np.repeat(mat, 4)
        done += 1
    assert len(mat) == len(f)
    return dataclasses.replace(
        scene,
        name=f"{scene.name}-x{4 ** done}" if done else scene.name,
        vertices=np.ascontiguousarray(v, np.float32),
        faces=np.ascontiguousarray(f, np.int32),
        material_ids=mat,
        mesh_triangles=len(f),
    )
