"""Tests for wtrace.scene: bundled scenes, descriptors, mesh loading and errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

from wtrace.camera import Camera
from wtrace.scene import (
    Light,
    Material,
    Scene,
    SceneError,
    icosphere,
    list_scenes,
    load_mesh,
    load_scene,
    scene_dir,
    scene_dirs,
)

# Triangle counts from wtrace/scenes/ATTRIBUTION.md.
MESH_TRIANGLES = {
    "bunny": 69_451,
    "conference": 331_179,
    "sibenik": 75_284,
    "office": 34_000,
    "sponza": 66_450,
}
ZERO_AREA = {"conference": 53_627, "sibenik": 9}
# Scenes that are rooms: camera and lights must be inside the mesh bounds.
ROOMS = ("conference", "office", "sibenik", "sponza")
# Scanline coherence measured with embreex when the cameras were chosen
# (recorded in each descriptor's description line), 256x256 primary rays.
SCANLINE = {"bunny": 56410, "conference": 53446, "office": 60231, "sibenik": 37264, "sponza": 44254}

_SCENE_CACHE: dict[str, Scene] = {}


def _scene(name: str) -> Scene:
    if name not in _SCENE_CACHE:
        _SCENE_CACHE[name] = load_scene(name)
    return _SCENE_CACHE[name]


def _embree_ids(vertices: np.ndarray, faces: np.ndarray, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    rtcs = pytest.importorskip("embreex.rtcore_scene")
    mc = pytest.importorskip("embreex.mesh_construction")
    s = rtcs.EmbreeScene()
    mc.TriangleMesh(s, vertices[faces].astype(np.float32))
    return np.asarray(s.run(o.astype(np.float32), d.astype(np.float32), output=False))


# ------------------------------------------------------------------ bundled
def test_list_scenes_and_scene_dir() -> None:
    assert list_scenes() == sorted(MESH_TRIANGLES)
    assert (scene_dir() / "ATTRIBUTION.md").is_file()


@pytest.mark.parametrize("name", sorted(MESH_TRIANGLES))
def test_bundled_scene_loads(name: str) -> None:
    sc = _scene(name)
    doc = tomllib.loads((scene_dir() / f"{name}.toml").read_text())
    assert sc.name == name
    assert sc.path == scene_dir() / f"{name}.toml"
    assert sc.mesh_triangles == MESH_TRIANGLES[name]
    sphere_tris = sum(20 * 4 ** s.get("subdivisions", 3) for s in doc.get("spheres", []))
    assert sc.triangle_count == sc.mesh_triangles + sphere_tris
    assert sc.vertices.dtype == np.float32 and sc.vertices.ndim == 2 and sc.vertices.shape[1] == 3
    assert sc.faces.dtype == np.int32 and sc.faces.shape == (sc.triangle_count, 3)
    assert sc.material_ids.dtype == np.int32 and sc.material_ids.shape == (sc.triangle_count,)
    assert 0 <= sc.faces.min() and sc.faces.max() < len(sc.vertices)
    assert 0 <= sc.material_ids.min() and sc.material_ids.max() < len(sc.materials)
    assert np.isfinite(sc.vertices).all()
    assert isinstance(sc.camera, Camera)
    assert sc.description and "scanline" in sc.description
    lo, hi = sc.bounds
    assert lo.shape == (3,) and np.all(lo <= hi)


@pytest.mark.parametrize("name", sorted(MESH_TRIANGLES))
def test_bundled_scene_materials_and_lights(name: str) -> None:
    sc = _scene(name)
    used = {sc.materials[i].kind for i in np.unique(sc.material_ids)}
    assert {"mirror", "glass", "diffuse"} <= used
    assert 1 <= len(sc.lights) <= 3
    for light in sc.lights:
        assert isinstance(light, Light)
        assert light.position.dtype == np.float32 and light.position.shape == (3,)
        assert light.intensity.dtype == np.float32 and np.all(light.intensity > 0)
    for m in sc.materials:
        assert isinstance(m, Material) and m.color.dtype == np.float32 and m.color.shape == (3,)
        if m.kind == "glass":
            assert m.ior > 1.0
        if m.kind == "mirror":
            assert 0.0 < m.reflectivity <= 1.0
    if name in ROOMS:
        mlo = sc.vertices[: sc.faces[: sc.mesh_triangles].max() + 1].min(0)
        mhi = sc.vertices[: sc.faces[: sc.mesh_triangles].max() + 1].max(0)
        for p in [np.asarray(sc.camera.eye)] + [li.position for li in sc.lights]:
            assert np.all(p > mlo) and np.all(p < mhi), (name, p)


@pytest.mark.parametrize("name", sorted(MESH_TRIANGLES))
def test_bundled_mesh_keeps_file_order(name: str) -> None:
    sc = _scene(name)
    v, f = load_mesh(scene_dir() / f"{name}.ply")
    assert f.shape[0] == MESH_TRIANGLES[name]
    np.testing.assert_array_equal(sc.faces[: sc.mesh_triangles], f)
    np.testing.assert_array_equal(sc.vertices[: len(v)], v)
    # extra objects come after the mesh and reference only appended vertices
    assert sc.faces[sc.mesh_triangles :].min() >= len(v)
    if name in ZERO_AREA:
        t = v[f].astype(np.float64)
        area2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
        assert int((area2 == 0).sum()) == ZERO_AREA[name]


@pytest.mark.parametrize("name", sorted(MESH_TRIANGLES))
def test_bundled_camera_view_and_coherence(name: str) -> None:
    sc = _scene(name)
    o, d = sc.camera.rays(256, 256)
    ids = _embree_ids(sc.vertices, sc.faces, o, d)
    scan = int((ids[1:] == ids[:-1]).sum())
    # the recorded figure, within 1% of the image (embree vs. float rounding)
    assert abs(scan - SCANLINE[name]) <= 655, (name, scan)
    assert str(SCANLINE[name]) in sc.description
    hit = np.mean(ids >= 0)
    assert hit > (0.1 if name == "bunny" else 0.95)
    # mirror and glass objects are visible from the camera
    kinds = np.array([m.kind for m in sc.materials])[sc.material_ids[ids[ids >= 0]]]
    assert (kinds == "mirror").any() and (kinds == "glass").any()


def test_unknown_bundled_name_lists_valid_names() -> None:
    with pytest.raises(SceneError) as ei:
        load_scene("no_such_scene")
    msg = str(ei.value)
    assert "no_such_scene" in msg and "unknown" in msg
    for n in MESH_TRIANGLES:
        assert n in msg
    assert str(scene_dir()) in msg and "WTRACE_SCENES" in msg  # where it looked and how to add a folder


def test_wtrace_scenes_env_override(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _write_obj(tmp_path / "tri.obj", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(1, 2, 3)])
    _write_descriptor(tmp_path / "mine.toml", mesh="tri.obj")
    monkeypatch.setenv("WTRACE_SCENES", str(tmp_path))
    assert scene_dirs() == [tmp_path, scene_dir()]  # the variable adds a folder, searched first
    assert list_scenes() == sorted([*MESH_TRIANGLES, "mine"])
    assert load_scene("mine").triangle_count == 1
    assert load_scene("bunny").mesh_triangles == MESH_TRIANGLES["bunny"]


def test_bundled_scenes_live_in_the_package() -> None:
    import wtrace

    assert scene_dir() == Path(wtrace.__file__).parent / "scenes"
    for name in MESH_TRIANGLES:
        assert (scene_dir() / f"{name}.toml").is_file() and (scene_dir() / f"{name}.ply").is_file()


# -------------------------------------------------------------- file helpers
def _write_obj(path: Path, verts: list, faces: list) -> Path:
    lines = [f"v {x} {y} {z}" for x, y, z in verts] + ["f " + " ".join(str(i) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_ply(path: Path, verts: list, faces: list) -> Path:
    head = [
        "ply",
        "format ascii 1.0",
        f"element vertex {len(verts)}",
        "property float x",
        "property float y",
        "property float z",
        f"element face {len(faces)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    body = [f"{x} {y} {z}" for x, y, z in verts] + [f"{len(f)} " + " ".join(str(i) for i in f) for f in faces]
    path.write_text("\n".join(head + body) + "\n")
    return path


QUAD = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]

BASE_DESCRIPTOR = """\
name = "tiny"
mesh = "{mesh}"
description = "test"
default_material = "{default}"

[camera]
eye = [0.5, 0.5, 3.0]
target = [0.5, 0.5, 0.0]
up = [0.0, 1.0, 0.0]
fov = {fov}

[[lights]]
position = [0.5, 2.0, 2.0]
intensity = [1.0, 1.0, 1.0]

[materials.white]
kind = "diffuse"
color = [0.8, 0.8, 0.8]

[materials.chrome]
kind = "mirror"
color = [0.9, 0.9, 0.9]
reflectivity = 0.8

[materials.glass]
kind = "{glass_kind}"
color = [1.0, 1.0, 1.0]
ior = 1.5
{extra}
"""


def _write_descriptor(
    path: Path,
    mesh: str = "quad.ply",
    default: str = "white",
    fov: str = "45.0",
    glass_kind: str = "glass",
    extra: str = "",
) -> Path:
    path.write_text(
        BASE_DESCRIPTOR.format(mesh=mesh, default=default, fov=fov, glass_kind=glass_kind, extra=extra)
    )
    return path


# ------------------------------------------------------------- mesh loading
def test_load_mesh_keeps_order_degenerate_and_duplicates(tmp_path: Path) -> None:
    faces = [(0, 1, 2), (2, 3, 0), (0, 0, 1), (1, 2, 2), (0, 1, 2), (3, 2, 1)]
    p = _write_ply(tmp_path / "q.ply", QUAD, faces)
    v, f = load_mesh(p)
    assert v.dtype == np.float32 and v.shape == (4, 3)
    assert f.dtype == np.int32
    np.testing.assert_array_equal(f, np.array(faces))
    np.testing.assert_array_equal(v, np.array(QUAD, np.float32))


def test_load_mesh_obj_keeps_face_order(tmp_path: Path) -> None:
    p = _write_obj(tmp_path / "q.obj", QUAD, [(1, 2, 3), (3, 4, 1), (1, 1, 2)])
    v, f = load_mesh(p)
    assert f.shape == (3, 3)
    np.testing.assert_array_equal(v[f], np.array(QUAD, np.float32)[[[0, 1, 2], [2, 3, 0], [0, 0, 1]]])


def test_load_mesh_other_formats(tmp_path: Path) -> None:
    trimesh = pytest.importorskip("trimesh")
    box = trimesh.creation.box()
    ball = trimesh.creation.icosphere(1)
    ball.apply_translation([3.0, 0.0, 0.0])
    trimesh.Scene([box, ball]).export(tmp_path / "two.glb")
    box.export(tmp_path / "box.stl")
    box.export(tmp_path / "box.off")
    v, f = load_mesh(tmp_path / "two.glb")
    assert f.shape == (len(box.faces) + len(ball.faces), 3)
    assert v[:, 0].max() > 3.5  # the translated sphere is there
    for name in ("box.stl", "box.off"):
        v, f = load_mesh(tmp_path / name)
        assert f.shape == (12, 3) and v.dtype == np.float32


def test_bare_mesh_scene_camera_sees_mesh(tmp_path: Path) -> None:
    sv, sf = icosphere(2)
    sv = sv * [2.0, 1.0, 0.5] + [10.0, -3.0, 4.0]  # off-origin ellipsoid
    p = _write_obj(tmp_path / "blob.obj", sv.tolist(), (sf + 1).tolist())
    sc = load_scene(p)
    assert sc.name == "blob" and sc.path == p
    assert sc.mesh_triangles == sc.triangle_count == len(sf)
    assert len(sc.lights) == 1 and len(sc.materials) == 1
    assert sc.materials[0].kind == "diffuse"
    np.testing.assert_array_equal(sc.material_ids, 0)
    # the light is above the mesh and outside it
    assert sc.lights[0].position[1] > sc.bounds[1][1]
    # most of the central rays hit the mesh
    w = h = 32
    o, d = sc.camera.rays(w, h)
    ids = _embree_ids(sc.vertices, sc.faces, o, d).reshape(h, w)
    assert np.mean(ids[12:20, 12:20] >= 0) > 0.9
    assert ids[0, 0] == -1  # and it is not cropped: corners see background


def test_bare_mesh_str_path(tmp_path: Path) -> None:
    p = _write_ply(tmp_path / "q.ply", QUAD, [(0, 1, 2), (2, 3, 0)])
    assert load_scene(str(p)).triangle_count == 2


def test_icosphere_outward_closed() -> None:
    v, f = icosphere(3)
    assert f.shape == (1280, 3) and v.shape == (642, 3)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert np.all((n * t.mean(1)).sum(1) > 0)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # watertight


# --------------------------------------------------------------- descriptor
def test_descriptor_regions_spheres_and_defaults(tmp_path: Path) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2), (2, 3, 0)])
    extra = """
[[regions]]
material = "glass"
lo = [-1.0, -1.0, -1.0]
hi = [2.0, 2.0, 1.0]

[[regions]]   # later regions win: the first triangle's centroid (0.67, 0.33, 0)
material = "chrome"
lo = [0.5, 0.0, -1.0]
hi = [1.0, 0.5, 1.0]

[[spheres]]
center = [0.5, 0.5, 1.0]
radius = 0.25
material = "chrome"
subdivisions = 1
"""
    sc = load_scene(_write_descriptor(tmp_path / "tiny.toml", extra=extra))
    assert sc.mesh_triangles == 2 and sc.triangle_count == 2 + 80
    names = [m.name for m in sc.materials]
    assert names == ["white", "chrome", "glass"]
    assert sc.materials[sc.default_material].name == "white"
    np.testing.assert_array_equal(sc.material_ids[:2], [names.index("chrome"), names.index("glass")])
    np.testing.assert_array_equal(sc.material_ids[2:], names.index("chrome"))
    sv = sc.vertices[np.unique(sc.faces[2:])]
    np.testing.assert_allclose(np.linalg.norm(sv - [0.5, 0.5, 1.0], axis=1), 0.25, rtol=1e-6)
    chrome, glass = sc.materials[1], sc.materials[2]
    assert chrome.reflectivity == pytest.approx(0.8) and glass.ior == pytest.approx(1.5)
    assert sc.materials[0].specular == pytest.approx(0.2) and sc.materials[0].shininess == 32.0
    assert sc.camera.fov == 45.0
    np.testing.assert_array_equal(sc.lights[0].position, np.float32([0.5, 2.0, 2.0]))


def test_descriptor_mesh_path_is_relative_to_descriptor(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "sub").mkdir()
    _write_ply(tmp_path / "sub" / "quad.ply", QUAD, [(0, 1, 2)])
    d = _write_descriptor(tmp_path / "sub" / "tiny.toml")
    monkeypatch.chdir(tmp_path)
    assert load_scene(d).triangle_count == 1
    assert load_scene("sub/tiny.toml").triangle_count == 1


# ------------------------------------------------------------------- errors
def _assert_scene_error(path: Path | str, pattern: str, name: str | None = None) -> None:
    with pytest.raises(SceneError) as ei:
        load_scene(path)
    msg = str(ei.value)
    assert (name or Path(path).name) in msg, msg
    assert re.search(pattern, msg, re.I), msg


def test_error_missing_file(tmp_path: Path) -> None:
    _assert_scene_error(tmp_path / "nope.ply", "not found")
    _assert_scene_error(tmp_path / "nope.toml", "not found")
    with pytest.raises(SceneError, match="not found"):
        load_mesh(tmp_path / "nope.obj")


def test_error_corrupt_file(tmp_path: Path) -> None:
    p = tmp_path / "bad.ply"
    p.write_bytes(b"garbage\x00\x01\x02 this is not a mesh")
    _assert_scene_error(p, "cannot read")
    p2 = tmp_path / "trunc.ply"
    good = _write_ply(tmp_path / "g.ply", QUAD, [(0, 1, 2), (2, 3, 0)]).read_text()
    p2.write_text(good[: good.index("end_header") + 20])  # header promises more than is there
    _assert_scene_error(p2, "cannot read|no faces")


def test_error_empty_mesh(tmp_path: Path) -> None:
    p = _write_obj(tmp_path / "pts.obj", QUAD, [])
    _assert_scene_error(p, "no faces")
    p2 = _write_ply(tmp_path / "nofaces.ply", QUAD, [])
    _assert_scene_error(p2, "no faces")


def test_error_nonfinite_vertices(tmp_path: Path) -> None:
    p = _write_obj(tmp_path / "nan.obj", [(0, 0, 0), ("nan", 0, 0), (0, 1, 0)], [(1, 2, 3)])
    _assert_scene_error(p, "nan or infinite")
    p2 = _write_ply(tmp_path / "inf.ply", [(0, 0, 0), (1, "inf", 0), (0, 1, 0)], [(0, 1, 2)])
    _assert_scene_error(p2, "nan or infinite")


def test_error_face_index_out_of_range(tmp_path: Path) -> None:
    _assert_scene_error(_write_ply(tmp_path / "big.ply", QUAD, [(0, 1, 7)]), "out of range")
    _assert_scene_error(_write_ply(tmp_path / "neg.ply", QUAD, [(0, -1, 2)]), "out of range")
    _assert_scene_error(_write_obj(tmp_path / "big.obj", QUAD, [(1, 2, 9)]), "out of range")


def test_error_mesh_problem_reported_through_descriptor(tmp_path: Path) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 9)])
    d = _write_descriptor(tmp_path / "tiny.toml")
    _assert_scene_error(d, "quad.ply.*out of range")
    _write_descriptor(tmp_path / "gone.toml", mesh="missing.ply")
    _assert_scene_error(tmp_path / "gone.toml", "missing.ply.*not found")


@pytest.mark.parametrize(
    "kwargs,pattern",
    [
        (dict(default="gold"), "unknown material 'gold'"),
        (dict(extra='[[regions]]\nmaterial = "gold"\nlo = [0,0,0]\nhi = [1,1,1]\n'), "regions\\[0\\].*gold"),
        (dict(extra='[[spheres]]\ncenter = [0,0,0]\nradius = 1.0\nmaterial = "gold"\n'), "spheres\\[0\\].*gold"),
    ],
)
def test_error_unknown_material(tmp_path: Path, kwargs: dict, pattern: str) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    _assert_scene_error(_write_descriptor(tmp_path / "tiny.toml", **kwargs), pattern)


@pytest.mark.parametrize(
    "kwargs,pattern",
    [
        (dict(fov="200.0"), "camera.*fov"),
        (dict(fov='"wide"'), "camera.fov"),
        (dict(glass_kind="metal"), "kind"),
        (dict(extra='[[regions]]\nmaterial = "glass"\nlo = [1,1,1]\nhi = [0,0,0]\n'), "lo.*hi"),
        (dict(extra='[[regions]]\nmaterial = "glass"\nlo = [0,0]\nhi = [1,1,1]\n'), "regions\\[0\\].lo"),
        (dict(extra='[[spheres]]\ncenter = [0,0,0]\nradius = -1.0\nmaterial = "glass"\n'), "radius"),
        (dict(extra='[[spheres]]\ncenter = [0,0,0]\nradius = 1.0\nmaterial = "glass"\nsubdivisions = 9\n'),
         "subdivisions"),
        (dict(extra='[[spheres]]\nradius = 1.0\nmaterial = "glass"\n'), "missing field 'center'"),
        (dict(extra="[[lights]]\nposition = [0, 0, 0]\nintensity = [1, -1, 1]\n"), "intensity"),
        (dict(extra="[materials.odd]\nkind = \"diffuse\"\nroughness = 0.5\n"), "roughness"),
    ],
)  # fmt: skip
def test_error_bad_descriptor_fields(tmp_path: Path, kwargs: dict, pattern: str) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    _assert_scene_error(_write_descriptor(tmp_path / "tiny.toml", **kwargs), pattern)


def test_error_bad_descriptor_structure(tmp_path: Path) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    good = _write_descriptor(tmp_path / "good.toml").read_text()
    cases = {
        "syntax.toml": (good + "\n[camera\n", "invalid TOML"),
        "nocam.toml": (re.sub(r"\[camera\]\n(?:.+\n)*", "", good), "camera"),
        "nolight.toml": (re.sub(r"\[\[lights\]\]\n(?:.+\n)*", "", good), "lights"),
        "nomesh.toml": (good.replace('mesh = "quad.ply"\n', ""), "mesh"),
        "eyetarget.toml": (good.replace("target = [0.5, 0.5, 0.0]", "target = [0.5, 0.5, 3.0]"), "differ"),
        "typo.toml": (good.replace("default_material", "default_materia"), "default_materia"),
        "eyenan.toml": (good.replace("eye = [0.5, 0.5, 3.0]", "eye = [0.5, nan, 3.0]"), "eye"),
    }
    for fname, (text, pattern) in cases.items():
        p = tmp_path / fname
        p.write_text(text)
        _assert_scene_error(p, pattern)
