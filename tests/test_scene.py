"""Tests for wtrace.scene: bundled scenes, descriptors, mesh loading and errors."""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

from wtrace.geometry.camera import Camera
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

# Triangle counts from scenes/ATTRIBUTION.md.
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
def test_bundled_scene_loads(name: str, bundled_scene) -> None:
    sc = bundled_scene(name)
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
def test_bundled_scene_materials_and_lights(name: str, bundled_scene) -> None:
    sc = bundled_scene(name)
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
def test_bundled_mesh_keeps_file_order(name: str, bundled_scene) -> None:
    sc = bundled_scene(name)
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
def test_bundled_camera_view_and_coherence(name: str, bundled_scene) -> None:
    sc = bundled_scene(name)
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
    other = tmp_path / "other"
    other.mkdir()
    _write_descriptor(other / "theirs.toml", mesh="../tri.obj")
    monkeypatch.setenv("WTRACE_SCENES", os.pathsep.join([str(tmp_path), str(other)]))
    assert scene_dirs() == [tmp_path, other, scene_dir()]  # the variable adds folders, searched first
    assert load_scene("theirs").triangle_count == 1
    monkeypatch.setenv("WTRACE_SCENES", str(tmp_path))
    assert scene_dirs() == [tmp_path, scene_dir()]
    assert list_scenes() == sorted([*MESH_TRIANGLES, "mine"])
    assert load_scene("mine").triangle_count == 1
    assert load_scene("bunny").mesh_triangles == MESH_TRIANGLES["bunny"]


def test_bundled_scenes_live_in_the_package() -> None:
    """Installed: the package's own ``scenes`` folder; in this checkout: the top-level ``scenes/`` beside it.

    (``tests/test_install.py`` checks that a wheel built from the checkout carries them.)
    """
    import wtrace

    package = Path(wtrace.__file__).parent
    assert scene_dir() in (package / "scenes", package.parent / "scenes")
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


# ------------------------------------------------- hostile input (issue 11)
def _finishes(fn, seconds: float = 20.0):
    """Run ``fn`` in a daemon thread; fail (instead of hanging the suite) if it blocks."""
    import threading

    out: dict = {}

    def target() -> None:
        try:
            out["value"] = fn()
        except BaseException as exc:  # any error, handed to the test
            out["error"] = exc

    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(seconds)
    assert not th.is_alive(), f"still running after {seconds} s"
    return out


def test_descriptor_fifo_does_not_block(tmp_path: Path) -> None:
    import os

    fifo = tmp_path / "f.toml"
    os.mkfifo(fifo)
    out = _finishes(lambda: load_scene(fifo))
    assert isinstance(out.get("error"), SceneError) and "not a regular file" in str(out["error"])
    mesh_fifo = tmp_path / "m.ply"
    os.mkfifo(mesh_fifo)
    out = _finishes(lambda: load_mesh(mesh_fifo))
    assert isinstance(out.get("error"), SceneError) and "not a regular file" in str(out["error"])


def test_descriptor_symlink_to_dev_zero_is_refused(tmp_path: Path) -> None:
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    out = _finishes(lambda: load_scene(link))
    assert isinstance(out.get("error"), SceneError) and "not a regular file" in str(out["error"])


def test_descriptor_size_is_capped(tmp_path: Path) -> None:
    from wtrace.base.limits import MAX_DESCRIPTOR_BYTES

    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    good = _write_descriptor(tmp_path / "tiny.toml").read_text()
    (tmp_path / "big.toml").write_text(good + "#" * MAX_DESCRIPTOR_BYTES + "\n")
    _assert_scene_error(tmp_path / "big.toml", f"larger than {MAX_DESCRIPTOR_BYTES} bytes")
    assert load_scene(tmp_path / "tiny.toml").triangle_count == 1  # the same text, small, loads


def _ply_text(verts: list, faces: list, declared_faces: int | None = None) -> str:
    head = [
        "ply", "format ascii 1.0", f"element vertex {len(verts)}",
        "property float x", "property float y", "property float z",
        f"element face {len(faces) if declared_faces is None else declared_faces}",
        "property list uchar int vertex_indices", "end_header",
    ]  # fmt: skip
    body = [f"{x} {y} {z}" for x, y, z in verts] + [f"{len(f)} " + " ".join(map(str, f)) for f in faces]
    return "\n".join(head + body) + "\n"


@pytest.mark.parametrize(
    "text,pattern",
    [
        (_ply_text(QUAD, [(0, 1, 2), (2, 3, 0)], declared_faces=1000), "declares 1000 face.*has 2"),
        (_ply_text(QUAD, [(0, 1, 2), (2, 3, 0)]).replace("3 2 3 0\n", "3 2 3\n"), "face 1: 3 values"),
        (_ply_text(QUAD, [(0, 1, 2), (2, 3)]), "face 1 has 2 vertices"),
        (_ply_text(QUAD, [(0, 1, 2)]).replace("1 1 0\n", "1 1\n"), "vertex 2: 2 values"),
        (_ply_text(QUAD, [(0, 1, 2), (2, 3, 0)], declared_faces=1), "1 lines after"),
    ],
    ids=["declares-1000-faces", "half-face-line", "two-vertex-face", "half-vertex-line", "undeclared-rows"],
)
def test_malformed_ascii_ply_is_refused(tmp_path: Path, text: str, pattern: str) -> None:
    p = tmp_path / "bad.ply"
    p.write_text(text)
    _assert_scene_error(p, pattern)


def _binary_ply(faces: list, declared_faces: int | None = None, cut: int = 0) -> bytes:
    verts = np.array(QUAD, "<f4")
    n = len(faces) if declared_faces is None else declared_faces
    head = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {n}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    body = verts.tobytes() + b"".join(bytes([len(f)]) + np.array(f, "<i4").tobytes() for f in faces)
    return head + body[: len(body) - cut]


@pytest.mark.parametrize(
    "data,pattern",
    [
        (_binary_ply([(0, 1, 2), (2, 3, 0)], declared_faces=1000), "declares 1000 face.*has 2"),
        (_binary_ply([(0, 1, 2), (2, 3, 0)], cut=3), "declares 2 face.*has 1"),
        (_binary_ply([(0, 1, 2), (0, 1, 2, 3)]), "face 1 has 4 entries"),
        (_binary_ply([(0, 1), (2, 3)]), "2 vertices"),
        (_binary_ply([(0, 1, 2)]) + b"\x01\x02\x03", "3 bytes after"),
    ],
    ids=["declares-1000-faces", "cut-short", "mixed-lists", "two-vertex-faces", "trailing-bytes"],
)
def test_malformed_binary_ply_is_refused(tmp_path: Path, data: bytes, pattern: str) -> None:
    p = tmp_path / "bad.ply"
    p.write_bytes(data)
    _assert_scene_error(p, pattern)
    good = tmp_path / "good.ply"
    good.write_bytes(_binary_ply([(0, 1, 2), (2, 3, 0)]))
    np.testing.assert_array_equal(load_mesh(good)[1], [(0, 1, 2), (2, 3, 0)])


@pytest.mark.parametrize(
    "faces,pattern",
    [([(1, 2, 3), (0, 3, 4)], "line 6: face index 0"), ([(1, 2, 3), (3, 4)], "line 6: face with 2 vertices")],
)
def test_malformed_obj_is_refused(tmp_path: Path, faces: list, pattern: str) -> None:
    _assert_scene_error(_write_obj(tmp_path / "bad.obj", QUAD, faces), pattern)


def test_obj_negative_and_slashed_indices_still_load(tmp_path: Path) -> None:
    p = tmp_path / "ok.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf -1 -2 -3\n")
    np.testing.assert_array_equal(load_mesh(p)[1], [(0, 1, 2), (3, 2, 1)])


@pytest.mark.parametrize(
    "extra,pattern",
    [
        ('[[spheres]]\ncenter = [0, 0, 0]\nradius = 1e39\nmaterial = "glass"\n', "spheres\\[0\\].radius.*float32"),
        ('[[spheres]]\ncenter = [3e38, 0, 0]\nradius = 1e38\nmaterial = "glass"\n', "spheres\\[0\\].*overflow"),
        ("[[lights]]\nposition = [0, 2, 2]\nintensity = [1e300, 1, 1]\n", "lights\\[1\\].intensity.*float32"),
        ("[[lights]]\nposition = [0, 2, 2]\nintensity = [1, 1, 1]\ncolour = [1, 0, 0]\n", "lights\\[1\\].*colour"),
        ('[[regions]]\nmaterial = "glass"\nlo = [0,0,0]\nhi = [1,1,1]\nmaterail = "x"\n', "regions\\[0\\].*materail"),
        ('[[spheres]]\ncenter = [0,0,0]\nradius = 1.0\nmaterial = "glass"\nsubdiv = 2\n', "spheres\\[0\\].*subdiv"),
        ("[materials.hot]\ncolor = [1.5, 0.5, 0.5]\n", "materials.hot.color.*out of range \\[0.0, 1.0\\]"),
        ("[materials.neg]\ncolor = [0.5, -0.1, 0.5]\n", "materials.neg.color.*out of range"),
        ("[materials.shiny]\nshininess = 1e39\n", "materials.shiny.shininess.*float32"),
        ("[[lights]]\nposition = [0, 2, 2]\nintensity = [1, 1, " + "9" * 400 + "]\n", "lights\\[1\\].intensity"),
    ],
    ids=["radius-1e39", "sphere-overflow", "intensity-1e300", "light-typo", "region-typo", "sphere-typo",
         "colour-above-1", "colour-below-0", "shininess-1e39", "integer-beyond-float64"],
)  # fmt: skip
def test_descriptor_values_checked_in_float32_and_keys_known(tmp_path: Path, extra: str, pattern: str) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    _assert_scene_error(_write_descriptor(tmp_path / "tiny.toml", extra=extra), pattern)


def test_camera_typo_is_refused(tmp_path: Path) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    text = _write_descriptor(tmp_path / "tiny.toml").read_text().replace("fov = 45.0", "fov = 45.0\nfocal = 35.0")
    (tmp_path / "typo.toml").write_text(text)
    _assert_scene_error(tmp_path / "typo.toml", "camera: unknown field.*focal")


def test_too_many_lights_refused_at_load(tmp_path: Path) -> None:
    from wtrace.base.limits import MAX_LIGHTS

    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    one = "[[lights]]\nposition = [0.5, 2.0, 2.0]\nintensity = [0.1, 0.1, 0.1]\n"
    ok = load_scene(_write_descriptor(tmp_path / "ok.toml", extra=one * (MAX_LIGHTS - 1)))
    assert len(ok.lights) == MAX_LIGHTS
    _assert_scene_error(_write_descriptor(tmp_path / "nine.toml", extra=one * MAX_LIGHTS), f"1 to {MAX_LIGHTS}")


@pytest.mark.parametrize("name", ["../../x", "/abs/x", "", "a\nb", "a/b", ".hidden", "x" * 101, "a..b", "tab\tx"])
def test_unsafe_descriptor_name_is_refused(tmp_path: Path, name: str) -> None:
    _write_ply(tmp_path / "quad.ply", QUAD, [(0, 1, 2)])
    text = _write_descriptor(tmp_path / "tiny.toml").read_text()
    toml_name = name.replace("\\", "\\\\").replace("\n", "\\n").replace("\t", "\\t")
    (tmp_path / "evil.toml").write_text(text.replace('name = "tiny"', f'name = "{toml_name}"'))
    _assert_scene_error(tmp_path / "evil.toml", "not a safe file name")


def test_bare_mesh_name_is_sanitised(tmp_path: Path) -> None:
    p = _write_ply(tmp_path / "..my mesh (v2)..b.ply", QUAD, [(0, 1, 2)])
    name = load_scene(p).name  # an output file stem: no spaces, '(' or '..'; a hash keeps it distinct
    assert re.fullmatch(r"my_mesh__v2__b-[0-9a-f]{8}", name), name
    q = _write_ply(tmp_path / "..my mesh [v2]..b.ply", QUAD, [(0, 1, 2)])  # sanitises to the same characters
    assert load_scene(q).name != name



@pytest.mark.parametrize(
    "scale,offset,ok",
    [(1e-13, 0.0, False), (1e-7, 0.0, False), (1e-5, 0.0, True), (1e11, 0.0, True), (1e13, 0.0, False),
     (1e30, 0.0, False), (1.0, 1e3, True), (1.0, 1e5, False)],
)  # fmt: skip
def test_coordinate_range_traced_correctly_or_refused(tmp_path: Path, scale: float, offset: float, ok: bool) -> None:
    verts = [tuple(scale * c + offset for c in v) for v in icosphere(1)[0]]
    p = _write_obj(tmp_path / "ball.obj", verts, (icosphere(1)[1] + 1).tolist())
    if not ok:
        _assert_scene_error(p, "traces correctly only extents >= 1e-06, \\|coordinates\\| <= 1e\\+12")
        return
    sc = load_scene(p)  # and the tracer finds the sphere where float64 brute force does
    import wtrace

    o, d = sc.camera.rays(16, 16)
    hits = wtrace.trace(wtrace.build_bvh(sc.vertices, sc.faces), o, d).triangle
    ids = _embree_ids(sc.vertices, sc.faces, o, d)
    assert (hits >= 0).sum() > 50 and np.array_equal(hits >= 0, ids >= 0)


def test_scene_checks_hand_built_arrays() -> None:
    v = np.array(QUAD, np.float32)
    f = np.array([(0, 1, 2), (2, 3, 0)], np.int32)
    cam = Camera(eye=(0.5, 0.5, 3.0), target=(0.5, 0.5, 0.0))
    mats = [Material("m", "diffuse", np.float32([0.5, 0.5, 0.5]))]
    lights = [Light(np.float32([0, 0, 2]), np.float32([1, 1, 1]))]
    Scene("ok", v, f, cam, lights, mats, np.zeros(2, np.int32), 2)
    with pytest.raises(SceneError, match=r"material_ids\[1\] = 3 out of range 0..0"):
        Scene("bad", v, f, cam, lights, mats, np.array([0, 3], np.int32), 2)
    with pytest.raises(SceneError, match="faces index vertices out of range"):
        Scene("bad", v, f + 2, cam, lights, mats, np.zeros(2, np.int32), 2)
    with pytest.raises(SceneError, match="at most 8"):
        Scene("bad", v, f, cam, lights * 9, mats, np.zeros(2, np.int32), 2)
    with pytest.raises(SceneError, match="safe file name"):
        Scene("../x", v, f, cam, lights, mats, np.zeros(2, np.int32), 2)
    ok = Scene("ok", v, f, cam, lights, mats, np.zeros(2, np.int32), 2)
    with pytest.raises(dataclasses.FrozenInstanceError, match="make a new scene"):
        ok.name = "/etc/x"  # a scene is never renamed: a new one is checked
    with pytest.raises(ValueError, match="intensity must be finite in float32"):
        Light(np.float32([0, 0, 2]), np.array([1e300, 1, 1]))
    with pytest.raises(ValueError, match="color.*out of range"):
        Material("m", "diffuse", [1.2, 0.5, 0.5])
    with pytest.raises(ValueError, match="kind must be one of"):
        Material("m", "metal", [0.5, 0.5, 0.5])


def test_a_loaded_scene_is_immutable_and_its_tree_shares_its_arrays() -> None:
    """A loaded scene as a hand-made one (tests/test_immutable.py): read-only arrays, no assignment."""
    from wtrace.accel.device import scene_bvh

    sc = load_scene("office")
    for arr in (sc.vertices, sc.faces, sc.material_ids, sc.lights[0].position, sc.materials[0].color):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0
    with pytest.raises(dataclasses.FrozenInstanceError, match="dataclasses.replace"):
        sc.vertices = sc.vertices * 2.0
    first = scene_bvh(sc)
    assert scene_bvh(sc) is first and np.shares_memory(first.vertices, sc.vertices)  # immutable: no copy needed
    bigger = dataclasses.replace(sc, vertices=sc.vertices * 2.0)
    assert scene_bvh(bigger) is not first
    np.testing.assert_array_equal(scene_bvh(bigger).vertices, sc.vertices * 2.0)


def test_scene_repr_summarises() -> None:
    r = repr(load_scene("bunny"))
    assert r.startswith("Scene(name='bunny', triangles=72011 (mesh 69451)") and "lights=2" in r
    assert "clay:diffuse" in r and len(r) < 400 and "array" not in r


def test_obj_vertex_split_by_a_carriage_return_has_a_defined_result(tmp_path: Path) -> None:
    """Found by the property tests (trimesh returned 3k+1 coordinates and a reshape raised a bare ValueError).

    wtrace reads OBJ itself: a lone CR ends a line (classic Mac line ends), so "5" is a statement of
    its own, ignored like any unknown one, and the file holds four vertices and two triangles.
    """
    p = tmp_path / "cr.obj"
    p.write_bytes(b"v 0 0 0\nv 1 0 0\nv 1 1 -2\r5\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    verts, faces = load_mesh(p)
    assert verts.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, -2], [0, 1, 0]] and faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_load_scene_refuses_non_path_arguments() -> None:
    from wtrace.scene import as_scene

    with pytest.raises(TypeError, match="name_or_path must be a str or Path, got NoneType"):
        load_scene(None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="scene must be a Scene, a scene name or a path, got int"):
        as_scene(3)  # type: ignore[arg-type]


@pytest.mark.parametrize("mesh", ["x" * 300 + ".ply", "a\\u0000b.ply", "sub/" * 2000 + "q.ply"])
def test_unresolvable_mesh_paths_are_scene_errors(tmp_path: Path, mesh: str) -> None:
    """Found by the property tests: a mesh path too long for the OS raised OSError from Path.exists."""
    _assert_scene_error(_write_descriptor(tmp_path / "tiny.toml", mesh=mesh), "mesh")


@pytest.mark.parametrize("name", ["y" * 300, "a\x00b"])
def test_unresolvable_scene_names_and_paths_are_scene_errors(name: str) -> None:
    with pytest.raises(SceneError):
        load_scene(name)
    with pytest.raises(SceneError):
        load_scene(name + ".ply")


def test_obj_mtl_and_gltf_colours_become_materials(tmp_path) -> None:
    """A bare OBJ + MTL keeps each material's diffuse colour; a glTF its base colour; plain meshes stay grey."""
    import trimesh

    (tmp_path / "two.mtl").write_text("newmtl red\nKd 0.9 0.1 0.1\nnewmtl green\nKd 0.1 0.8 0.2\n")
    (tmp_path / "two.obj").write_text(
        "mtllib two.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 2 0 0\nv 2 1 0\n"
        "usemtl red\nf 1 2 3\nf 2 4 3\nusemtl green\nf 2 5 4\nf 5 6 4\n")
    sc = load_scene(tmp_path / "two.obj")
    assert len(sc.materials) == 2
    for f in range(4):
        x = sc.vertices[sc.faces[f]][:, 0].mean()  # the red quad is x in [0, 1], the green one x in [1, 2]
        expect = (0.9, 0.1, 0.1) if x < 1 else (0.1, 0.8, 0.2)
        np.testing.assert_allclose(sc.materials[sc.material_ids[f]].color, expect, atol=0.01)
    box = trimesh.creation.box()
    box.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(baseColorFactor=[0.2, 0.4, 0.9, 1.0]))
    box.export(tmp_path / "box.glb")
    gl = load_scene(tmp_path / "box.glb")
    np.testing.assert_allclose(gl.materials[0].color, (0.2, 0.4, 0.9), atol=0.01)
    (tmp_path / "plain.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert [m.name for m in load_scene(tmp_path / "plain.obj").materials] == ["default"]
