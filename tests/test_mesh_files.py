"""Mesh and descriptor files: the file's face order and colours, valid files that must load, clear refusals.

Oracles: the faces and colours each test writes (hand-computed fans of its
polygons), trimesh's own reading of the same file (the same triangles), and
struct-packed binary PLY bodies.
"""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st

from wtrace import load_scene
from wtrace.scene import SceneError, load_mesh, load_mesh_colored

_GRID = [(x, y, z) for z in (0.0, 1.0) for y in (0.0, 1.0, 2.0) for x in (0.0, 1.0, 2.0)]  # 18 vertices
_KD = {"red": (1.0, 0.0, 0.0), "dark": (0.004, 0.002, 0.001), "grey": (0.5, 0.5, 0.5)}


def _tri_set(v: np.ndarray, f: np.ndarray) -> list:
    """Triangles as sorted tuples of vertex coordinates: the same geometry whatever the indexing."""
    return sorted(tuple(sorted(map(tuple, np.round(v[t], 9)))) for t in f)


@given(st.lists(st.tuples(st.sampled_from(sorted(_KD) + [None]), st.integers(3, 5), st.integers(0, 17)),
                min_size=1, max_size=12))
def test_obj_faces_keep_the_file_order_with_several_materials(tmp_path_factory, polygons):
    """Triangle k is the file's k-th triangle (a polygon's fan triangles in a row), coloured by its usemtl."""
    folder = tmp_path_factory.mktemp("obj")
    (folder / "m.mtl").write_text("".join(f"newmtl {n}\nKd {r} {g} {b}\n" for n, (r, g, b) in _KD.items()))
    lines = ["mtllib m.mtl"] + [f"v {x} {y} {z}" for x, y, z in _GRID]
    want_faces, want_colors, running = [], [], None
    for material, n, start in polygons:
        idx = [(start + 5 * k) % 18 for k in range(n)]  # distinct vertices
        if material is not None:  # a usemtl holds until the next one; faces before any have no colour
            lines.append(f"usemtl {material}")
            running = material
        lines.append("f " + " ".join(f"{i + 1}/{i + 1}" for i in idx))
        want_faces += [(idx[0], idx[k], idx[k + 1]) for k in range(1, n - 1)]
        want_colors += [_KD[running] if running else None] * (n - 2)
    (folder / "m.obj").write_text("\n".join(lines) + "\n")
    verts, faces, colors = load_mesh_colored(folder / "m.obj")
    assert faces.tolist() == [list(t) for t in want_faces]
    assert [c for c, count in colors for _ in range(count)] == want_colors
    # trimesh reads the same triangles (in its own, material-grouped order)
    tm = trimesh.load(folder / "m.obj", process=False, maintain_order=True)
    tm = tm.to_mesh() if isinstance(tm, trimesh.Scene) else tm
    assert _tri_set(verts.astype(np.float64), faces) == _tri_set(np.asarray(tm.vertices), np.asarray(tm.faces))


def test_near_black_obj_colour_is_not_white(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl dark\nKd 0.004 0.002 0.001\nnewmtl lit\nKd 1 1 1\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
                                    "usemtl dark\nf 1 2 3\nusemtl lit\nf 2 4 3\n")
    sc = load_scene(tmp_path / "m.obj")
    colors = [tuple(np.round(sc.materials[i].color, 6)) for i in sc.material_ids]
    assert colors == [(0.004, 0.002, 0.001), (1.0, 1.0, 1.0)]


def test_near_black_gltf_colour_is_not_white(tmp_path):
    """trimesh hands glTF base colours over as uint8: 1 is 1/255, not 1.0."""
    from trimesh.visual.material import PBRMaterial
    from trimesh.visual.texture import TextureVisuals

    parts = []
    for k, rgba in enumerate(([0.003, 0.002, 0.001, 1.0], [0.2, 0.4, 0.6, 1.0])):
        m = trimesh.creation.box().apply_translation([3.0 * k, 0, 0])
        m.visual = TextureVisuals(material=PBRMaterial(baseColorFactor=rgba))
        parts.append(m)
    p = tmp_path / "parts.glb"
    trimesh.Scene(parts).export(p)
    _, faces, colors = load_mesh_colored(p)
    got = sorted(np.round(c, 3).tolist() for c, _ in colors)
    assert got == [[0.004, 0.004, 0.0], [0.2, 0.4, 0.6]]  # uint8 steps of 1/255, never white
    assert sum(n for _, n in colors) == len(faces) == 24


# ------------------------------------------------------------------ PLY files
def _binary_ply(path: Path, verts, faces, face_colors, colors_first: bool) -> Path:
    props = ["property list uchar int vertex_indices", "property uchar red", "property uchar green",
             "property uchar blue"]
    if colors_first:
        props = props[1:] + props[:1]
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(verts)}", "property float x",
            "property float y", "property float z", f"element face {len(faces)}", *props, "end_header"]
    body = b"".join(struct.pack("<3f", *v) for v in verts)
    for f, c in zip(faces, face_colors):
        idx = struct.pack("<B3i", 3, *f)
        body += struct.pack("<3B", *c) + idx if colors_first else idx + struct.pack("<3B", *c)
    path.write_bytes(("\n".join(head) + "\n").encode() + body)
    return path


@pytest.mark.parametrize("colors_first", [False, True])
def test_binary_ply_with_face_colours_beside_the_index_list_loads(tmp_path, colors_first):
    faces = [(0, 1, 2), (2, 3, 0), (1, 3, 2)]
    p = _binary_ply(tmp_path / "c.ply", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], faces,
                    [(255, 0, 0), (0, 255, 0), (0, 0, 255)], colors_first)
    verts, f = load_mesh(p)
    assert f.tolist() == [list(t) for t in faces]
    tm = trimesh.load(p, process=False)
    assert np.array_equal(tm.faces, f) and np.array_equal(tm.vertices, verts)
    truncated = tmp_path / "t.ply"
    truncated.write_bytes(p.read_bytes()[:-2])
    with pytest.raises(SceneError, match="truncated"):
        load_mesh(truncated)


@pytest.mark.parametrize("fmt", ["ascii", "binary"])
def test_ply_with_an_edge_element_loads_its_triangles(tmp_path, fmt):
    """trimesh would turn the edges into a path (which needs scipy, not a wtrace dependency): wtrace reads faces."""
    verts, faces, edges = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [(0, 1, 2), (0, 2, 3)], [(0, 1), (2, 3)]
    head = ["ply", f"format {'ascii' if fmt == 'ascii' else 'binary_little_endian'} 1.0",
            f"element vertex {len(verts)}", "property float x", "property float y", "property float z",
            f"element face {len(faces)}", "property list uchar int vertex_indices",
            f"element edge {len(edges)}", "property int vertex1", "property int vertex2", "end_header"]
    if fmt == "ascii":
        body = "\n".join([" ".join(map(str, v)) for v in verts] + [f"3 {a} {b} {c}" for a, b, c in faces]
                         + [f"{a} {b}" for a, b in edges]).encode() + b"\n"
    else:
        body = (b"".join(struct.pack("<3f", *v) for v in verts) + b"".join(struct.pack("<B3i", 3, *f) for f in faces)
                + b"".join(struct.pack("<2i", *e) for e in edges))
    p = tmp_path / "e.ply"
    p.write_bytes(("\n".join(head) + "\n").encode() + body)
    sc = load_scene(p)
    assert sc.faces.tolist() == [list(t) for t in faces] and sc.vertices.tolist() == [list(v) for v in verts]


# -------------------------------------------------------- folders and names
def test_a_folder_as_a_scene_is_a_scene_error(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "d.toml").mkdir()
    for arg in (tmp_path / "meshes", str(tmp_path / "meshes") + "/", tmp_path / "d.toml"):
        with pytest.raises(SceneError, match="is a folder"):
            load_scene(arg)
    cli = subprocess.run([sys.executable, "-m", "wtrace", "info", str(tmp_path / "meshes")],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 2 and "is a folder" in cli.stderr and len(cli.stderr.strip().splitlines()) == 1


def _descriptor(path: Path, name_line: str = "") -> Path:
    (path.parent / "quad.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    path.write_text(f"""{name_line}
mesh = "quad.obj"
[camera]
eye = [0.5, 0.5, 3.0]
target = [0.5, 0.5, 0.0]
[[lights]]
position = [0.5, 2.0, 2.0]
intensity = [1.0, 1.0, 1.0]
[materials.white]
kind = "diffuse"
color = [0.8, 0.8, 0.8]
""")
    return path


@pytest.mark.parametrize("stem,name", [("my scene", "my_scene-"), ("room [v2]", "room__v2_-"),
                                       ("салон", "mesh-"), ("..hidden", "hidden-"), ("plain", "plain")])
def test_descriptor_file_names_are_sanitised_like_mesh_names(tmp_path, stem, name):
    """A stem that is not a safe file name is cleaned up and carries a hash of the original (as mesh names do)."""
    from wtrace.scene import safe_scene_name

    sc = load_scene(_descriptor(tmp_path / f"{stem}.toml"))
    assert sc.name == safe_scene_name(stem) and sc.triangle_count == 2
    assert sc.name == name if name == stem else (sc.name.startswith(name) and len(sc.name) == len(name) + 8)
    assert load_scene(tmp_path / "quad.obj").name == "quad"


def test_a_stated_descriptor_name_must_be_safe_as_written(tmp_path):
    with pytest.raises(SceneError, match="'name'.*not a safe file name"):
        load_scene(_descriptor(tmp_path / "ok.toml", 'name = "my scene"'))
    assert load_scene(_descriptor(tmp_path / "x y.toml", 'name = "chosen"')).name == "chosen"


def test_gltf_parts_keep_the_file_order(tmp_path):
    """Parts named against the alphabet (trimesh walks nodes sorted by name): ids follow the file's meshes."""
    sc = trimesh.Scene()
    for k in range(4):
        sc.add_geometry(trimesh.creation.box().apply_translation([3.0 * k, 0, 0]), geom_name=f"z{3 - k}",
                        node_name=f"n{3 - k}")
    p = tmp_path / "parts.glb"
    sc.export(p)
    verts, faces, colors = load_mesh_colored(p)
    assert [n for _, n in colors] == [12] * 4
    centres_x = verts[faces].mean(axis=1)[:, 0].reshape(4, 12).mean(axis=1)
    np.testing.assert_allclose(centres_x, [0.0, 3.0, 6.0, 9.0], atol=1e-6)
