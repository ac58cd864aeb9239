"""Scene loading: triangle meshes plus TOML scene descriptors (numpy + trimesh).

A scene descriptor ``scenes/<name>.toml`` names a mesh file (relative to the
descriptor) and supplies what the mesh lacks: a camera, point lights,
materials, material regions and optional extra spheres. See
``scenes/bunny.toml`` for the format.

Triangle ids: the mesh's triangles keep the file's order (``0 ..
mesh_triangles - 1``); extra objects (spheres) are appended after them.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib  # type: ignore[no-redef]

from .camera import Camera

__all__ = [
    "SceneError",
    "Light",
    "Material",
    "Scene",
    "scene_dir",
    "list_scenes",
    "load_scene",
    "load_mesh",
    "icosphere",
    "MATERIAL_KINDS",
]

#: Accepted ``Material.kind`` values.
MATERIAL_KINDS: tuple[str, ...] = ("diffuse", "mirror", "glass")


class SceneError(Exception):
    """A scene or mesh file could not be loaded; the message names the file and the problem."""


@dataclass(frozen=True)
class Light:
    """Point light.

    Attributes
    ----------
    position : ndarray, shape (3,), float32
    intensity : ndarray, shape (3,), float32
        Radiant intensity per channel; irradiance at distance ``d`` is
        ``intensity / d**2``.
    """

    position: np.ndarray
    intensity: np.ndarray


@dataclass(frozen=True)
class Material:
    """Surface material.

    Attributes
    ----------
    name : str
    kind : str
        ``"diffuse"``, ``"mirror"`` or ``"glass"``.
    color : ndarray, shape (3,), float32
        Diffuse albedo (diffuse), tint (mirror, glass); components in [0, 1].
    specular : float
        Phong specular coefficient.
    shininess : float
        Phong exponent.
    reflectivity : float
        Fraction reflected by a mirror (0 for diffuse unless given).
    ior : float
        Index of refraction (glass; 1.0 otherwise unless given).
    """

    name: str
    kind: str
    color: np.ndarray
    specular: float = 0.2
    shininess: float = 32.0
    reflectivity: float = 0.0
    ior: float = 1.0


@dataclass
class Scene:
    """A loaded scene.

    Attributes
    ----------
    name : str
    vertices : ndarray, shape (V, 3), float32
    faces : ndarray, shape (F, 3), int32
        Vertex indices; the first ``mesh_triangles`` rows are the mesh file's
        faces in file order, the rest are extra objects (spheres).
    camera : Camera
    lights : list of Light
    materials : list of Material
    material_ids : ndarray, shape (F,), int32
        Index into ``materials`` for every triangle.
    mesh_triangles : int
        Number of triangles read from the mesh file.
    path : Path or None
        The descriptor (or bare mesh) the scene was loaded from.
    description : str
        The descriptor's one-line description.
    default_material : int
        Index of the descriptor's ``default_material``.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    camera: Camera
    lights: list[Light]
    materials: list[Material]
    material_ids: np.ndarray
    mesh_triangles: int
    path: Path | None = None
    description: str = ""
    default_material: int = 0

    @property
    def triangle_count(self) -> int:
        """Total number of triangles, mesh plus extra objects."""
        return int(self.faces.shape[0])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds ``(lo, hi)`` of the referenced vertices, each (3,) float32."""
        used = self.vertices[self.faces.reshape(-1)]
        return used.min(axis=0), used.max(axis=0)

    def material_of(self, name: str) -> int:
        """Index of the material called ``name`` (``KeyError`` if absent)."""
        for i, m in enumerate(self.materials):
            if m.name == name:
                return i
        raise KeyError(name)


# --------------------------------------------------------------------- paths
def scene_dir() -> Path:
    """The bundled scene folder (``$WTRACE_SCENES`` if set, else ``<repo>/scenes``)."""
    env = os.environ.get("WTRACE_SCENES")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "scenes"


def list_scenes() -> list[str]:
    """Names of the bundled scene descriptors, sorted."""
    d = scene_dir()
    if not d.is_dir():
        return []
    return sorted(p.stem for p in d.glob("*.toml"))


# ---------------------------------------------------------------------- mesh
def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh, keeping the file's vertex and face order.

    Parameters
    ----------
    path : str or Path
        Any format trimesh reads (PLY, OBJ, STL, OFF, GLB, ...). Multi-geometry
        files are concatenated.

    Returns
    -------
    vertices : ndarray, shape (V, 3), float32
    faces : ndarray, shape (F, 3), int32
        In file order; degenerate (zero-area) and duplicate faces are kept.
        (Polygons with more than 3 vertices are triangulated by trimesh.)

    Raises
    ------
    SceneError
        Missing, unreadable or empty file, non-finite vertices, or face
        indices out of range.
    """
    import trimesh  # deferred: trimesh import is slowish

    p = Path(path)
    if not p.exists():
        raise SceneError(f"{p}: mesh file not found")
    if not p.is_file():
        raise SceneError(f"{p}: not a regular file")
    try:
        # validate=False / process=False keep faces exactly as in the file.
        loaded = trimesh.load(p, process=False, validate=False, maintain_order=True)
    except IndexError as exc:  # e.g. an OBJ face referencing a missing vertex
        raise SceneError(f"{p}: face indices out of range ({exc})") from exc
    except Exception as exc:  # trimesh raises many exception types on bad input
        raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc

    verts, faces = _geometry_arrays(loaded, p)
    if faces.size == 0 or faces.shape[0] == 0:
        raise SceneError(f"{p}: mesh has no faces")
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise SceneError(f"{p}: vertices have shape {verts.shape}, expected (V, 3)")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise SceneError(f"{p}: faces have shape {faces.shape}, expected (F, 3) triangles")
    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        raise SceneError(
            f"{p}: {int(bad.sum())} vertices are NaN or infinite (first: vertex {int(np.argmax(bad))})"
        )
    if faces.min() < 0 or faces.max() >= verts.shape[0]:
        raise SceneError(
            f"{p}: face indices out of range (min {int(faces.min())}, max {int(faces.max())}, "
            f"{verts.shape[0]} vertices)"
        )
    with np.errstate(over="ignore"):
        v32 = verts.astype(np.float32)
    if not np.isfinite(v32).all():
        raise SceneError(f"{p}: vertex coordinates overflow float32")
    return np.ascontiguousarray(v32), np.ascontiguousarray(faces.astype(np.int32))


def _geometry_arrays(loaded: Any, p: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (float64) and faces (int64) from a trimesh object or scene."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        parts = []
        try:
            dumped = loaded.dump(concatenate=False)
        except Exception as exc:
            raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
        for g in dumped:
            if isinstance(g, trimesh.Trimesh):
                parts.append(g)
        if not parts:
            raise SceneError(f"{p}: mesh has no faces (no triangle geometry in file)")
        verts_l, faces_l, off = [], [], 0
        for g in parts:
            v = np.asarray(g.vertices, dtype=np.float64).reshape(-1, 3)
            f = np.asarray(g.faces, dtype=np.int64).reshape(-1, 3)
            verts_l.append(v)
            faces_l.append(f + off)
            off += v.shape[0]
        return np.concatenate(verts_l), np.concatenate(faces_l)
    if isinstance(loaded, trimesh.Trimesh):
        v = np.asarray(loaded.vertices, dtype=np.float64)
        f = np.asarray(loaded.faces, dtype=np.int64)
        if f.size == 0:
            f = f.reshape(0, 3)
        return v.reshape(-1, 3) if v.size else v.reshape(0, 3), f
    raise SceneError(f"{p}: mesh has no faces (file holds {type(loaded).__name__}, not triangles)")


# ----------------------------------------------------------------- icosphere
def icosphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere.

    Parameters
    ----------
    subdivisions : int
        Number of 4-way subdivisions of the icosahedron (0..6); the sphere has
        ``20 * 4**subdivisions`` triangles.

    Returns
    -------
    vertices : ndarray, shape (V, 3), float64, on the unit sphere
    faces : ndarray, shape (F, 3), int64, counter-clockwise seen from outside
    """
    t = (1.0 + math.sqrt(5.0)) / 2.0
    verts = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0),
        (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
        (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]  # fmt: skip
    faces = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
        (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
        (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
        (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    v = np.array(verts, dtype=np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.array(faces, dtype=np.int64)
    for _ in range(int(subdivisions)):
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        key = np.sort(edges, axis=1)
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        mids = v[uniq[:, 0]] + v[uniq[:, 1]]
        mids /= np.linalg.norm(mids, axis=1, keepdims=True)
        m = inv + v.shape[0]
        n = f.shape[0]
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:n], m[n : 2 * n], m[2 * n :]
        f = np.concatenate(
            [np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
             np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)]
        )  # fmt: skip
        v = np.concatenate([v, mids])
    return v, f


# ---------------------------------------------------------------- descriptor
def as_scene(scene: Scene | str | Path) -> Scene:
    """``scene`` itself if it is a loaded :class:`Scene`, else :func:`load_scene` of it."""
    if isinstance(scene, Scene):
        return scene
    return load_scene(scene)


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a bundled scene, a ``.toml`` descriptor or a bare mesh file.

    Parameters
    ----------
    name_or_path : str or Path
        A bundled scene name (see :func:`list_scenes`), a path to a ``.toml``
        descriptor, or a path to a mesh file. A bare mesh gets
        :meth:`Camera.framing` of its bounds, one light above and in front of
        it, and a single diffuse material.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        If the file is missing or bad, or the name is not a bundled scene.
    """
    s = str(name_or_path)
    p = Path(name_or_path)
    looks_like_path = isinstance(name_or_path, Path) or p.suffix != "" or os.sep in s or "/" in s
    if not looks_like_path:
        cand = scene_dir() / f"{s}.toml"
        if cand.is_file():
            return _load_descriptor(cand)
        names = list_scenes()
        raise SceneError(
            f"{s}: unknown bundled scene (valid names: {', '.join(names) or 'none'}; "
            f"looked in {scene_dir()})"
        )
    if not p.exists():
        raise SceneError(f"{p}: file not found")
    if p.suffix.lower() == ".toml":
        return _load_descriptor(p)
    return _bare_mesh_scene(p)


def _bare_mesh_scene(p: Path) -> Scene:
    verts, faces = load_mesh(p)
    used = verts[faces.reshape(-1)]
    lo, hi = used.min(axis=0).astype(np.float64), used.max(axis=0).astype(np.float64)
    cam = Camera.framing(lo, hi)
    centre = 0.5 * (lo + hi)
    size = float(np.linalg.norm(hi - lo)) or 1.0
    # above and in front (towards the camera), slightly to the side
    eye = np.asarray(cam.eye)
    to_eye = eye - centre
    to_eye /= np.linalg.norm(to_eye) or 1.0
    pos = centre + size * (0.6 * to_eye + np.array([0.0, 0.8, 0.0]))
    light = Light(
        position=pos.astype(np.float32),
        intensity=np.full(3, size * size, dtype=np.float32),
    )
    mat = Material(name="default", kind="diffuse", color=np.full(3, 0.8, np.float32))
    return Scene(
        name=p.stem,
        vertices=verts,
        faces=faces,
        camera=cam,
        lights=[light],
        materials=[mat],
        material_ids=np.zeros(faces.shape[0], dtype=np.int32),
        mesh_triangles=int(faces.shape[0]),
        path=p,
        description=f"bare mesh {p.name}",
    )


def _err(p: Path, msg: str) -> SceneError:
    return SceneError(f"{p}: {msg}")


def _get_vec(p: Path, table: dict[str, Any], key: str, where: str, default: Any = None) -> np.ndarray:
    if key not in table:
        if default is None:
            raise _err(p, f"{where}: missing field '{key}'")
        return np.asarray(default, dtype=np.float64)
    val = table[key]
    if (
        not isinstance(val, list)
        or len(val) != 3
        or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in val)
    ):
        raise _err(p, f"{where}.{key} must be a list of 3 numbers, got {val!r}")
    arr = np.asarray(val, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise _err(p, f"{where}.{key} must be finite, got {val!r}")
    return arr


def _get_num(
    p: Path, table: dict[str, Any], key: str, where: str, default: float | None = None,
    lo: float | None = None, hi: float | None = None,
) -> float:
    if key not in table:
        if default is None:
            raise _err(p, f"{where}: missing field '{key}'")
        return float(default)
    val = table[key]
    if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val):
        raise _err(p, f"{where}.{key} must be a finite number, got {val!r}")
    if (lo is not None and val < lo) or (hi is not None and val > hi):
        raise _err(p, f"{where}.{key} = {val!r} out of range [{lo}, {hi}]")
    return float(val)


_TOP_KEYS = {"name", "mesh", "description", "camera", "lights", "materials",
             "default_material", "regions", "spheres"}  # fmt: skip
_MAT_KEYS = {"kind", "color", "specular", "shininess", "ior", "reflectivity"}


def _load_descriptor(p: Path) -> Scene:
    try:
        with open(p, "rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise _err(p, "descriptor not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise _err(p, f"invalid TOML ({exc})") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise _err(p, f"cannot read descriptor ({exc})") from exc

    unknown = set(doc) - _TOP_KEYS
    if unknown:
        raise _err(p, f"unknown top-level field(s): {', '.join(sorted(unknown))}")
    name = doc.get("name", p.stem)
    if not isinstance(name, str) or not name:
        raise _err(p, f"'name' must be a non-empty string, got {name!r}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise _err(p, "'description' must be a string")
    mesh_rel = doc.get("mesh")
    if not isinstance(mesh_rel, str) or not mesh_rel:
        raise _err(p, "missing or non-string field 'mesh'")
    mesh_path = (p.parent / mesh_rel).resolve() if not Path(mesh_rel).is_absolute() else Path(mesh_rel)
    if not mesh_path.exists():
        raise _err(p, f"mesh file {mesh_path} not found")
    try:
        verts, faces = load_mesh(mesh_path)
    except SceneError as exc:
        raise _err(p, f"bad mesh: {exc}") from exc
    mesh_triangles = int(faces.shape[0])

    # camera
    cam_t = doc.get("camera")
    if not isinstance(cam_t, dict):
        raise _err(p, "missing [camera] table")
    try:
        camera = Camera(
            eye=tuple(_get_vec(p, cam_t, "eye", "camera")),
            target=tuple(_get_vec(p, cam_t, "target", "camera")),
            up=tuple(_get_vec(p, cam_t, "up", "camera", default=(0.0, 1.0, 0.0))),
            fov=_get_num(p, cam_t, "fov", "camera", default=45.0),
        )
    except ValueError as exc:
        raise _err(p, f"bad camera: {exc}") from exc

    # lights
    lights_t = doc.get("lights", [])
    if not isinstance(lights_t, list) or not all(isinstance(x, dict) for x in lights_t):
        raise _err(p, "'lights' must be an array of tables ([[lights]])")
    if not lights_t:
        raise _err(p, "at least one [[lights]] entry is required")
    lights = []
    for i, lt in enumerate(lights_t):
        where = f"lights[{i}]"
        pos = _get_vec(p, lt, "position", where)
        inten = _get_vec(p, lt, "intensity", where)
        if (inten < 0).any():
            raise _err(p, f"{where}.intensity must be non-negative")
        lights.append(Light(pos.astype(np.float32), inten.astype(np.float32)))

    # materials
    mats_t = doc.get("materials")
    if not isinstance(mats_t, dict) or not mats_t:
        raise _err(p, "missing [materials.<name>] tables")
    materials: list[Material] = []
    index: dict[str, int] = {}
    for mname, mt in mats_t.items():
        where = f"materials.{mname}"
        if not isinstance(mt, dict):
            raise _err(p, f"{where} must be a table")
        bad = set(mt) - _MAT_KEYS
        if bad:
            raise _err(p, f"{where}: unknown field(s) {', '.join(sorted(bad))}")
        kind = mt.get("kind", "diffuse")
        if kind not in MATERIAL_KINDS:
            raise _err(p, f"{where}.kind must be one of {MATERIAL_KINDS}, got {kind!r}")
        color = _get_vec(p, mt, "color", where, default=(0.8, 0.8, 0.8))
        if (color < 0).any():
            raise _err(p, f"{where}.color must be non-negative")
        mat = Material(
            name=mname,
            kind=kind,
            color=color.astype(np.float32),
            specular=_get_num(p, mt, "specular", where, 0.2, lo=0.0),
            shininess=_get_num(p, mt, "shininess", where, 32.0, lo=0.0),
            reflectivity=_get_num(p, mt, "reflectivity", where,
                                  0.9 if kind == "mirror" else 0.0, lo=0.0, hi=1.0),
            ior=_get_num(p, mt, "ior", where, 1.5 if kind == "glass" else 1.0, lo=1.0),
        )  # fmt: skip
        index[mname] = len(materials)
        materials.append(mat)

    def mat_index(mname: Any, where: str) -> int:
        if not isinstance(mname, str) or mname not in index:
            raise _err(p, f"{where}: unknown material {mname!r} (defined: {', '.join(index)})")
        return index[mname]

    default_name = doc.get("default_material", next(iter(index)))
    default_id = mat_index(default_name, "default_material")
    material_ids = np.full(mesh_triangles, default_id, dtype=np.int32)

    # regions (applied in file order; later regions win)
    regions_t = doc.get("regions", [])
    if not isinstance(regions_t, list) or not all(isinstance(x, dict) for x in regions_t):
        raise _err(p, "'regions' must be an array of tables ([[regions]])")
    if regions_t:
        centroids = verts[faces].astype(np.float64).mean(axis=1)
        for i, rt in enumerate(regions_t):
            where = f"regions[{i}]"
            mid = mat_index(rt.get("material"), f"{where}.material")
            rlo = _get_vec(p, rt, "lo", where)
            rhi = _get_vec(p, rt, "hi", where)
            if (rlo > rhi).any():
                raise _err(p, f"{where}: lo {rlo.tolist()} must be <= hi {rhi.tolist()}")
            inside = np.all((centroids >= rlo) & (centroids <= rhi), axis=1)
            material_ids[inside] = mid

    # spheres, appended after the mesh
    spheres_t = doc.get("spheres", [])
    if not isinstance(spheres_t, list) or not all(isinstance(x, dict) for x in spheres_t):
        raise _err(p, "'spheres' must be an array of tables ([[spheres]])")
    v_parts, f_parts, m_parts = [verts], [faces], [material_ids]
    nv = verts.shape[0]
    for i, st in enumerate(spheres_t):
        where = f"spheres[{i}]"
        centre = _get_vec(p, st, "center", where)
        radius = _get_num(p, st, "radius", where)
        if radius <= 0:
            raise _err(p, f"{where}.radius must be > 0, got {radius}")
        mid = mat_index(st.get("material"), f"{where}.material")
        sub = st.get("subdivisions", 3)
        if not isinstance(sub, int) or isinstance(sub, bool) or not 0 <= sub <= 6:
            raise _err(p, f"{where}.subdivisions must be an int in 0..6, got {sub!r}")
        sv, sf = icosphere(sub)
        v_parts.append((centre + radius * sv).astype(np.float32))
        f_parts.append((sf + nv).astype(np.int32))
        m_parts.append(np.full(sf.shape[0], mid, dtype=np.int32))
        nv += sv.shape[0]

    return Scene(
        name=name,
        vertices=np.ascontiguousarray(np.concatenate(v_parts).astype(np.float32)),
        faces=np.ascontiguousarray(np.concatenate(f_parts).astype(np.int32)),
        camera=camera,
        lights=lights,
        materials=materials,
        material_ids=np.ascontiguousarray(np.concatenate(m_parts).astype(np.int32)),
        mesh_triangles=mesh_triangles,
        path=p,
        description=description,
        default_material=default_id,
    )
