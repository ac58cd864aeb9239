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

A :class:`Scene` checks itself when built (shapes, index ranges, material
ids, light count, a safe ``name``, a coordinate range wtrace traces
correctly) and keeps its arrays read-only: the BVH and its device copy are
cached on first use, so an in-place edit would be silently ignored.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..base import limits
from ..geometry.camera import Camera, as_vec3
from ..base.readonly import ReadOnlyState
from ..base.limits import MATERIAL_KINDS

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
        # that wtrace.accel.device caches on the scene (as ``_bvh``).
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
        raise SceneError(f"scene {sc.name}: {problem}")
