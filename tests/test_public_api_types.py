"""Every public function given wrong argument types refuses them clearly.

Table-driven: for each public callable (everything callable in
``wtrace.__all__``, plus ``wtrace.tracing.shadows.trace_shadow_strands``,
``wtrace.study.frame.Frame.of`` and ``wtrace.Optimizations.parse``) and each of its
parameters, a set of wrong values of the wrong *type* (None where None is not
documented, a str where a number is expected, a float where an int is, bools,
lists, arbitrary objects).  Each must raise ``TypeError`` or ``ValueError``
(``SceneError`` is a ``ValueError``) whose message names the argument, raised
by wtrace's own code (the innermost frame lies in the ``wtrace`` package, so
no bare error escapes from numpy or Warp).  Numpy integer scalars are
accepted wherever ints are, numpy floats wherever floats are.

The hand-made ``Bvh`` container is checked the same way, field by field.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

import wtrace
from wtrace import (
    BuildConfig,
    Bvh,
    Camera,
    Light,
    Material,
    Optimizations,
    Scene,
    build_bvh,
    coherence_map,
    load_scene,
    pixel_order,
    render,
    trace,
    trace_camera,
    trace_shadows,
)
from wtrace.study.frame import Frame
from wtrace.tracing.shadows import trace_shadow_strands

WTRACE_DIR = Path(wtrace.__file__).resolve().parent


# --------------------------------------------------------------------------- #
# Valid arguments: a closed unit box seen from the front
# --------------------------------------------------------------------------- #
def _box():
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], np.float32)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int32)
    return v, f


V, F = _box()
CAM = Camera((0.5, 0.5, 3.0), (0.5, 0.5, 0.5))
BVH = build_bvh(V, F)
N = 16
ORG = np.tile(np.float32([[0.5, 0.5, 3.0]]), (N, 1))
DIR = np.tile(np.float32([[0.0, 0.0, -1.0]]), (N, 1))
TMAX = np.full(N, 10.0, np.float32)
PTS = np.tile(np.float32([[0.5, 0.5, 1.5]]), (N, 1))


def scene_kwargs() -> dict:
    return dict(name="box", vertices=V, faces=F, camera=CAM, lights=[Light((0.5, 2.0, 2.0), (5.0, 5.0, 5.0))],
                materials=[Material("m", "diffuse", (0.5, 0.5, 0.5))], material_ids=np.zeros(len(F), np.int32),
                mesh_triangles=len(F), path=None, description="", default_material=0)


SCENE = Scene(**scene_kwargs())

#: name -> (callable, valid keyword arguments); every parameter is listed.
CALLS = {
    "trace": (trace, lambda: dict(bvh=BVH, origins=ORG, directions=DIR, tmax=None, any_hit=False, tmin=None,
                                  optimizations="pet", device="cpu", threads=1, counters=True)),
    "trace_camera": (trace_camera, lambda: dict(bvh=BVH, camera=CAM, width=4, height=4, tile=4, threads=1,
                                                counters=True, device="cpu")),
    "trace_all": (wtrace.trace_all, lambda: dict(bvh=BVH, origins=ORG, directions=DIR, max_hits=100, tmin=None,
                                                 tmax=None, threads=1, device="cpu")),
    "trace_shadows": (trace_shadows, lambda: dict(bvh=BVH, points=PTS, light=(0.5, 2.0, 2.0), width=4, height=4,
                                                  tile=4, occ=True, threads=1, counters=False, device="cpu")),
    "trace_shadow_strands": (trace_shadow_strands, lambda: dict(bvh=BVH, origins=ORG, directions=DIR, tmax=TMAX,
                                                                optimizations="thesis", strand=None, threads=1,
                                                                occ_cache="triangle", shadow_order="pixel",
                                                                occ_keep="first", device="cpu")),
    "build_bvh": (build_bvh, lambda: dict(vertices=V, faces=F, leaf_size=4, bins=32, config=None, threads=1,
                                          progress=None)),
    "BuildConfig": (BuildConfig, lambda: dict(leaf_size=4, bins=32, traversal_cost=1.0, intersection_cost=1.0)),
    "Camera": (Camera, lambda: dict(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=45.0)),
    "Light": (Light, lambda: dict(position=(0.0, 1.0, 0.0), intensity=(1.0, 1.0, 1.0))),
    "Material": (Material, lambda: dict(name="m", kind="diffuse", color=(0.5, 0.5, 0.5), specular=0.2,
                                        shininess=32.0, reflectivity=0.0, ior=1.0)),
    "Optimizations": (Optimizations, lambda: dict(pet=True, seed=False, occ=False, set=False, packet=False,
                                                  wide=False, sort=False)),
    "Optimizations.parse": (Optimizations.parse, lambda: dict(value="pet", name="optimizations")),
    "Scene": (Scene, scene_kwargs),
    "coherence_map": (coherence_map, lambda: dict(scene=SCENE, width=4, height=4, order="scanline", strand=None,
                                                  camera=None, threads=1, optimizations="pet,seed", tile=8,
                                                  device="cpu", chunk=None, progress=None)),
    "render": (render, lambda: dict(scene=SCENE, width=4, height=4, order="hilbert", optimizations="all",
                                    max_depth=2, strand=None, threads=1, camera=None, tile=8, packet_tile=8,
                                    background=(0.1, 0.1, 0.1), ambient=0.08, occ_cache="triangle", stats=True,
                                    sort_key="direction", device="cpu")),
    "shadow_coherence_map": (wtrace.shadow_coherence_map, lambda: dict(
        scene=SCENE, width=4, height=4, order="hilbert", light=0, strand=None, optimizations="thesis", camera=None,
        threads=1, occ_cache="triangle", shadow_order="pixel", tile=8, device="cpu", occ_keep="first", progress=None)),
    "secondary_coherence_map": (wtrace.secondary_coherence_map, lambda: dict(
        scene=SCENE, width=4, height=4, depth=1, kind="all", order="hilbert", sort="morton", optimizations="pet,seed",
        threads=1, strand=None, max_depth=4, camera=None, tile=8, device="cpu")),
    "pixel_order": (pixel_order, lambda: dict(kind="hilbert", width=4, height=4, tile=8)),
    "load_scene": (load_scene, lambda: dict(name_or_path="bunny")),
    "Frame.of": (Frame.of, lambda: dict(scene=SCENE, width=4, height=4, order="hilbert", camera=None, tile=8)),
    "camera_path": (wtrace.camera_path, lambda: dict(scene=SCENE, kind="orbit", frames=2, step=1.0, camera=None)),
    "CameraPath": (wtrace.CameraPath, lambda: dict(cameras=(CAM, CAM))),
    "CameraPath.from_poses": (wtrace.CameraPath.from_poses, lambda: dict(poses=[CAM, CAM])),
    "frame_coherence_map": (wtrace.frame_coherence_map, lambda: dict(
        scene=SCENE, path=wtrace.CameraPath((CAM, CAM)), width=4, height=4, order="hilbert", strand=None, threads=1,
        optimizations="pet,seed", tile=8, device="cpu", frame_seed=False)),
}

#: Callables in wtrace.__all__ with no argument to get wrong, or plain result containers.
NOT_IN_TABLE = {
    "list_scenes": "takes no arguments",
    "SceneError": "an exception class",
    "Bvh": "the flat tree container build_bvh returns (hand-made trees: test_bvh_container_checks_its_fields)",
    "Hits": "a result container that trace() fills",
    "Shadows": "a result container that trace_shadows() fills",
    "AllHits": "a result container that trace_all() fills",
    "RayMeshIntersector": "trimesh's engine contract: trimesh builds it before the mesh has geometry, so the mesh "
                          "is checked at the first query (tests/test_ray_mesh.py)",
    "RenderResult": "a result container that render() fills",
    "CoherenceResult": "a result container that coherence_map() fills",
    "ShadowCoherenceResult": "a result container that shadow_coherence_map() fills",
    "SecondaryCoherenceResult": "a result container that secondary_coherence_map() fills",
    "TemporalCoherenceResult": "a result container that frame_coherence_map() fills",
    "CameraPathError": "an exception class",
}


# --------------------------------------------------------------------------- #
# Wrong values, by what the parameter expects
# --------------------------------------------------------------------------- #
class Obj:
    def __repr__(self) -> str:
        return "Obj()"


INT = [None, "4", 4.0, 2.5, True, False, np.float64(4.0), [4], Obj()]
FLOAT = [None, "1.0", True, [1.0, None], Obj(), b"1"]
BOOL = [None, "yes", 1, 0, 1.0, np.float64(1.0), [True]]
ARRAY = [None, "x", 1.0, True, [[1.0, 2.0]], np.array([["a", "b", "c"]]), np.array([[True, False, True]]), Obj()]
VEC3 = [None, "x", 1.0, True, (1.0, 2.0), ("a", "b", "c"), Obj()]
NAME = [None, 1, 2.5, True, b"hilbert", Obj()]
OBJECT = [None, 1, 2.5, True, Obj()]
DEVICE = NAME + ["gpu", ["cpu"]]  # "gpu" names no Warp device


def no_none(values):
    return [x for x in values if x is not None]


#: (call, argument) -> (wrong values, what the message must name; default the argument).
SPEC: dict[tuple[str, str], tuple[list, str | None]] = {}


def spec(call: str, kinds: dict) -> None:
    for arg, (values, *name) in kinds.items():
        SPEC[(call, arg)] = (values, name[0] if name else None)


spec("trace", {"bvh": (OBJECT + ["x"],), "origins": (ARRAY,), "directions": (ARRAY,),
               "tmax": (no_none(FLOAT) + [np.array(["1"] * N)],), "any_hit": (BOOL,),
               "tmin": (no_none(FLOAT) + [np.ones(N, bool)],), "optimizations": (NAME,), "device": (DEVICE,),
               "threads": (no_none(INT),), "counters": (BOOL,)})
spec("trace_all", {"bvh": (OBJECT + ["x"],), "origins": (ARRAY,), "directions": (ARRAY,),
                   "max_hits": (no_none(INT),), "tmin": (no_none(FLOAT),), "tmax": (no_none(FLOAT),),
                   "threads": (no_none(INT),), "device": (DEVICE,)})
spec("trace_camera", {"bvh": (OBJECT,), "camera": (OBJECT + ["x"],), "width": (INT,), "height": (INT,),
                      "tile": (INT,), "threads": (no_none(INT),), "counters": (BOOL,), "device": (DEVICE,)})
spec("trace_shadows", {"bvh": (OBJECT,), "points": (ARRAY,), "light": (VEC3,), "width": (INT,), "height": (INT,),
                       "tile": (INT,), "occ": (BOOL,), "threads": (no_none(INT),), "counters": (BOOL,),
                       "device": (DEVICE,)})
spec("trace_shadow_strands", {"bvh": (OBJECT,), "origins": (ARRAY,), "directions": (ARRAY,),
                              "tmax": ([None, "x", np.array(["1"] * N), np.ones(N, bool), Obj()],),
                              "optimizations": (NAME,), "strand": (no_none(INT),), "threads": (no_none(INT),),
                              "occ_cache": (NAME,), "shadow_order": (NAME,), "occ_keep": (NAME,),
                              "device": (DEVICE,)})
spec("build_bvh", {"vertices": (ARRAY,), "faces": (ARRAY + [np.full((1, 3), 0.5)],), "leaf_size": (INT,),
                   "bins": (INT,), "config": (no_none(OBJECT) + ["x"],), "threads": (no_none(INT),),
                   "progress": (no_none(BOOL),)})
spec("BuildConfig", {"leaf_size": (INT,), "bins": (INT,), "traversal_cost": (FLOAT,),
                     "intersection_cost": (FLOAT,)})
spec("Camera", {"eye": (VEC3,), "target": (VEC3,), "up": (VEC3,), "fov": (FLOAT,)})
spec("Light", {"position": (VEC3,), "intensity": (VEC3,)})
spec("Material", {"name": (OBJECT + [b"m"],), "kind": (NAME,), "color": (VEC3,), "specular": (FLOAT,),
                  "shininess": (FLOAT,), "reflectivity": (FLOAT,), "ior": (FLOAT,)})
spec("Optimizations", {k: (BOOL,) for k in ("pet", "seed", "occ", "set", "packet", "wide", "sort")})
spec("Optimizations.parse", {"value": (NAME + [[1, 2]], "optimizations"), "name": (OBJECT,)})
spec("Scene", {"name": (OBJECT,), "vertices": (ARRAY,), "faces": (ARRAY,), "camera": (OBJECT + ["x"],),
               "lights": (OBJECT + ["x", [1]],), "materials": (OBJECT + ["x", [1]],),
               "material_ids": (ARRAY[:2] + [Obj(), np.full(len(F), 0.5)],), "mesh_triangles": (INT,),
               "path": ([1, 2.5, True, Obj()],), "description": ([None, 1, Obj()],),
               "default_material": (INT,)})
spec("coherence_map", {"scene": (OBJECT,), "width": (INT,), "height": (INT,), "order": (NAME,),
                       "strand": (no_none(INT),), "camera": (no_none(OBJECT) + ["x"],),
                       "threads": (no_none(INT),), "optimizations": (NAME,), "tile": (INT,), "device": (DEVICE,),
                       "chunk": (no_none(INT),), "progress": (no_none(BOOL),)})
spec("render", {"scene": (OBJECT,), "width": (INT,), "height": (INT,), "order": (NAME,), "optimizations": (NAME,),
                "max_depth": (INT,), "strand": (no_none(INT),), "threads": (no_none(INT),),
                "camera": (no_none(OBJECT) + ["x"],), "tile": (INT,), "packet_tile": (INT,),
                "background": (VEC3 + [b"abc"],), "ambient": (FLOAT,), "occ_cache": (NAME,), "stats": (BOOL,),
                "sort_key": (no_none(NAME),), "device": (DEVICE,)})
spec("shadow_coherence_map", {"scene": (OBJECT,), "width": (INT,), "height": (INT,), "order": (NAME,),
                              "light": (INT,), "strand": (no_none(INT),), "optimizations": (NAME,),
                              "camera": (no_none(OBJECT) + ["x"],), "threads": (no_none(INT),),
                              "occ_cache": (NAME,), "shadow_order": (NAME,), "tile": (INT,), "device": (DEVICE,),
                              "occ_keep": (NAME,), "progress": (no_none(BOOL),)})
spec("secondary_coherence_map", {"scene": (OBJECT,), "width": (INT,), "height": (INT,), "depth": (INT,),
                                 "kind": (NAME,), "order": (NAME,), "sort": (no_none(NAME),),
                                 "optimizations": (NAME,), "threads": (no_none(INT),), "strand": (no_none(INT),),
                                 "max_depth": (INT,), "camera": (no_none(OBJECT) + ["x"],), "tile": (INT,),
                                 "device": (DEVICE,)})
spec("pixel_order", {"kind": (NAME,), "width": (INT,), "height": (INT,), "tile": (INT,)})
spec("load_scene", {"name_or_path": (OBJECT + [b"bunny", ["bunny"]],)})
spec("camera_path", {"scene": (OBJECT,), "kind": (NAME,), "frames": (INT,), "step": (no_none(FLOAT),),
                     "camera": (no_none(OBJECT) + ["x"],)})
spec("CameraPath", {"cameras": (OBJECT + ["x", [1]],)})
spec("CameraPath.from_poses", {"poses": (OBJECT + ["x"],)})
spec("frame_coherence_map", {"scene": (OBJECT,), "path": (OBJECT + ["x", [CAM]],), "width": (INT,), "height": (INT,),
                             "order": (NAME,), "strand": (no_none(INT),), "threads": (no_none(INT),),
                             "optimizations": (NAME,), "tile": (INT,), "device": (DEVICE,), "frame_seed": (BOOL,)})
spec("Frame.of", {"scene": (OBJECT,), "width": (INT,), "height": (INT,), "order": (NAME,),
                  "camera": (no_none(OBJECT) + ["x"],), "tile": (INT,)})

#: Parameters taking ints / floats: numpy scalars of the right kind must be accepted.
INT_ARGS = {("trace_camera", a) for a in ("width", "height", "tile", "threads")} | {
    ("trace_all", "max_hits"), ("trace_all", "threads"), ("trace", "threads")} | {
    ("trace_shadows", a) for a in ("width", "height", "tile", "threads")} | {
    ("trace_shadow_strands", "strand"), ("trace_shadow_strands", "threads"),
    ("build_bvh", "leaf_size"), ("build_bvh", "bins"), ("build_bvh", "threads"),
    ("BuildConfig", "leaf_size"), ("BuildConfig", "bins"),
    ("Scene", "mesh_triangles"), ("Scene", "default_material"),
    ("coherence_map", "width"), ("coherence_map", "height"), ("coherence_map", "strand"),
    ("coherence_map", "threads"), ("coherence_map", "tile"), ("coherence_map", "chunk"),
    ("render", "width"), ("render", "height"), ("render", "max_depth"), ("render", "strand"),
    ("render", "threads"), ("render", "tile"), ("render", "packet_tile"),
    ("pixel_order", "width"), ("pixel_order", "height"), ("pixel_order", "tile"),
    ("secondary_coherence_map", "width"), ("secondary_coherence_map", "height"),
    ("secondary_coherence_map", "depth"), ("secondary_coherence_map", "threads"),
    ("secondary_coherence_map", "strand"), ("secondary_coherence_map", "max_depth"),
    ("secondary_coherence_map", "tile"),
    ("Frame.of", "width"), ("Frame.of", "height"), ("Frame.of", "tile"),
    ("camera_path", "frames"), ("frame_coherence_map", "width"), ("frame_coherence_map", "height"),
    ("frame_coherence_map", "strand"), ("frame_coherence_map", "threads"), ("frame_coherence_map", "tile")}
FLOAT_ARGS = {("trace", "tmax"), ("trace", "tmin"), ("trace_all", "tmax"), ("trace_all", "tmin"), ("BuildConfig", "traversal_cost"),
              ("BuildConfig", "intersection_cost"), ("Camera", "fov"),
              ("render", "ambient"), ("camera_path", "step")} | {("Material", k) for k in ("specular", "shininess", "reflectivity", "ior")}

def _value_id(x) -> str:
    r = repr(x)
    return r if len(r) <= 30 else r[:27] + "..."


def _rows():
    return [pytest.param(call, arg, x, name or arg, id=f"{call}-{arg}={_value_id(x)}")
            for (call, arg), (values, name) in SPEC.items() for x in values]


# --------------------------------------------------------------------------- #
# Tests
# --------------------------------------------------------------------------- #
def test_the_table_covers_every_public_callable_and_parameter() -> None:
    public = {n for n in wtrace.__all__ if callable(getattr(wtrace, n))}
    assert public - set(CALLS) - set(NOT_IN_TABLE) == set(), "a public callable is missing from the table"
    for call, (fn, kwargs) in CALLS.items():
        params = [p for p in inspect.signature(fn).parameters.values()
                  if not p.name.startswith("_") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        assert sorted(kwargs()) == sorted(p.name for p in params), f"{call}: valid arguments cover every parameter"
        missing = [p.name for p in params if (call, p.name) not in SPEC]
        assert not missing, f"{call}: no wrong values for {missing}"


@pytest.mark.parametrize("call", sorted(CALLS))
def test_valid_arguments_are_accepted(call: str) -> None:
    fn, kwargs = CALLS[call]
    fn(**kwargs())


@pytest.mark.parametrize("call, arg, value, name", _rows())
def test_wrong_type_is_refused_naming_the_argument(call: str, arg: str, value, name: str) -> None:
    fn, kwargs = CALLS[call]
    kw = kwargs()
    kw[arg] = value
    with pytest.raises((TypeError, ValueError)) as exc:
        fn(**kw)
    msg = str(exc.value)
    assert name in msg or name.replace("_", " ") in msg, f"{call}({arg}={value!r}): no {name!r} in the message: {msg}"
    inner = Path(str(exc.traceback[-1].path)).resolve()
    assert WTRACE_DIR in inner.parents, f"{call}({arg}={value!r}) raised inside {inner}, not wtrace: {msg}"


@pytest.mark.parametrize("call, arg", sorted(INT_ARGS | FLOAT_ARGS))
def test_numpy_scalars_are_accepted(call: str, arg: str) -> None:
    fn, kwargs = CALLS[call]
    kw = kwargs()
    good = kw[arg]
    if good is None:  # an optional int: a value that works
        good = 1
    types = (np.int64, np.int32, np.uint8) if (call, arg) in INT_ARGS else (np.float64, np.float32)
    for t in types:
        kw[arg] = t(good)
        fn(**kw)


def _bvh_fields(**change) -> dict:
    kw = dict(node_lo=BVH.node_lo, node_hi=BVH.node_hi, node_first=BVH.node_first, node_count=BVH.node_count,
              prim_idx=BVH.prim_idx, vertices=V, faces=F, config=BuildConfig(), build_seconds=0.0)
    kw.update(change)
    return kw


@pytest.mark.parametrize("field", ["node_lo", "node_hi", "node_first", "node_count", "prim_idx", "vertices", "faces",
                                   "config", "build_seconds"])
def test_bvh_container_checks_its_fields(field: str) -> None:
    Bvh(**_bvh_fields())  # the valid fields are accepted
    wrong = [None, "x", Obj(), [[1.0, None]], np.array([["a", "b", "c"]])]
    if field in ("node_first", "node_count", "prim_idx", "faces"):
        wrong += [np.full(BVH.node_first.shape, 0.5), np.ones(BVH.node_first.shape, bool)]
    if field == "build_seconds":
        wrong += [True, -1.0, float("nan")]
    for bad in wrong:
        with pytest.raises((TypeError, ValueError)) as exc:
            Bvh(**_bvh_fields(**{field: bad}))
        assert field in str(exc.value), f"Bvh({field}={bad!r}): {exc.value}"
        inner = Path(str(exc.traceback[-1].path)).resolve()
        assert WTRACE_DIR in inner.parents, f"Bvh({field}={bad!r}) raised inside {inner}: {exc.value}"


@pytest.mark.parametrize("field, bad", [("node_lo", np.zeros((3, 2))), ("node_hi", np.zeros(5)),
                                        ("node_first", np.zeros((2, 2), np.int32)), ("prim_idx", np.zeros((2, 2), int)),
                                        ("vertices", np.zeros((4, 2))), ("faces", np.zeros((2, 4), int))])
def test_bvh_container_refuses_wrong_shapes_naming_the_field(field: str, bad) -> None:
    with pytest.raises(ValueError, match=f"{field} must have shape"):
        Bvh(**_bvh_fields(**{field: bad}))


@pytest.mark.parametrize("field", ["faces", "material_ids"])
def test_scene_indices_beyond_int32_are_refused_not_wrapped(field: str) -> None:
    """int64 indices 2**32 + k would become k in int32, a valid index: refused before the cast."""
    kw = scene_kwargs()
    kw[field] = kw[field].astype(np.int64)
    kw[field].reshape(-1)[0] += 2**32
    with pytest.raises(ValueError, match=f"{field}.* out of range"):
        Scene(**kw)


@pytest.mark.parametrize("field", ["node_first", "node_count", "prim_idx", "faces"])
def test_bvh_integers_beyond_int32_are_refused_not_wrapped(field: str) -> None:
    bad = np.array(_bvh_fields()[field], np.int64)
    bad.reshape(-1)[0] += 2**32
    with pytest.raises(ValueError, match=f"{field} must be int32 values"):
        Bvh(**_bvh_fields(**{field: bad}))


@pytest.mark.parametrize("field, bad", [("node_link", 5), ("node_link", np.zeros((3, 3), np.int32)),
                                        ("child_box", np.zeros((3, 3))), ("root_box", np.zeros((3, 3))),
                                        ("prim_idx", "x"), ("config", None), ("build_seconds", "1")])
def test_bvh_from_layout_checks_its_fields(field: str, bad) -> None:
    kw = dict(node_link=BVH.node_link, child_box=BVH.child_box, root_box=BVH.root_box, prim_idx=BVH.prim_idx,
              vertices=V, faces=F, config=BuildConfig(), build_seconds=0.0)
    Bvh.from_layout(**kw)
    kw[field] = bad
    with pytest.raises((TypeError, ValueError), match=field):
        Bvh.from_layout(**kw)
