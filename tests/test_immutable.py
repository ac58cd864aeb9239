"""Nothing cached from a ``Scene`` or a ``Bvh`` can go stale: neither can be changed once built.

A scene's tree, its uploaded materials and lights and its bounds, and a tree's
device copies and wide tree, are made on first use and kept.  The one rule:
every edit after construction is refused with a clear error (an assignment:
``FrozenInstanceError`` saying to make a new object; a list edit: the tuple's
``TypeError`` / ``AttributeError``; a write into an array: numpy's read-only
``ValueError``), and the caller's own arrays and lists can change freely
afterwards.  The oracle of "nothing went stale": what a scene or tree freshly
built from the same content answers (a small render, the secondary and shadow
coherence maps, single-ray hits), after a first use filled every cache.
"""

from __future__ import annotations

import dataclasses
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

import wtrace
from wtrace import Bvh, Camera, Light, Material, Scene, build_bvh

SIZE = 12  # pixels a side: every answer below is a few milliseconds


def quad(corner, u, v) -> tuple[np.ndarray, np.ndarray]:
    c, u, v = (np.asarray(x, np.float32) for x in (corner, u, v))
    return np.array([c, c + u, c + u + v, c + v], np.float32), np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def box(lo, size) -> list[tuple[np.ndarray, np.ndarray]]:
    x, y, z = np.eye(3, dtype=np.float32) * size
    lo = np.asarray(lo, np.float32)
    hi = lo + size
    return [quad(lo, y, x), quad(lo, z, y), quad(lo, x, z), quad(hi, -x, -y), quad(hi, -y, -z), quad(hi, -z, -x)]


LIGHTS = [Light((1.0, 3.0, 2.0), (6.0, 6.0, 6.0)), Light((-1.5, 2.5, 1.0), (3.0, 2.0, 2.0))]
MATERIALS = [Material("floor", "diffuse", (0.6, 0.6, 0.6)), Material("mirror", "mirror", (0.9, 0.9, 0.9)),
             Material("red", "diffuse", (0.8, 0.1, 0.1), specular=0.5)]
CAMERA = Camera((0.3, 1.4, 4.0), (0.0, 0.5, 0.0), fov=50.0)


def scene_fields() -> dict:
    """A floor, a mirror behind and a box on the floor, two lights: every pass has work (writeable inputs)."""
    parts = [(quad((-3, 0, 3.5), (6, 0, 0), (0, 0, -5.5)), 0), (quad((-3, 0, -2), (6, 0, 0), (0, 3, 0)), 1)]
    parts += [(p, 2) for p in box((-0.4, 0.0, -0.3), 0.8)]
    verts, faces, ids, n = [], [], [], 0
    for (v, f), mid in parts:
        verts.append(v)
        faces.append(f + n)
        ids.append(np.full(len(f), mid, np.int32))
        n += len(v)
    faces_ = np.concatenate(faces)
    return dict(name="edits", vertices=np.concatenate(verts), faces=faces_, camera=CAMERA, lights=list(LIGHTS),
                materials=list(MATERIALS), material_ids=np.concatenate(ids), mesh_triangles=len(faces_),
                path=None, description="a scene to edit", default_material=0)


def answers(scene: Scene) -> dict[str, np.ndarray]:
    """Every per-pixel / per-ray array of a render, a secondary and a shadow coherence map (times left out)."""
    results = {
        "render": wtrace.render(scene, SIZE, SIZE, max_depth=2, threads=1),
        "secondary": wtrace.secondary_coherence_map(scene, SIZE, SIZE, depth=1, threads=1),
        "shadow": wtrace.shadow_coherence_map(scene, SIZE, SIZE, light=1, threads=1),
    }
    return {f"{kind}.{k}": v for kind, r in results.items() for k, v in vars(r).items() if isinstance(v, np.ndarray)}


def assert_same(got: dict, want: dict) -> None:
    assert got.keys() == want.keys()
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)


@pytest.fixture(scope="module")
def fresh() -> dict[str, np.ndarray]:
    """The answers of a scene that nothing was ever done to."""
    out = answers(Scene(**scene_fields()))
    assert (out["render.triangle"] >= 0).all() and (out["secondary.triangle"] >= 0).any() and out["shadow.blocked"].any()
    return out


def used_scene() -> Scene:
    """A scene whose caches are all filled (tree, device copies, uploads, bounds)."""
    scene = Scene(**scene_fields())
    answers(scene)
    assert scene.__dict__.get("_bvh") is not None and scene._bvh._device_cache
    return scene


# ------------------------------------------------------------------ the scene
#: A different, valid value for every field of a scene.
NEW_VALUES = {
    "name": "other", "vertices": scene_fields()["vertices"] + 0.25, "faces": scene_fields()["faces"][::-1].copy(),
    "camera": Camera((0.0, 1.0, 3.0), (0.0, 0.0, 0.0)), "lights": [Light((0.5, 2.0, 3.0), (4, 4, 4)), LIGHTS[0]], "materials": MATERIALS[::-1],
    "material_ids": np.full(len(scene_fields()["faces"]), 1, np.int32), "mesh_triangles": 0, "path": "x.toml",
    "description": "other", "default_material": 2,
}  # fmt: skip


def test_every_field_has_a_new_value() -> None:
    assert sorted(NEW_VALUES) == sorted(f.name for f in dataclasses.fields(Scene))


@pytest.mark.parametrize("field", sorted(NEW_VALUES))
def test_assigning_a_field_after_use_is_refused(field: str, fresh) -> None:
    scene = used_scene()
    with pytest.raises(FrozenInstanceError, match=rf"Scene\.{field}: .*make a new scene.*dataclasses\.replace"):
        setattr(scene, field, NEW_VALUES[field])
    with pytest.raises(FrozenInstanceError, match=f"Scene.{field}"):
        delattr(scene, field)
    assert_same(answers(scene), fresh)


@pytest.mark.parametrize("field", ["lights", "materials"])
@pytest.mark.parametrize("edit", ["item", "delete", "append", "extend", "augmented"])
def test_editing_the_lights_or_materials_in_place_is_refused(field: str, edit: str, fresh) -> None:
    scene = used_scene()
    items = getattr(scene, field)
    other = NEW_VALUES[field][0]
    with pytest.raises((TypeError, AttributeError)):
        if edit == "item":
            items[0] = other
        elif edit == "delete":
            del items[0]
        elif edit == "append":
            items.append(other)
        elif edit == "extend":
            items.extend([other])
        else:
            setattr(scene, field, items + (other,))
    assert isinstance(items, tuple) and getattr(scene, field) == tuple(scene_fields()[field])
    assert_same(answers(scene), fresh)


ARRAYS = {
    "vertices": lambda s: s.vertices, "faces": lambda s: s.faces, "material_ids": lambda s: s.material_ids,
    "light position": lambda s: s.lights[0].position, "light intensity": lambda s: s.lights[0].intensity,
    "material color": lambda s: s.materials[2].color,
}  # fmt: skip


@pytest.mark.parametrize("array", sorted(ARRAYS))
@pytest.mark.parametrize("how", ["item", "slice", "inplace", "copyto", "writeable"])
def test_writing_into_a_scene_array_is_refused(array: str, how: str, fresh) -> None:
    scene = used_scene()
    arr = ARRAYS[array](scene)
    with pytest.raises(ValueError, match="read-only|WRITEABLE"):
        if how == "item":
            arr.reshape(-1)[0] = 0
        elif how == "slice":
            arr[:1] = arr[:1] * 0
        elif how == "inplace":
            arr += arr.dtype.type(1)
        elif how == "copyto":
            np.copyto(arr, np.zeros_like(arr))
        else:
            arr.flags.writeable = True  # numpy refuses it on a view of a read-only array
    assert_same(answers(scene), fresh)


@pytest.mark.parametrize("view", [False, True])
def test_the_callers_arrays_and_lists_stay_the_callers(view: bool, fresh) -> None:
    """Edits to what was passed in, after the first render, change nothing of the scene."""
    given = scene_fields()
    kw = dict(given)
    if view:  # read-only views of memory the caller can still write: copied all the same
        for key in ("vertices", "faces", "material_ids"):
            kw[key] = given[key].view()
            kw[key].flags.writeable = False
    scene = Scene(**kw)
    answers(scene)
    for key in ("vertices", "faces", "material_ids"):
        assert not np.shares_memory(getattr(scene, key), given[key]), key
    given["vertices"] += 0.5
    given["faces"][:] = given["faces"][::-1].copy()
    given["material_ids"][:] = 1
    kw["lights"].append(LIGHTS[1])
    kw["materials"][0] = MATERIALS[1]
    assert scene.lights == tuple(LIGHTS) and scene.materials == tuple(MATERIALS)
    assert_same(answers(scene), fresh)


@pytest.mark.parametrize("field", ["vertices", "camera", "lights", "materials", "material_ids"])
def test_a_replaced_scene_answers_as_a_fresh_one(field: str, fresh) -> None:
    """The documented way to change a scene: ``dataclasses.replace`` after a first use shares no stale cache."""
    scene = used_scene()
    new = dataclasses.replace(scene, **{field: NEW_VALUES[field]})
    want = answers(Scene(**dict(scene_fields(), **{field: NEW_VALUES[field]})))
    assert_same(answers(new), want)
    assert any(not np.array_equal(want[k], fresh[k]) for k in fresh if k.startswith("render.")), "the edit shows"
    assert_same(answers(scene), fresh)  # and the original is as it was


# ------------------------------------------------------------------- the tree
def mesh() -> tuple[np.ndarray, np.ndarray]:
    fields = scene_fields()
    return fields["vertices"], fields["faces"]


def rays() -> tuple[np.ndarray, np.ndarray]:
    return CAMERA.rays(SIZE, SIZE)


def hits(bvh: Bvh) -> list[np.ndarray]:
    """Closest hits of the camera's rays, binary and wide tree, and any-hit: every cached array in use."""
    o, d = rays()
    out = []
    for opts in ("pet", "pet,wide"):
        h = wtrace.trace(bvh, o, d, optimizations=opts)
        out += [h.t, h.triangle, h.u, h.v]
    out.append(wtrace.trace(bvh, o, d, any_hit=True).hit)
    return out


def assert_same_hits(got: list, want: list) -> None:
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


@pytest.fixture(scope="module")
def fresh_hits() -> list[np.ndarray]:
    out = hits(build_bvh(*mesh()))
    assert (out[1] >= 0).mean() > 0.8
    return out


def used_tree() -> Bvh:
    bvh = build_bvh(*mesh())
    hits(bvh)
    assert ("wide" in str(bvh._device_cache.keys())) and "cpu" in bvh._device_cache
    return bvh


BVH_ATTRIBUTES = ["node_lo", "node_hi", "node_first", "node_count", "node_link", "child_box", "root_box", "prim_idx",
                  "vertices", "faces", "config", "build_seconds", "_device_cache"]


@pytest.mark.parametrize("attr", BVH_ATTRIBUTES)
def test_assigning_a_tree_attribute_is_refused(attr: str, fresh_hits) -> None:
    bvh = used_tree()
    value = getattr(bvh, attr)
    new = {} if attr == "_device_cache" else wtrace.BuildConfig(leaf_size=2) if attr == "config" else (
        1.0 if attr == "build_seconds" else value + 100)  # e.g. bvh.vertices = v + 100: every ray missed
    with pytest.raises(FrozenInstanceError, match=rf"Bvh\.{attr}: .*build a new tree"):
        setattr(bvh, attr, new)
    with pytest.raises(FrozenInstanceError, match=rf"Bvh\.{attr}"):
        delattr(bvh, attr)
    assert_same_hits(hits(bvh), fresh_hits)


@pytest.mark.parametrize("attr", ["node_link", "child_box", "root_box", "prim_idx", "vertices", "faces", "node_lo",
                                  "node_first"])
@pytest.mark.parametrize("how", ["item", "writeable"])
def test_writing_into_a_tree_array_is_refused(attr: str, how: str, fresh_hits) -> None:
    bvh = used_tree()
    arr = getattr(bvh, attr)
    with pytest.raises(ValueError, match="read-only|WRITEABLE"):
        if how == "item":
            arr.reshape(-1)[0] = 100
        else:
            arr.flags.writeable = True
    assert_same_hits(hits(bvh), fresh_hits)


@pytest.mark.parametrize("dtypes", [(np.float32, np.int32), (np.float64, np.int64)])
@pytest.mark.parametrize("view", [False, True])
def test_build_bvh_keeps_no_array_the_caller_can_write(dtypes, view: bool, fresh_hits) -> None:
    v, f = (a.astype(t) for a, t in zip(mesh(), dtypes))
    given = (v.view(), f.view()) if view else (v, f)
    for a in given if view else ():
        a.flags.writeable = False  # read-only views of writeable memory
    bvh = build_bvh(*given)
    hits(bvh)
    v += 100
    f[:] = 0
    assert_same_hits(hits(bvh), fresh_hits)


def test_a_hand_made_tree_keeps_no_array_the_caller_can_write(fresh_hits) -> None:
    built = build_bvh(*mesh())
    nodes = [a.copy() for a in (built.node_lo, built.node_hi, built.node_first, built.node_count, built.prim_idx)]
    v, f = mesh()
    bvh = Bvh(*nodes, v, f, built.config)
    assert_same_hits(hits(bvh), fresh_hits)
    for a in (*nodes, v, f):
        a[...] = 0
    assert_same_hits(hits(bvh), fresh_hits)
    bvh.validate()
