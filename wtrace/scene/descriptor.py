"""Scene descriptors: one small parser per TOML table (see ``scenes/bunny.toml``).

Every table rejects unknown keys (a typo such as ``colour`` is an error, not
a silent default), every number is checked where it will be used, in
float32, and every error names the file, the table and the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib  # type: ignore[no-redef]

from ..base import limits
from ..geometry.camera import Camera
from .meshes import icosphere, load_mesh, read_bounded
from .model import (
    MATERIAL_DEFAULTS,
    MATERIAL_KINDS,
    MATERIAL_RANGES,
    Light,
    Material,
    Scene,
    SceneError,
    check_range,
    check_scene_name,
    safe_scene_name,
)

__all__ = ["load_descriptor"]

_TOP_KEYS = ("name", "mesh", "description", "camera", "lights", "materials", "default_material", "regions", "spheres")
_CAMERA_KEYS = ("eye", "target", "up", "fov")
_LIGHT_KEYS = ("position", "intensity")
_MATERIAL_KEYS = ("kind", "color", "specular", "shininess", "reflectivity", "ior")
_REGION_KEYS = ("material", "lo", "hi")
_SPHERE_KEYS = ("center", "radius", "material", "subdivisions")
_MISSING = object()


class _Table:
    """One TOML table: its unknown-key check and typed getters whose errors name file, table and key."""

    def __init__(self, p: Path, where: str, table: Any, keys: tuple[str, ...]):
        self.p, self.where = p, where
        if not isinstance(table, dict):
            raise self.error(f"{where} must be a table, got {type(table).__name__}")
        unknown = sorted(set(table) - set(keys))
        if unknown:
            raise self.error(f"{where}: unknown field(s) {', '.join(unknown)} (known: {', '.join(keys)})")
        self.t = table

    def error(self, msg: str) -> SceneError:
        return SceneError(f"{self.p}: {msg}")

    def value(self, key: str, default: Any) -> Any:
        if key in self.t:
            return self.t[key]
        if default is _MISSING:
            raise self.error(f"{self.where}: missing field '{key}'")
        return default

    def vec(self, key: str, default: Any = _MISSING, lo: float | None = None, hi: float | None = None) -> np.ndarray:
        """A list of 3 numbers, finite in float32 and in [lo, hi], as float64."""
        val = self.value(key, default)
        if isinstance(val, tuple):
            val = list(val)
        if not isinstance(val, list) or len(val) != 3 or not all(_is_number(c) for c in val):
            raise self.error(f"{self.where}.{key} must be a list of 3 numbers, got {val!r}")
        self._check(key, val, lo, hi)
        return np.asarray(val, dtype=np.float64)

    def num(self, key: str, default: Any = _MISSING, lo: float | None = None, hi: float | None = None) -> float:
        """A number, finite in float32 and in [lo, hi]."""
        val = self.value(key, default)
        if not _is_number(val):
            raise self.error(f"{self.where}.{key} must be a finite number, got {val!r}")
        self._check(key, val, lo, hi)
        return float(val)

    def integer(self, key: str, default: Any, lo: int, hi: int) -> int:
        val = self.value(key, default)
        if not isinstance(val, int) or isinstance(val, bool) or not lo <= val <= hi:
            raise self.error(f"{self.where}.{key} must be an int in {lo}..{hi}, got {val!r}")
        return val

    def string(self, key: str, default: Any = _MISSING) -> str:
        val = self.value(key, default)
        if not isinstance(val, str):
            raise self.error(f"{self.where}.{key} must be a string, got {val!r}")
        return val

    def _check(self, key: str, val: Any, lo: float | None, hi: float | None) -> None:
        try:
            check_range(f"{self.where}.{key}", val, lo, hi)
        except ValueError as exc:
            raise self.error(str(exc)) from None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _array_of_tables(p: Path, doc: dict, key: str) -> list:
    val = doc.get(key, [])
    if not isinstance(val, list) or not all(isinstance(x, dict) for x in val):
        raise SceneError(f"{p}: '{key}' must be an array of tables ([[{key}]])")
    return val


# -------------------------------------------------------------------- tables
def _read(p: Path) -> dict[str, Any]:
    data = read_bounded(p, limits.MAX_DESCRIPTOR_BYTES, "descriptor")
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise SceneError(f"{p}: descriptor is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{p}: invalid TOML ({exc})") from None
    except RecursionError:  # deeply nested arrays
        raise SceneError(f"{p}: invalid TOML (nested too deeply)") from None


def _parse_camera(p: Path, doc: dict) -> Camera:
    if "camera" not in doc:
        raise SceneError(f"{p}: missing [camera] table")
    t = _Table(p, "camera", doc["camera"], _CAMERA_KEYS)
    try:
        return Camera(
            eye=tuple(t.vec("eye")),
            target=tuple(t.vec("target")),
            up=tuple(t.vec("up", (0.0, 1.0, 0.0))),
            fov=t.num("fov", 45.0),
        )
    except ValueError as exc:
        raise SceneError(f"{p}: bad camera: {exc}") from None


def _parse_lights(p: Path, doc: dict) -> list[Light]:
    tables = _array_of_tables(p, doc, "lights")
    if not 1 <= len(tables) <= limits.MAX_LIGHTS:
        raise SceneError(f"{p}: {len(tables)} [[lights]] entries; 1 to {limits.MAX_LIGHTS} are supported")
    lights = []
    for i, lt in enumerate(tables):
        t = _Table(p, f"lights[{i}]", lt, _LIGHT_KEYS)
        lights.append(Light(t.vec("position"), t.vec("intensity", lo=0.0)))
    return lights


def _parse_material(p: Path, name: str, table: Any) -> Material:
    where = f"materials.{name}"
    t = _Table(p, where, table, _MATERIAL_KEYS)
    kind = t.string("kind", "diffuse")
    if kind not in MATERIAL_KINDS:
        raise SceneError(f"{p}: {where}.kind must be one of {MATERIAL_KINDS}, got {kind!r}")
    defaults = MATERIAL_DEFAULTS[kind]
    values = {k: t.num(k, defaults[k], *MATERIAL_RANGES[k]) for k in ("specular", "shininess", "reflectivity", "ior")}
    color = t.vec("color", defaults["color"], *MATERIAL_RANGES["color"])
    return Material(name=name, kind=kind, color=color, **values)


def _parse_materials(p: Path, doc: dict) -> list[Material]:
    tables = doc.get("materials")
    if not isinstance(tables, dict) or not tables:
        raise SceneError(f"{p}: missing [materials.<name>] tables")
    return [_parse_material(p, name, t) for name, t in tables.items()]


def _material_index(p: Path, materials: list[Material], name: Any, where: str) -> int:
    for i, m in enumerate(materials):
        if m.name == name:
            return i
    raise SceneError(f"{p}: {where}: unknown material {name!r} (defined: {', '.join(m.name for m in materials)})")


def _apply_regions(p: Path, doc: dict, materials: list, verts: np.ndarray, faces: np.ndarray, ids: np.ndarray) -> None:
    """Set ``ids`` of the triangles whose centroid is in each region's box; later regions win."""
    tables = _array_of_tables(p, doc, "regions")
    if not tables:
        return
    centroids = verts[faces].astype(np.float64).mean(axis=1)
    for i, rt in enumerate(tables):
        t = _Table(p, f"regions[{i}]", rt, _REGION_KEYS)
        mid = _material_index(p, materials, t.value("material", _MISSING), f"regions[{i}].material")
        lo, hi = t.vec("lo"), t.vec("hi")
        if (lo > hi).any():
            raise SceneError(f"{p}: regions[{i}]: lo {lo.tolist()} must be <= hi {hi.tolist()}")
        ids[np.all((centroids >= lo) & (centroids <= hi), axis=1)] = mid


def _parse_spheres(p: Path, doc: dict, materials: list, first_vertex: int) -> list[tuple[np.ndarray, ...]]:
    """(vertices float32, faces int32, material ids) of each sphere, indexed after ``first_vertex``."""
    parts: list[tuple[np.ndarray, ...]] = []
    nv = first_vertex
    for i, st in enumerate(_array_of_tables(p, doc, "spheres")):
        where = f"spheres[{i}]"
        t = _Table(p, where, st, _SPHERE_KEYS)
        centre, radius = t.vec("center"), t.num("radius")
        if radius <= 0:
            raise SceneError(f"{p}: {where}.radius must be > 0, got {radius}")
        mid = _material_index(p, materials, t.value("material", _MISSING), f"{where}.material")
        sv, sf = icosphere(t.integer("subdivisions", 3, 0, 6))
        with np.errstate(over="ignore", invalid="ignore"):
            v = (centre + radius * sv).astype(np.float32)
        if not np.isfinite(v).all():
            raise SceneError(f"{p}: {where}: center {centre.tolist()} and radius {radius} overflow float32")
        parts.append((v, (sf + nv).astype(np.int32), np.full(len(sf), mid, np.int32)))
        nv += len(sv)
    return parts


def _parse_mesh(p: Path, doc: dict) -> tuple[np.ndarray, np.ndarray]:
    mesh = doc.get("mesh")
    if not isinstance(mesh, str) or not mesh:
        raise SceneError(f"{p}: missing or non-string field 'mesh'")
    try:
        path = Path(mesh) if Path(mesh).is_absolute() else (p.parent / mesh).resolve()
        return load_mesh(path)
    except SceneError as exc:
        raise SceneError(f"{p}: bad mesh: {exc}") from None
    except (OSError, ValueError) as exc:  # a mesh path the OS cannot even resolve (too long, NUL byte)
        raise SceneError(f"{p}: bad mesh path {mesh!r} ({exc})") from None


# ---------------------------------------------------------------- the scene
def load_descriptor(p: Path) -> Scene:
    """Load the scene a ``.toml`` descriptor describes; ``SceneError`` naming the file on any problem."""
    doc = _read(p)
    _Table(p, "top level", doc, _TOP_KEYS)
    # A file name becomes a safe stem as a bare mesh's does; a name the descriptor states must be safe as written.
    name = doc.get("name", safe_scene_name(p.stem))
    try:
        check_scene_name(name)
    except SceneError as exc:
        raise SceneError(f"{p}: 'name': {exc}") from None
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise SceneError(f"{p}: 'description' must be a string")
    verts, faces = _parse_mesh(p, doc)
    camera = _parse_camera(p, doc)
    lights = _parse_lights(p, doc)
    materials = _parse_materials(p, doc)
    default_id = _material_index(p, materials, doc.get("default_material", materials[0].name), "default_material")
    ids = np.full(len(faces), default_id, dtype=np.int32)
    _apply_regions(p, doc, materials, verts, faces, ids)
    parts = [(verts, faces, ids)] + _parse_spheres(p, doc, materials, len(verts))
    try:
        return Scene(
            name=name,
            vertices=np.concatenate([v for v, _, _ in parts]),
            faces=np.concatenate([f for _, f, _ in parts]),
            camera=camera,
            lights=lights,
            materials=materials,
            material_ids=np.concatenate([m for _, _, m in parts]),
            mesh_triangles=int(len(faces)),
            path=p,
            description=description,
            default_material=default_id,
        )
    except SceneError as exc:
        raise SceneError(f"{p}: {exc}") from None

