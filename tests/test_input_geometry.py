"""Geometry input rules: vertices no face uses, the traceable coordinate range, rays starting on a face.

Oracles: the same mesh without the extra vertices (answers must be identical,
bit for bit), float64 brute force over every triangle, hand-computed boxes.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh
from hypothesis import given, note
from hypothesis import strategies as st

import wtrace
from wtrace import RayMeshIntersector
from wtrace.accel.bvh import range_problem
from wtrace.base.limits import MAX_COORDINATE, MIN_EXTENT_RATIO

_MESHES = {
    "sphere": lambda: trimesh.creation.icosphere(1),
    "box": lambda: trimesh.creation.box(extents=(1.0, 2.0, 0.5)),
    "open": lambda: trimesh.Trimesh(trimesh.creation.box().vertices, trimesh.creation.box().faces[:9],
                                    process=False),
}
#: Unused vertices of every kind: far, NaN, infinite, beyond float32 and float64's extremes.
_EXTRA = st.sampled_from([1e8, -1e8, 1e30, 1e300, -1e300, np.inf, -np.inf, np.nan, 0.0])


def _with_unused(v: np.ndarray, f: np.ndarray, extras: list, where: list) -> tuple[np.ndarray, np.ndarray]:
    """``(v, f)`` with the rows ``extras`` inserted before vertex indices ``where``; faces renumbered."""
    out_v, out_f = v.copy(), f.copy()
    for row, at in zip(extras, where):
        at = min(at, len(out_v))
        out_v = np.insert(out_v, at, row, axis=0)
        out_f = np.where(out_f >= at, out_f + 1, out_f)
    return out_v, out_f


def _rays(mesh: trimesh.Trimesh, seed: int, n: int = 64) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    o = lo - 0.2 * (hi - lo) + rng.random((n, 3)) * 1.4 * (hi - lo)
    return o, rng.normal(size=(n, 3))


def _answers(mesh: trimesh.Trimesh, o: np.ndarray, d: np.ndarray, points: np.ndarray) -> list:
    ri = RayMeshIntersector(mesh)
    tri, ray, loc = ri.intersects_id(o, d, multiple_hits=True, return_locations=True)
    return [ri.intersects_first(o, d), ri.intersects_any(o, d), tri, ray, loc,
            ri.intersects_id(o, d, multiple_hits=False)[0], ri.contains_points(points)]


@given(
    name=st.sampled_from(sorted(_MESHES)),
    scale=st.sampled_from([1e-3, 1.0, 1e4]),
    offset=st.sampled_from([0.0, 10.0, -1e3]),
    rows=st.lists(st.tuples(_EXTRA, _EXTRA, _EXTRA), min_size=1, max_size=4),
    where=st.lists(st.integers(0, 40), min_size=4, max_size=4),
    seed=st.integers(0, 2**16),
)
def test_unreferenced_vertices_never_change_answers(name, scale, offset, rows, where, seed):
    base = _MESHES[name]()
    v = np.asarray(base.vertices) * scale + offset
    f = np.asarray(base.faces)
    v2, f2 = _with_unused(v, f, [np.array(r) for r in rows], where)
    note(f"extra rows {rows} at {where[:len(rows)]}")
    plain = trimesh.Trimesh(v, f, process=False)
    padded = trimesh.Trimesh(v2, f2, process=False)
    assert len(padded.vertices) == len(v) + len(rows)  # trimesh kept them (process=False)
    o, d = _rays(plain, seed)
    points = o[:16]
    for a, b in zip(_answers(plain, o, d, points), _answers(padded, o, d, points)):
        np.testing.assert_array_equal(a, b)
    # The tracer's own path: the same verdict on the range, the same hits, bit for bit.
    problem = range_problem(v)
    if problem:
        with pytest.raises(ValueError, match="traceable range"):
            wtrace.build_bvh(v2, f2)
        return
    h1 = wtrace.trace(wtrace.build_bvh(v, f), o, d)
    h2 = wtrace.trace(wtrace.build_bvh(v2, f2), o, d)
    np.testing.assert_array_equal(h1.triangle, h2.triangle)
    np.testing.assert_array_equal(h1.t.view(np.uint32), h2.t.view(np.uint32))


def test_used_vertices_are_still_checked():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0]], float)
    f = np.array([[0, 1, 2]])
    wtrace.build_bvh(v, f)  # vertex 3 is unused: fine
    with pytest.raises(ValueError, match="that faces use contain NaN"):
        wtrace.build_bvh(v, [[0, 1, 3]])
    with pytest.raises(ValueError, match="that faces use contain NaN"):
        RayMeshIntersector(trimesh.Trimesh(v, [[0, 1, 3]], process=False)).intersects_first([[0, 0, -1]], [[0, 0, 1]])
    with pytest.raises(ValueError, match="overflow float32"):
        wtrace.build_bvh(np.vstack([v[:3], [[1e39, 0, 0]]]), [[0, 1, 3]])


# --------------------------------------------------------------- traceable range
@pytest.mark.parametrize(
    "scale,offset,ok",
    [(1.0, 0.0, True), (1e11, 0.0, True), (1e13, 0.0, False), (1e30, 0.0, False), (1.0, 1e3, True),
     (1.0, 0.9e4, True), (1.0, 1e5, False), (1e-8, 0.0, True), (1e-8, 1e-3, False)],
)  # fmt: skip
def test_build_bvh_refuses_arrays_beyond_the_traceable_range(scale, offset, ok):
    """Inside the range the tracer finds what Embree finds; outside it build_bvh says so, naming the range."""
    from oracles import embree_closest

    m = trimesh.creation.icosphere(2)
    v = (np.asarray(m.vertices) * scale + offset).astype(np.float32)
    f = np.asarray(m.faces, np.int32)
    rng = np.random.default_rng(0)
    target = offset + scale * rng.uniform(-0.5, 0.5, (64, 3))
    o = (target + scale * np.array([0.0, 0.0, 3.0])).astype(np.float32)
    d = np.tile(np.float32([0, 0, -1]), (64, 1))
    if not ok:
        with pytest.raises(ValueError, match=rf"traceable range.*<= {re.escape(f'{MAX_COORDINATE:g}')}.*{MIN_EXTENT_RATIO:g} x"):
            wtrace.build_bvh(v, f)
        return
    hits = wtrace.trace(wtrace.build_bvh(v, f), o, d)
    ref_ids = embree_closest(v, f, o, d)[1]
    assert hits.hit.sum() > 20 and np.array_equal(hits.hit, ref_ids >= 0)


def test_range_rule_counts_only_used_vertices_and_passes_flat_meshes():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1e20, 0, 0]], np.float32)
    wtrace.build_bvh(v, [[0, 1, 2]])  # the far vertex is unused
    with pytest.raises(ValueError, match="largest \\|coordinate\\| 1e\\+20"):
        wtrace.build_bvh(v, [[0, 1, 3]])
    point = np.full((3, 3), 5e3, np.float32)  # extent 0: one zero-area triangle, never hit anyway
    assert not wtrace.trace(wtrace.build_bvh(point, [[0, 1, 2]]), point[:1] - 1, [[1, 1, 1]]).hit.any()


@pytest.mark.parametrize("distance,warns", [(10.0, False), (5e3, False), (1e5, True), (1e6, True), (1e13, True)])
def test_trace_warns_when_origins_lie_beyond_the_range(distance, warns):
    """Origins far from a unit sphere lose its hits (the brute force finds them); trace says so, naming the range."""
    import warnings

    from oracles import brute_force

    m = trimesh.creation.icosphere(2)
    v, f = np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.int32)
    bvh = wtrace.build_bvh(v, f)
    rng = np.random.default_rng(1)
    u = rng.normal(size=(200, 3))
    o = (u / np.linalg.norm(u, axis=1, keepdims=True) * distance).astype(np.float32)
    d = (rng.uniform(-0.6, 0.6, (200, 3)) - o).astype(np.float32)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hits = wtrace.trace(bvh, o, d)
        all_hits = wtrace.trace_all(bvh, o, d, max_hits=4)
    messages = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    ids = brute_force(v, f, o, d)[1]
    if not warns:
        assert not messages and np.mean(hits.triangle == ids) > 0.95 and all_hits.counts.sum() > 0
        return
    assert len(messages) == 2 and all(f"<= {MAX_COORDINATE:g}" in s and "origins reach" in s for s in messages)
    if distance >= 1e6:  # what the warning is about: answers really are lost (at 1e5 one ray in 200 differs)
        assert np.mean(hits.triangle == ids) < 0.95


# ------------------------------------------------------ rays starting on a face
def _on_box_faces(m: trimesh.Trimesh, n: int, rng: np.random.Generator):
    """Origins exactly on the face planes of box ``m`` (axis, side per ray) and isotropic unit directions."""
    lo, hi = m.bounds
    o = rng.uniform(lo, hi, (n, 3))
    axis, side = rng.integers(0, 3, n), rng.integers(0, 2, n)
    o[np.arange(n), axis] = np.where(side == 1, hi[axis], lo[axis])
    d = rng.normal(size=(n, 3))
    return o, d / np.linalg.norm(d, axis=1, keepdims=True), axis, side


@pytest.mark.parametrize("offset", [0.0, 0.3, 1e4])
def test_origin_exactly_on_a_face_follows_the_documented_rule(offset):
    """The rule (README, trimesh ray engine; Embree's answer): a ray from exactly on a face reports that face at
    t = 0, whatever its direction (it used to depend on rounding: 75 % own face, 12 % next surface, 13 % none)."""
    m = trimesh.creation.box(extents=(1.0, 2.0, 0.5)).apply_translation([offset, -offset, 0.5 * offset])
    o, d, axis, side = _on_box_faces(m, 3000, np.random.default_rng(7))
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    lo, hi = m.bounds
    plane = np.where(side == 1, hi[axis], lo[axis])
    on_face = np.stack([np.all(v[f][:, :, a] == p, axis=1) for a, p in zip(axis, plane)])  # (rays, faces)
    ri = RayMeshIntersector(m)
    first = ri.intersects_first(o, d)
    tri, ray, loc = ri.intersects_id(o, d, multiple_hits=False, return_locations=True)
    rows = np.arange(len(o))
    assert np.all(first >= 0) and np.array_equal(np.sort(ray), rows)
    assert np.all(on_face[rows, first]), f"{np.mean(~on_face[rows, first]):.3f} of the rays lost their own face"
    at = {r: k for k, r in enumerate(ray)}
    np.testing.assert_allclose([loc[at[r], axis[r]] for r in rows], plane, rtol=0, atol=0)
    assert np.array_equal(ri.intersects_any(o, d), first >= 0)
