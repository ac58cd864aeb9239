"""Scene loading: triangle meshes plus TOML scene descriptors (numpy + trimesh).

A scene descriptor ``<name>.toml`` names a mesh file (relative to the
descriptor) and supplies what the mesh lacks: a camera, point lights,
materials, material regions and optional extra spheres (parsed in
:mod:`wtrace.descriptor`). The five bundled scenes ship inside the package
(``wtrace/scenes/``, see ``bunny.toml`` for the format); ``$WTRACE_SCENES``
adds folders searched first.

Triangle ids: the mesh's triangles keep the file's order (``0 ..
mesh_triangles - 1``); extra objects (spheres) are appended after them.

A :class:`Scene` checks itself when built (shapes, index ranges, material
ids, light count, a safe ``name``, a coordinate range wtrace traces
correctly) and keeps its arrays read-only: the BVH and its device copy are
cached on first use, so an in-place edit would be silently ignored.
"""

from __future__ import annotations

import io
import math
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import limits
from .camera import Camera, as_vec3
from .readonly import ReadOnlyState
from .limits import MATERIAL_KINDS

__all__ = [
    "SceneError",
    "Light",
    "Material",
    "Scene",
    "scene_dir",
    "scene_dirs",
    "list_scenes",
    "load_scene",
    "load_mesh",
    "icosphere",
    "MATERIAL_KINDS",
    "MATERIAL_DEFAULTS",
]


class SceneError(ValueError):
    """A scene or mesh file could not be loaded; the message names the file and the problem."""


# ------------------------------------------------------------------ materials
#: Default of every optional material field, per kind: the one table that the
#: :class:`Material` dataclass (``diffuse`` column) and the descriptor parser share.
MATERIAL_DEFAULTS: dict[str, dict[str, Any]] = {
    "diffuse": {"color": (0.8, 0.8, 0.8), "specular": 0.2, "shininess": 32.0, "reflectivity": 0.0, "ior": 1.0},
    "mirror": {"color": (0.8, 0.8, 0.8), "specular": 0.2, "shininess": 32.0, "reflectivity": 0.9, "ior": 1.0},
    "glass": {"color": (0.8, 0.8, 0.8), "specular": 0.2, "shininess": 32.0, "reflectivity": 0.0, "ior": 1.5},
}
#: Accepted range ``(lo, hi)`` of each numeric material field (None: unbounded).
MATERIAL_RANGES: dict[str, tuple[float | None, float | None]] = {
    "color": (0.0, 1.0), "specular": (0.0, None), "shininess": (0.0, None),
    "reflectivity": (0.0, 1.0), "ior": (1.0, None),
}  # fmt: skip
_BASE = MATERIAL_DEFAULTS["diffuse"]


def check_range(name: str, value: Any, lo: float | None, hi: float | None) -> None:
    """Raise ``ValueError`` unless every entry of ``value`` is finite in float32 and in [lo, hi]."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (OverflowError, TypeError, ValueError):  # e.g. a TOML integer beyond float64
        raise ValueError(f"{name} must be finite numbers in float32, got {value!r}") from None
    with np.errstate(over="ignore"):
        finite = np.isfinite(arr).all() and np.isfinite(arr.astype(np.float32)).all()
    if not finite:
        raise ValueError(f"{name} must be finite in float32 (|x| < 3.4e38), got {np.asarray(value).tolist()!r}")
    if (lo is not None and (arr < lo).any()) or (hi is not None and (arr > hi).any()):
        raise ValueError(f"{name} = {np.asarray(value).tolist()!r} out of range [{lo}, {hi}]")


def _vec3_f32(name: str, value: Any, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """``value`` as a read-only (3,) float32 array (the camera's 3-number check), checked after the cast."""
    arr = np.asarray(as_vec3(value, name), dtype=np.float64)
    check_range(name, arr, lo, hi)
    out = arr.astype(np.float32)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Light(ReadOnlyState):
    """Point light.

    Attributes
    ----------
    position : ndarray, shape (3,), float32
    intensity : ndarray, shape (3,), float32
        Radiant intensity per channel, non-negative; irradiance at distance
        ``d`` is ``intensity / d**2``.
    """

    position: np.ndarray
    intensity: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3_f32("light position", self.position))
        object.__setattr__(self, "intensity", _vec3_f32("light intensity", self.intensity, lo=0.0))


@dataclass(frozen=True)
class Material(ReadOnlyState):
    """Surface material; unset fields take the ``diffuse`` defaults of :data:`MATERIAL_DEFAULTS`.

    Attributes
    ----------
    name : str
    kind : str
        One of :data:`MATERIAL_KINDS`: ``"diffuse"``, ``"mirror"`` or ``"glass"``.
    color : ndarray, shape (3,), float32
        Diffuse albedo (diffuse), tint (mirror, glass); components in [0, 1].
    specular : float
        Phong specular coefficient, >= 0.
    shininess : float
        Phong exponent, >= 0.
    reflectivity : float
        Fraction reflected by a mirror, in [0, 1].
    ior : float
        Index of refraction, >= 1 (glass).
    """

    name: str
    kind: str
    color: np.ndarray
    specular: float = _BASE["specular"]
    shininess: float = _BASE["shininess"]
    reflectivity: float = _BASE["reflectivity"]
    ior: float = _BASE["ior"]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"material name must be a non-empty string, got {self.name!r}")
        if self.kind not in MATERIAL_KINDS:
            raise ValueError(f"material {self.name}: kind must be one of {MATERIAL_KINDS}, got {self.kind!r}")
        lo, hi = MATERIAL_RANGES["color"]
        object.__setattr__(self, "color", _vec3_f32(f"material {self.name}: color", self.color, lo, hi))
        for key in ("specular", "shininess", "reflectivity", "ior"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"material {self.name}: {key} must be a number, got {value!r}")
            check_range(f"material {self.name}: {key}", value, *MATERIAL_RANGES[key])
            object.__setattr__(self, key, float(value))


# ---------------------------------------------------------------------- scene
#: A scene name becomes an output file stem: letters, digits, ``_ . + -``, no
#: leading dot, at most 100 characters (so no ``/``, ``..``, control characters).
_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,99}")
_FROZEN = {"vertices": np.float32, "faces": np.int32, "material_ids": np.int32}


def check_scene_name(name: Any) -> str:
    """``name`` if it is a safe file stem, else ``SceneError`` saying what is allowed."""
    if not isinstance(name, str) or not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise SceneError(
            f"scene name {name!r} is not a safe file name: use 1-100 letters, digits, '_', '.', '+' or '-', "
            "not starting with '.' and without '..'"
        )
    return name


def safe_scene_name(stem: str) -> str:
    """A file stem made safe for :func:`check_scene_name`, distinct for distinct stems.

    A stem that is already safe is kept.  Otherwise other characters become
    ``_`` and a hash of the stem is appended, so ``網格.stl`` and ``模型.stl``
    do not share a name (nor their output files); a stem with no letter or
    digit left becomes ``mesh-<hash>``.
    """
    import hashlib

    name = re.sub(r"[^A-Za-z0-9_.+-]", "_", stem)[:100].lstrip(".").replace("..", "_")
    if name == stem and name:
        return name
    digest = hashlib.sha1(stem.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    base = name[:91].rstrip(".") if re.search(r"[A-Za-z0-9]", name) else "mesh"
    return f"{base}-{digest}"


@dataclass(eq=False)
class Scene(ReadOnlyState):
    """A loaded scene; checked when built, its arrays read-only.

    Attributes
    ----------
    name : str
        A safe file stem (output files are named after it).
    vertices : ndarray, shape (V, 3), float32, read-only
    faces : ndarray, shape (F, 3), int32, read-only
        Vertex indices; the first ``mesh_triangles`` rows are the mesh file's
        faces in file order, the rest are extra objects (spheres).
    camera : Camera
    lights : list of Light
        At most ``limits.MAX_LIGHTS``.
    materials : list of Material
    material_ids : ndarray, shape (F,), int32, read-only
        Index into ``materials`` for every triangle.
    mesh_triangles : int
        Number of triangles read from the mesh file.
    path : Path or None
        The descriptor (or bare mesh) the scene was loaded from.
    description : str
        The descriptor's one-line description.
    default_material : int
        Index of the descriptor's ``default_material``.

    A scene pickles and copies at any time (its BVH's device cache stays
    behind); the copy's arrays are read-only too.

    Raises
    ------
    SceneError
        On arrays of the wrong shape, indices out of range, too many lights,
        an unsafe name or coordinates outside the range wtrace traces
        correctly (see ``limits.MAX_COORDINATE``, ``MIN_EXTENT``, ``MIN_EXTENT_RATIO``).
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

    def __setattr__(self, key: str, value: Any) -> None:
        # Arrays are stored as read-only copies; new geometry drops the BVH
        # that wtrace.device caches on the scene (as ``_bvh``).
        if key == "name":
            check_scene_name(value)  # it becomes an output file name
        if key in _FROZEN:
            value = np.array(value, dtype=_FROZEN[key], order="C")
            value.flags.writeable = False
            if key != "material_ids":
                self.__dict__.pop("_bvh", None)
        super().__setattr__(key, value)

    def __post_init__(self) -> None:
        _check_geometry(self.vertices, self.faces)
        if not isinstance(self.camera, Camera):
            raise SceneError(f"scene {self.name}: camera must be a Camera, got {type(self.camera).__name__}")
        _check_lights_materials(self)
        _check_scale(self)

    def __repr__(self) -> str:
        src = f", path='{self.path}'" if self.path is not None else ""
        return (
            f"Scene(name={self.name!r}, triangles={self.triangle_count} (mesh {self.mesh_triangles}), "
            f"vertices={len(self.vertices)}, lights={len(self.lights)}, "
            f"materials=[{', '.join(f'{m.name}:{m.kind}' for m in self.materials)}]{src})"
        )

    @property
    def triangle_count(self) -> int:
        """Total number of triangles, mesh plus extra objects."""
        return int(self.faces.shape[0])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds ``(lo, hi)`` of the referenced vertices, each (3,) float32."""
        referenced = np.zeros(len(self.vertices), bool)
        referenced[self.faces.reshape(-1)] = True  # a mask, not a gather of 3F rows: 10x faster
        cols = self.vertices[referenced].T
        return cols.min(axis=1), cols.max(axis=1)

    def material_of(self, name: str) -> int:
        """Index of the material called ``name`` (``KeyError`` if absent)."""
        for i, m in enumerate(self.materials):
            if m.name == name:
                return i
        raise KeyError(name)


def _check_geometry(vertices: np.ndarray, faces: np.ndarray) -> None:
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise SceneError(f"vertices must have shape (V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise SceneError(f"faces must have shape (F, 3) with F >= 1, got {faces.shape}")
    if not np.isfinite(vertices).all():
        raise SceneError("vertices contain NaN or infinite values")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise SceneError(f"faces index vertices out of range 0..{len(vertices) - 1}")


def _check_lights_materials(sc: Scene) -> None:
    f = len(sc.faces)
    if not 0 <= sc.mesh_triangles <= f:
        raise SceneError(f"scene {sc.name}: mesh_triangles {sc.mesh_triangles} not in 0..{f}")
    if len(sc.lights) > limits.MAX_LIGHTS or not all(isinstance(li, Light) for li in sc.lights):
        raise SceneError(f"scene {sc.name}: at most {limits.MAX_LIGHTS} Light objects, got {len(sc.lights)}")
    if not sc.materials or not all(isinstance(m, Material) for m in sc.materials):
        raise SceneError(f"scene {sc.name}: materials must be a non-empty list of Material")
    ids = sc.material_ids
    if ids.shape != (f,):
        raise SceneError(f"scene {sc.name}: material_ids must have shape ({f},), got {ids.shape}")
    if ids.min() < 0 or ids.max() >= len(sc.materials):
        bad = int(np.argmax((ids < 0) | (ids >= len(sc.materials))))
        raise SceneError(
            f"scene {sc.name}: material_ids[{bad}] = {int(ids[bad])} out of range 0..{len(sc.materials) - 1}"
        )
    if not 0 <= sc.default_material < len(sc.materials):
        raise SceneError(f"scene {sc.name}: default_material {sc.default_material} out of range")


def scale_problem(lo: np.ndarray, hi: np.ndarray, far: float = 0.0) -> str | None:
    """Why box ``[lo, hi]`` (and points ``far`` from the origin) cannot be traced correctly, or None.

    The float32 tracer's bounds are measured in :mod:`wtrace.limits`.
    """
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    extent, biggest = float((hi - lo).max()), float(np.abs([lo, hi]).max())
    if (
        extent >= limits.MIN_EXTENT
        and max(biggest, far) <= limits.MAX_COORDINATE
        and extent >= limits.MIN_EXTENT_RATIO * biggest
    ):
        return None
    return (
        f"extent {extent:.3g}, largest |coordinate| {max(biggest, far):.3g}; wtrace traces correctly only "
        f"extents >= {limits.MIN_EXTENT:g}, |coordinates| <= {limits.MAX_COORDINATE:g} (camera and lights "
        f"included) and extent >= {limits.MIN_EXTENT_RATIO:g} x the largest vertex |coordinate|: rescale "
        "or recentre the mesh"
    )


def _check_scale(sc: Scene) -> None:
    lo, hi = sc.bounds
    points = [sc.camera.eye] + [li.position for li in sc.lights]  # ray origins (the target only aims)
    problem = scale_problem(lo, hi, float(np.abs(np.asarray(points, np.float64)).max()))
    if problem:
        raise SceneError(f"scene {sc.name}: {problem}")


# ---------------------------------------------------------------------- paths
def scene_dir() -> Path:
    """The folder of the bundled scenes, inside the installed package."""
    from importlib.resources import files

    # wtrace installs as plain files (never zipped), so the resource is a real folder.
    return Path(str(files("wtrace").joinpath("scenes")))


def scene_dirs() -> list[Path]:
    """Folders searched for scene names: those of ``$WTRACE_SCENES`` (``os.pathsep``-separated) first, then :func:`scene_dir`."""
    env = os.environ.get("WTRACE_SCENES", "")
    return [Path(d) for d in env.split(os.pathsep) if d] + [scene_dir()]


def list_scenes() -> list[str]:
    """The scenes :func:`load_scene` finds by name.

    Returns
    -------
    list of str
        Names (file stems) of the scene descriptors in :func:`scene_dirs` (``WTRACE_SCENES``, then the
        bundled scenes), sorted.
    """
    names = {p.stem for d in scene_dirs() if _stat_is(d, stat.S_ISDIR) for p in d.glob("*.toml")}
    return sorted(names)


def _stat_is(p: Path, test: Any) -> bool:
    """``test(mode)`` of ``p``; False for any OS error (a name too long, a loop), not only a missing file."""
    try:
        return bool(test(p.stat().st_mode))
    except (OSError, ValueError):
        return False


def read_bounded(p: Path, limit: int, what: str) -> bytes:
    """The bytes of regular file ``p``, at most ``limit``: never blocks on a FIFO or reads a device forever."""
    try:
        # O_NONBLOCK: opening a FIFO returns at once instead of waiting for a writer.
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise SceneError(f"{p}: {what} not found") from None
    except OSError as exc:
        raise SceneError(f"{p}: cannot read {what} ({exc.strerror})") from None
    except ValueError:  # os.open refuses a NUL byte in the path
        raise SceneError(f"{str(p)!r}: {what} path contains a NUL byte") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):  # before fdopen, which raises IsADirectoryError on a folder
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise SceneError(f"{p}: {what} is a folder (name a mesh file or a .toml descriptor)")
        raise SceneError(f"{p}: {what} is not a regular file")
    with os.fdopen(fd, "rb") as fh:
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise SceneError(f"{p}: cannot read {what} ({exc.strerror})") from None
    if len(data) > limit:
        raise SceneError(f"{p}: {what} is larger than {limit} bytes")
    return data


# ----------------------------------------------------------------------- mesh
def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh, keeping the file's vertex and face order.

    (:func:`load_mesh_colored` also returns the file's material colours.)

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
        Missing, unreadable, oversized or empty file; a PLY body that does not
        match its header (truncated, a half line, faces of fewer than 3
        vertices); an OBJ face index 0 or a face of fewer than 3 vertices;
        non-finite vertices or vertices overflowing float32; face indices out
        of range.
    """
    verts, faces, _ = load_mesh_colored(path)
    return verts, faces


def load_mesh_colored(path: str | Path) -> tuple[np.ndarray, np.ndarray, list]:
    """:func:`load_mesh` plus the diffuse colour of each stretch of faces: a list of ``(rgb or None, faces)``.

    OBJ files are read here (``meshfile.read_obj``: trimesh would regroup the
    faces by material), with their MTL ``Kd`` colours; other formats through
    trimesh, with glTF base colours.  Faces without a colour give ``None``.
    """
    p = Path(path)
    data = read_bounded(p, limits.MAX_MESH_BYTES, "mesh file")
    if p.suffix.lower() == ".obj":
        verts, faces, colors = _obj_arrays(data, p)
    else:
        verts, faces, colors = _trimesh_arrays(data, p)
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
    return np.ascontiguousarray(v32), np.ascontiguousarray(faces.astype(np.int32)), colors



def _obj_arrays(data: bytes, p: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """An OBJ file's vertices, faces in file order and ``(Kd or None, faces)`` runs."""
    from .meshfile import read_mtl_colors, read_obj

    try:
        verts, faces, libs, runs = read_obj(data)
    except ValueError as exc:
        raise SceneError(f"{p}: cannot read mesh: {exc}") from None
    palette: dict = {}
    for lib in libs:  # as trimesh: a library that cannot be read gives no colours
        try:
            palette.update(read_mtl_colors(read_bounded(p.parent / lib, limits.MAX_DESCRIPTOR_BYTES, "material file")))
        except (SceneError, OSError, ValueError):
            continue
    return verts, faces, [(palette.get(name) if name else None, n) for name, n in runs]


def _trimesh_arrays(data: bytes, p: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """Any other format through trimesh, after the structure checks of :mod:`wtrace.meshfile`."""
    import trimesh  # deferred: trimesh import is slowish

    from .meshfile import check_mesh_file, ply_without_edges

    try:
        check_mesh_file(data, p.suffix)
    except (ValueError, OverflowError, IndexError) as exc:  # numbers in a header that make no sense
        raise SceneError(f"{p}: cannot read mesh: {exc}") from None
    try:
        # validate=False / process=False keep faces exactly as in the file.
        opts: dict[str, Any] = {"process": False, "validate": False, "maintain_order": True}
        edgeless = ply_without_edges(data) if p.suffix.lower() == ".ply" else None
        if edgeless is None:
            loaded = trimesh.load(p, **opts)
        else:  # a PLY with edges: trimesh would build a path of them (and need scipy)
            loaded = trimesh.load(io.BytesIO(edgeless), file_type="ply", **opts)
    except IndexError as exc:  # e.g. a face referencing a missing vertex
        raise SceneError(f"{p}: face indices out of range ({exc})") from exc
    except Exception as exc:  # trimesh raises many exception types on bad input
        raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    return _geometry_arrays(loaded, p)


def _part_color(g: Any) -> tuple[float, float, float] | None:
    """The diffuse (OBJ + MTL) or base (glTF) colour of a trimesh geometry, in [0, 1], if it has one."""
    material = getattr(getattr(g, "visual", None), "material", None)
    for attr in ("baseColorFactor", "diffuse", "main_color"):
        c = getattr(material, attr, None) if material is not None else None
        if c is None:
            continue
        raw = np.asarray(c)
        # By dtype: trimesh hands over uint8 (1 means 1/255, not 1.0); floats are in [0, 1] already.
        c = raw.astype(np.float64).reshape(-1)[:3] / (255.0 if raw.dtype.kind in "ui" else 1.0)
        if c.size != 3 or not np.all(np.isfinite(c)):
            continue
        r, g, b = (float(x) for x in np.clip(c, 0.0, 1.0))
        return r, g, b
    return None


def _geometry_arrays(loaded: Any, p: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """Vertices (float64), faces (int64) and per-part ``(colour, faces)`` from a trimesh object or scene."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        try:
            dumped = loaded.dump(concatenate=False)
        except Exception as exc:
            raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
        # dump() walks the nodes sorted by name; the file's order is that of its meshes (geometry's keys).
        rank = {name: k for k, name in enumerate(loaded.geometry)}
        geoms = sorted((g for g in dumped if isinstance(g, trimesh.Trimesh)),
                       key=lambda g: rank.get(g.metadata.get("name"), len(rank)))
        parts = [_part_arrays(g, p) for g in geoms]
        if not parts:
            raise SceneError(f"{p}: mesh has no faces (no triangle geometry in file)")
        offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
        colors = [(_part_color(g), len(f)) for g, (_, f) in zip(geoms, parts)]
        return (np.concatenate([v for v, _ in parts]), np.concatenate([f + o for (_, f), o in zip(parts, offsets)]),
                colors)
    if isinstance(loaded, trimesh.Trimesh):
        v, f = _part_arrays(loaded, p)
        return v, f, [(_part_color(loaded), len(f))]
    raise SceneError(f"{p}: mesh has no faces (file holds {type(loaded).__name__}, not triangles)")


def _part_arrays(g: Any, p: Path) -> tuple[np.ndarray, np.ndarray]:
    """One trimesh geometry's (V, 3) float64 vertices and (F, 3) int64 faces, or ``SceneError``."""
    try:
        v = np.asarray(g.vertices, dtype=np.float64)
        f = np.asarray(g.faces, dtype=np.int64)
    except (TypeError, ValueError) as exc:
        raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    v = v.reshape(0, 3) if v.size == 0 else v
    f = f.reshape(0, 3) if f.size == 0 else f
    if v.ndim != 2 or v.shape[1] != 3:
        raise SceneError(f"{p}: vertices have shape {v.shape}, expected (V, 3)")
    if f.ndim != 2 or f.shape[1] != 3:
        raise SceneError(f"{p}: faces have shape {f.shape}, expected (F, 3) triangles")
    return v, f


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


# ------------------------------------------------------------------ load_scene
def as_scene(scene: Scene | str | Path) -> Scene:
    """``scene`` itself if it is a loaded :class:`Scene`, else :func:`load_scene` of it."""
    if isinstance(scene, Scene):
        return scene
    if not isinstance(scene, (str, Path)):
        raise TypeError(f"scene must be a Scene, a scene name or a path, got {type(scene).__name__}")
    return load_scene(scene)


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a scene by name, a ``.toml`` descriptor or a bare mesh file.

    Parameters
    ----------
    name_or_path : str or Path
        A scene name (a descriptor in :func:`scene_dirs`, see
        :func:`list_scenes`), a path to a ``.toml`` descriptor, or a path to a
        mesh file. A bare mesh gets :meth:`Camera.framing` of its bounds, one
        light above and in front of it, and a single diffuse material.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        If the file is missing or bad, or the name is not a known scene (the
        message names the folders searched and ``WTRACE_SCENES``).
    """
    if not isinstance(name_or_path, (str, Path)):
        raise TypeError(f"name_or_path must be a str or Path, got {type(name_or_path).__name__}")
    s = str(name_or_path)
    p = Path(name_or_path)
    looks_like_path = isinstance(name_or_path, Path) or p.suffix != "" or os.sep in s or "/" in s
    if not looks_like_path:
        for d in scene_dirs():
            cand = d / f"{s}.toml"
            if _stat_is(cand, stat.S_ISREG):
                from .descriptor import load_descriptor

                return load_descriptor(cand)
        raise SceneError(
            f"{s}: unknown scene (valid names: {', '.join(list_scenes()) or 'none'}; looked in "
            f"{', '.join(str(d) for d in scene_dirs())}; set WTRACE_SCENES to a folder of .toml "
            "descriptors to add it)"
        )
    if _stat_is(p, stat.S_ISDIR):
        raise SceneError(f"{p}: is a folder, not a scene (name a mesh file, a .toml descriptor or a scene name)")
    if p.suffix.lower() == ".toml":  # both loaders report a missing or unreadable file
        from .descriptor import load_descriptor

        return load_descriptor(p)
    return _bare_mesh_scene(p)


def _file_materials(colors: list, n_faces: int) -> tuple[list, np.ndarray]:
    """One diffuse material per distinct file colour (``default`` where a part has none) and the face ids."""
    default = tuple(MATERIAL_DEFAULTS["diffuse"]["color"])
    palette: list = []
    ids = np.zeros(n_faces, np.int32)
    start = 0
    for color, count in colors:
        c = default if color is None else color
        if c not in palette:
            palette.append(c)
        ids[start:start + count] = palette.index(c)
        start += count
    names = ["default" if c == default else f"file{k}" for k, c in enumerate(palette)]
    return [Material(name=n, kind="diffuse", color=c) for n, c in zip(names, palette)], ids


def _bare_mesh_scene(p: Path) -> Scene:
    verts, faces, colors = load_mesh_colored(p)
    materials, material_ids = _file_materials(colors, faces.shape[0])
    used = verts[faces.reshape(-1)]
    lo, hi = used.min(axis=0).astype(np.float64), used.max(axis=0).astype(np.float64)
    problem = scale_problem(lo, hi)
    if problem:  # before the automatic camera, which would fail on a tiny mesh with its own error
        raise SceneError(f"{p}: {problem}")
    try:  # the automatic camera and light, and the scene's own checks
        cam = Camera.framing(lo, hi)
        centre = 0.5 * (lo + hi)
        size = float(np.linalg.norm(hi - lo)) or 1.0
        # above and in front (towards the camera), slightly to the side
        eye = np.asarray(cam.eye)
        to_eye = eye - centre
        to_eye /= np.linalg.norm(to_eye) or 1.0
        pos = centre + size * (0.6 * to_eye + np.array([0.0, 0.8, 0.0]))
        light = Light(position=pos, intensity=np.full(3, size * size))
        return Scene(
            name=safe_scene_name(p.stem),
            vertices=verts,
            faces=faces,
            camera=cam,
            lights=[light],
            materials=materials,
            material_ids=material_ids,
            mesh_triangles=int(faces.shape[0]),
            path=p,
            description=f"bare mesh {p.name}",
        )
    except ValueError as exc:
        raise SceneError(f"{p}: {exc}") from None
