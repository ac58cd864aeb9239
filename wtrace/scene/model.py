"""The scene model: :class:`Scene`, :class:`Light`, :class:`Material`, :class:`SceneError` and their checks.

Loading lives beside it (:mod:`wtrace.scene.loading`, :mod:`wtrace.scene.meshes`,
:mod:`wtrace.scene.descriptor`). A scene descriptor ``<name>.toml`` names a mesh file (relative to the
descriptor) and supplies what the mesh lacks: a camera, point lights,
materials, material regions and optional extra spheres (parsed in
:mod:`wtrace.scene.descriptor`). The five bundled scenes ship inside the package
(``scenes/`` in the checkout, ``wtrace/scenes/`` once installed; see ``bunny.toml`` for the format); ``$WTRACE_SCENES``
adds folders searched first.

Triangle ids: the mesh's triangles keep the file's order (``0 ..
mesh_triangles - 1``); extra objects (spheres) are appended after them.

A :class:`Scene` checks itself when built (types, shapes, index ranges,
material ids, light count, a safe ``name``, a coordinate range wtrace traces
correctly) and is immutable afterwards: its BVH, uploads and bounds are
cached on first use, so an edit would be silently ignored.  Make a new scene
(``dataclasses.replace``) instead.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..base import limits
from ..base.checks import INTEGER, REAL, as_array, check_instance, check_int, is_number
from ..base.limits import MATERIAL_KINDS
from ..base.readonly import ReadOnlyState, frozen
from ..geometry.camera import Camera, as_vec3

__all__ = [
    "SceneError",
    "Light",
    "Material",
    "Scene",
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
    return frozen(arr, np.float32)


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
            if not is_number(value):
                raise ValueError(f"material {self.name}: {key} must be a number, got {value!r}")
            check_range(f"material {self.name}: {key}", value, *MATERIAL_RANGES[key])
            object.__setattr__(self, key, float(value))


# ---------------------------------------------------------------------- scene
#: A scene name becomes an output file stem: letters, digits, ``_ . + -``, no
#: leading dot, at most 100 characters (so no ``/``, ``..``, control characters).
_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,99}")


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
    """A loaded scene; checked when built, immutable afterwards.

    Attributes
    ----------
    name : str
        A safe file stem (output files are named after it).
    vertices : ndarray, shape (V, 3), float32, read-only
    faces : ndarray, shape (F, 3), int32, read-only
        Vertex indices; the first ``mesh_triangles`` rows are the mesh file's
        faces in file order, the rest are extra objects (spheres).
    camera : Camera
    lights : tuple of Light
        At most ``limits.MAX_LIGHTS`` (given as a list or a tuple).
    materials : tuple of Material
        At least one (given as a list or a tuple).
    material_ids : ndarray, shape (F,), int32, read-only
        Index into ``materials`` for every triangle.
    mesh_triangles : int
        Number of triangles read from the mesh file.
    path : Path or None
        The descriptor (or bare mesh) the scene was loaded from (a ``str`` becomes a ``Path``).
    description : str
        The descriptor's one-line description.
    default_material : int
        Index of the descriptor's ``default_material``.

    A scene cannot be changed once built: its BVH, its uploaded materials and
    lights and its bounds are cached on first use, so its arrays are read-only
    (copies unless nothing can write to the given ones), ``lights`` and
    ``materials`` are tuples, and assigning a field raises
    ``dataclasses.FrozenInstanceError``.  Make a new scene instead, for
    example ``dataclasses.replace(scene, lights=[...])``.

    A scene pickles and copies at any time (its BVH's device cache stays
    behind); the copy's arrays are read-only too.

    Raises
    ------
    TypeError
        On a field of the wrong class: ``camera`` not a ``Camera``, ``lights``
        / ``materials`` not a list or tuple of ``Light`` / ``Material``,
        ``path`` not a path or None, ``description`` not a str.
    SceneError
        On arrays of the wrong dtype or shape, numbers that are not ints,
        indices out of range, too many lights, an unsafe name or coordinates
        outside the range wtrace traces correctly (see ``limits.MAX_COORDINATE``,
        ``MIN_EXTENT``, ``MIN_EXTENT_RATIO``).  The message names the field.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    camera: Camera
    lights: Sequence[Light]
    materials: Sequence[Material]
    material_ids: np.ndarray
    mesh_triangles: int
    path: Path | None = None
    description: str = ""
    default_material: int = 0

    _INSTEAD = ("a scene's BVH, uploads and bounds are cached from its fields; make a new scene, "
                "e.g. dataclasses.replace(scene, lights=[...])")

    def __post_init__(self) -> None:
        check_scene_name(self.name)  # it becomes an output file name, and it names the scene below
        try:
            _check_fields(self)
        except ValueError as exc:
            raise SceneError(f"scene {self.name}: {exc}") from None
        self._seal()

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


def _check_fields(sc: Scene) -> None:
    """Check every field of a scene under construction and store it in its kept form; ``ValueError`` naming it."""
    put = partial(object.__setattr__, sc)
    put("vertices", (geometry := _geometry(sc.vertices, sc.faces))[0])
    put("faces", geometry[1])
    check_instance(sc.camera, "camera", Camera, "a Camera")
    put("lights", _items(sc.lights, "lights", Light))
    if len(sc.lights) > limits.MAX_LIGHTS:
        raise ValueError(f"lights: at most {limits.MAX_LIGHTS} Light objects, got {len(sc.lights)}")
    put("materials", _items(sc.materials, "materials", Material))
    if not sc.materials:
        raise ValueError("materials must hold at least one Material")
    f, n = len(sc.faces), len(sc.materials)
    put("mesh_triangles", check_int(sc.mesh_triangles, "mesh_triangles", 0, f))
    put("default_material", check_int(sc.default_material, "default_material", 0, n - 1))
    ids = as_array(sc.material_ids, "material_ids", INTEGER)
    if ids.shape != (f,):
        raise ValueError(f"material_ids must have shape ({f},), got {ids.shape}")
    if ids.min() < 0 or ids.max() >= n:  # before the cast to int32, which would wrap
        bad = int(np.argmax((ids < 0) | (ids >= n)))
        raise ValueError(f"material_ids[{bad}] = {int(ids[bad])} out of range 0..{n - 1}")
    put("material_ids", frozen(ids, np.int32))
    if sc.path is not None:
        check_instance(sc.path, "path", (str, os.PathLike), "a path (str or os.PathLike) or None")
        put("path", Path(sc.path))
    check_instance(sc.description, "description", str, "a str")
    _check_scale(sc)


def _items(value: Any, name: str, cls: type) -> tuple:
    """``value`` as a tuple of ``cls`` objects: ``TypeError`` naming ``name`` unless it is a list or tuple of them."""
    check_instance(value, name, (list, tuple), f"a list or tuple of {cls.__name__}")
    for i, item in enumerate(value):
        check_instance(item, f"{name}[{i}]", cls, f"a {cls.__name__}")
    return tuple(value)


def _geometry(vertices: Any, faces: Any) -> tuple[np.ndarray, np.ndarray]:
    """The read-only float32 vertices and int32 faces of a scene, checked (indices before their cast, which wraps)."""
    v, f = as_array(vertices, "vertices", REAL), as_array(faces, "faces", INTEGER)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"faces must have shape (F, 3) with F >= 1, got {f.shape}")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"faces index vertices out of range 0..{len(v) - 1}")
    with np.errstate(over="ignore"):  # float64 beyond float32's range: refused just below
        v = frozen(v, np.float32)
    if not np.isfinite(v).all():
        raise ValueError("vertices contain NaN or infinite values (in float32)")
    return v, frozen(f, np.int32)


def scale_problem(lo: np.ndarray, hi: np.ndarray, far: float = 0.0) -> str | None:
    """Why box ``[lo, hi]`` (and points ``far`` from the origin) cannot be traced correctly, or None.

    The float32 tracer's bounds are measured in :mod:`wtrace.base.limits`.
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
        raise ValueError(problem)
