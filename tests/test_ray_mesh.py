"""``wtrace.RayMeshIntersector`` (trimesh's ray-engine contract) and ``wtrace.trace_all`` (multi-hit).

Oracles: hand-computed hit counts on closed meshes, a float64 brute force of
every hit (``oracles.brute_force_all``), analytic inside/outside of spheres,
and trimesh's own Embree engine.  trimesh's own test files run against the
intersector in ``test_trimesh_upstream.py``.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import trimesh
from oracles import brute_force_all, load_ply, random_rays

import wtrace
from wtrace import RayMeshIntersector, trace_all

Z = np.array([0.0, 0.0, 1.0])


def general_rays(vertices: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Rays in general position: origins uniform in the (enlarged) bounds, isotropic directions."""
    lo, hi = vertices.min(0).astype(np.float64), vertices.max(0).astype(np.float64)
    ext = hi - lo
    return lo - 0.1 * ext + rng.random((n, 3)) * 1.2 * ext, rng.normal(size=(n, 3))


def engine(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh.ray = RayMeshIntersector(mesh)
    return mesh


def per_ray(index_ray: np.ndarray, n: int) -> np.ndarray:
    return np.bincount(index_ray, minlength=n)


def seven_eighths_cube() -> trimesh.Trimesh:
    """Watertight 10^3 cube centred at the origin without its (+, +, +) octant, from 2x2x2 cells."""
    full = np.ones((2, 2, 2), bool)
    full[1, 1, 1] = False
    quads = []
    for cell in zip(*np.nonzero(full)):
        for axis in range(3):
            for side in (0, 1):
                nb = list(cell)
                nb[axis] += 1 if side else -1
                if 0 <= nb[axis] < 2 and full[tuple(nb)]:
                    continue
                u, v = (axis + 1) % 3, (axis + 2) % 3  # e_u x e_v = e_axis
                corner = np.array(cell, float)
                corner[axis] += side
                pts = []
                for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = corner.copy()
                    p[u] += du
                    p[v] += dv
                    pts.append(p)
                quads.append(pts if side else pts[::-1])  # counter-clockwise seen from outside
    v = np.array(quads).reshape(-1, 3) * 5.0 - 5.0
    f = np.array([[4 * q, 4 * q + 1, 4 * q + 2] for q in range(len(quads))]
                 + [[4 * q, 4 * q + 2, 4 * q + 3] for q in range(len(quads))])
    m = trimesh.Trimesh(v, f)  # process=True merges the shared corners
    assert m.is_watertight and np.isclose(m.volume, 875.0)
    return m


# ------------------------------------------------------------------ closed meshes, hand-computed counts
def test_rays_through_box_vertices_hit_once():
    m = engine(trimesh.creation.box())
    o = np.zeros_like(m.vertices)
    assert m.ray.intersects_any(o, m.vertices).all()
    loc, ray, tri = m.ray.intersects_location(o, m.vertices)
    assert (per_ray(ray, len(o)) == 1).all()
    np.testing.assert_allclose(loc, m.vertices, atol=1e-12)
    assert np.all(m.ray.intersects_first(o, m.vertices) == tri)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rays_along_box_edges_and_corners_cross_twice(sign):
    """Rays in the planes of the side faces, through edges and corners: two crossings each."""
    m = engine(trimesh.creation.box(extents=[2, 2, 2]))
    xy = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1], [1, -1], [-1, 1]], float)
    o = np.column_stack([xy, np.full(8, 5.0 * sign)])
    d = np.tile(-sign * Z, (8, 1))
    assert m.ray.intersects_any(o, d).all()
    assert (m.ray.intersects_first(o, d) >= 0).all()
    loc, ray, _ = m.ray.intersects_location(o, d)
    assert (per_ray(ray, 8) == 2).all()
    np.testing.assert_allclose(np.sort(loc[:, 2].reshape(8, 2), axis=1), np.tile([-1.0, 1.0], (8, 1)), atol=1e-12)


def test_grid_through_subdivided_box_edges_crosses_twice():
    """A grid whose rays pass through the subdivided faces' vertices and edges: two crossings each."""
    m = engine(trimesh.creation.box(extents=[2, 2, 2]).subdivide().subdivide())
    g = np.linspace(-1.0, 1.0, 9)  # every 4th is a vertex line, the rest cross edges
    o = np.array([[x, y, -3.0] for x in g for y in g])
    _, ray = m.ray.intersects_id(o, np.tile(Z, (len(o), 1)))
    assert (per_ray(ray, len(o)) == 2).all()


@pytest.mark.parametrize("scale", [1e-4, 0.1, 1.0, 10.0, 1e4, 1e8])
def test_origin_on_the_surface_counts_and_exits_once(scale):
    """A ray from exactly on the top face (at a vertex of the subdivision) through the box: 2 hits."""
    m = trimesh.creation.box().subdivide().subdivide()
    m.apply_scale(scale)
    m.ray = RayMeshIntersector(m, scale_to_box=False)
    tri, _, loc = m.ray.intersects_id([[0.0, 0.0, scale / 2]], [-Z], multiple_hits=True, return_locations=True)
    assert len(tri) == 2
    np.testing.assert_allclose(loc[:, 2], [scale / 2, -scale / 2], rtol=1e-12, atol=0)


@pytest.mark.parametrize("sections", [8, 32])
def test_cylinder_axis_rays_cross_twice(sections):
    m = engine(trimesh.creation.cylinder(radius=1.0, height=4.0, sections=sections))
    g = np.linspace(-0.6, 0.6, 17)  # includes the axis, where every cap triangle meets
    o = np.array([[x, y, -5.0] for x in g for y in g])
    _, ray = m.ray.intersects_id(o, np.tile(Z, (len(o), 1)))
    assert (per_ray(ray, len(o)) == 2).all()


def test_ridge_crossed_once_touched_twice():
    """A roof whose ridge is the edge of triangles 0 (-x side) and 2 (+x side).

    Straight down through the ridge: one crossing (one hit).  Horizontally
    along x through the ridge: the ray touches it from above, entering one
    face and leaving the other: both reported, so parity is unchanged.
    """
    v = np.array([[0, -1, 0], [0, 1, 0], [-1, -1, -1], [-1, 1, -1], [1, -1, -1], [1, 1, -1]], float)
    f = np.array([[0, 2, 1], [1, 2, 3], [0, 1, 4], [1, 5, 4]])
    m = engine(trimesh.Trimesh(v, f, process=False))
    assert m.is_winding_consistent
    down, _ = m.ray.intersects_id([[0.0, 0.0, 1.0]], [-Z])
    assert down.tolist() in ([0], [2])
    along, _ = m.ray.intersects_id([[-2.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]])
    assert sorted(along.tolist()) == [0, 2]


def test_coplanar_duplicates():
    """A face repeated with the same vertex indices is one crossing; one with its own vertex copies is two."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], float)
    shared = engine(trimesh.Trimesh(v, [[0, 1, 2], [0, 1, 2]], process=False))
    own = engine(trimesh.Trimesh(np.vstack([v, v]), [[0, 1, 2], [3, 4, 5]], process=False))
    o, d = [[0.0, 0.0, -1.0]], [Z]
    assert shared.ray.intersects_id(o, d)[0].tolist() == [0]
    assert own.ray.intersects_id(o, d)[0].tolist() == [0, 1]
    assert shared.ray.intersects_first(o, d).tolist() == [0] == own.ray.intersects_first(o, d).tolist()


def test_max_hits_keeps_the_nearest():
    """Ten parallel squares: max_hits=3 keeps the three nearest, in order; the default keeps all ten."""
    quads = [trimesh.creation.box(extents=[2, 2, 1e-3]).apply_translation([0, 0, k]) for k in range(10)]
    m = engine(trimesh.util.concatenate(quads))
    o, d = [[0.1, 0.2, -1.0]], [Z]
    tri, _, loc = m.ray.intersects_id(o, d, max_hits=3, return_locations=True)
    assert len(tri) == 3 and np.all(np.diff(loc[:, 2]) > 0) and loc[0, 2] < 0
    assert len(m.ray.intersects_id(o, d)[0]) == 20
    tri1, ray1 = m.ray.intersects_id(o, d, multiple_hits=False)
    assert tri1.tolist() == tri[:1].tolist() and ray1.tolist() == [0]


@pytest.mark.parametrize("max_hits", [0, -1, -7, np.int64(0), np.int32(-2)])
@pytest.mark.parametrize("mesh", ["box", "icosphere"])
def test_max_hits_zero_or_less_reports_none_as_trimesh_embree(max_hits, mesh):
    """trimesh's Embree engine loops ``max_hits`` times: 0 or less gives empty int64 / (0, 3) float64 results."""
    from trimesh.ray.ray_pyembree import RayMeshIntersector as EmbreeEngine

    m = trimesh.creation.box() if mesh == "box" else trimesh.creation.icosphere(subdivisions=2)
    o = np.array([[0.1, 0.2, -5.0], [3.0, 3.0, -5.0], [0.0, 0.0, 0.0]])
    d = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.3, 0.2]])
    ours, theirs = RayMeshIntersector(m), EmbreeEngine(m)
    assert len(ours.intersects_id(o, d, max_hits=1)[0]) > 0  # these rays do hit
    for multiple in (True, False):
        for locations in (False, True):
            got = ours.intersects_id(o, d, multiple_hits=multiple, max_hits=max_hits, return_locations=locations)
            want = theirs.intersects_id(o, d, multiple_hits=multiple, max_hits=max_hits, return_locations=locations)
            assert len(got) == len(want)
            for a, b in zip(got, want):
                assert a.shape == b.shape and a.dtype == b.dtype
    with pytest.raises(ValueError, match="max_hits"):
        ours.intersects_id(o, d, max_hits=1.5)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        ours.intersects_id(np.zeros((2, 2)), np.zeros((2, 2)), max_hits=0)  # bad rays are still refused


# ------------------------------------------------------------------ multi-hit against a float64 brute force
@pytest.mark.parametrize("name", ["bunny", "sibenik"])
def test_trace_all_matches_brute_force(name):
    v, f = load_ply(name)
    rng = np.random.default_rng(11)
    o, d = random_rays(v, f, 300, rng)
    bvh = wtrace.build_bvh(v, f)
    got = trace_all(bvh, o, d, max_hits=None, tmin=-1.4e-45)
    want, clear = brute_force_all(v, f, o, d)
    assert clear.mean() > 0.5  # half the rays aim at vertices and edges on purpose
    starts = np.r_[0, np.cumsum(got.counts)]
    for r in np.flatnonzero(clear):
        assert got.triangle[starts[r]:starts[r + 1]].tolist() == want[r], r
    assert np.all(np.diff(got.t)[np.diff(got.ray) == 0] >= 0)  # nearest first within each ray
    assert not got.truncated.any()


def test_trace_all_max_hits_and_thread_independence(bundled_scene):
    s = bundled_scene("sponza")
    rng = np.random.default_rng(3)
    lo, hi = s.vertices.min(0), s.vertices.max(0)
    o = rng.uniform(lo, hi, (4000, 3))
    d = rng.normal(size=(4000, 3))
    bvh = wtrace.build_bvh(s.vertices, s.faces)
    full = trace_all(bvh, o, d, max_hits=None)
    two = trace_all(bvh, o, d, max_hits=None, threads=2)
    for k in ("ray", "triangle", "t", "counts"):
        np.testing.assert_array_equal(getattr(full, k), getattr(two, k))
    assert full.counts.max() > 16  # the second pass (rays that filled the first buffer) was exercised
    cut = trace_all(bvh, o, d, max_hits=5)
    assert np.array_equal(cut.counts, np.minimum(full.counts, 5))
    assert np.array_equal(cut.truncated, full.counts > 5)
    starts = np.r_[0, np.cumsum(full.counts)]
    keep = np.concatenate([np.arange(a, a + min(c, 5)) for a, c in zip(starts[:-1], full.counts)])
    np.testing.assert_array_equal(cut.triangle, full.triangle[keep])
    first = wtrace.trace(bvh, o, d)
    hit = full.counts > 0
    np.testing.assert_array_equal(full.triangle[starts[:-1][hit]], first.triangle[hit])
    assert np.array_equal(hit, first.hit)


def test_trace_all_rejects_bad_arguments():
    bvh = wtrace.build_bvh(np.eye(3), [[0, 1, 2]])
    o = np.zeros((1, 3))
    for bad in (0, -1, 2.5, True, "3"):
        with pytest.raises(ValueError, match="max_hits"):
            trace_all(bvh, o, o + Z, max_hits=bad)
    with pytest.raises(TypeError, match="bvh"):
        trace_all("tree", o, o + Z)


# ------------------------------------------------------------------ agreement with trimesh's Embree engine
@pytest.mark.parametrize("name", ["bunny", "conference", "sponza"])
def test_agrees_with_trimesh_embree_engine(name):
    from trimesh.ray.ray_pyembree import RayMeshIntersector as EmbreeEngine

    v, f = load_ply(name)
    mesh = trimesh.Trimesh(v.astype(np.float64), f, process=False)
    o, d = general_rays(v, 3000, np.random.default_rng(5))
    ours, theirs = RayMeshIntersector(mesh), EmbreeEngine(mesh)
    first, want = ours.intersects_first(o, d), theirs.intersects_first(o, d)
    assert np.mean(first == want) > 0.995
    assert np.array_equal(ours.intersects_any(o, d), first >= 0)
    assert np.mean((first >= 0) == (want >= 0)) > 0.999
    # All hits: the same count on nearly every ray.  Where they differ, the float64 brute force
    # sides with us: Embree's engine re-casts from just past each hit and steps over coplanar or
    # nearly touching layers (conference, sponza), which one multi-hit traversal does not.
    n = len(o)
    _, ray = ours.intersects_id(o, d, multiple_hits=True)
    _, ray_e = theirs.intersects_id(o, d, multiple_hits=True)
    ours_n, theirs_n = per_ray(ray, n), per_ray(ray_e, n)
    assert np.mean(ours_n == theirs_n) > 0.95
    differ = np.flatnonzero(ours_n != theirs_n)[:40]
    if len(differ):
        unit = d[differ] / np.linalg.norm(d[differ], axis=1, keepdims=True)
        want = np.array([len(h) for h in brute_force_all(v, f, o[differ], unit)[0]])
        assert np.mean(ours_n[differ] == want) >= 0.95
        assert np.mean(theirs_n[differ] == want) < 0.5


# ------------------------------------------------------------------ contains_points
def test_contains_sphere_against_analytic_answer():
    m = engine(trimesh.creation.icosphere(subdivisions=4))
    inscribed = np.linalg.norm(m.triangles_center, axis=1).min()
    p = np.random.default_rng(0).uniform(-1.2, 1.2, (5000, 3))
    r = np.linalg.norm(p, axis=1)
    got = m.ray.contains_points(p)
    assert got[r < inscribed * 0.999].all()
    assert not got[r > 1.001].any()
    assert np.array_equal(m.contains(p), got)  # trimesh's own contains goes through the engine


def test_contains_seven_eighths_cube_on_edges():
    m = engine(seven_eighths_cube())
    pts = [[4.5, 0, -23], [4.5, 0, -2], [0, -1e-6, 0], [0, 0, -1], [2.5, 2.5, 2.5], [-2.5, 2.5, 2.5]]
    assert m.ray.contains_points(pts).tolist() == [False, True, True, True, False, True]


def test_contains_probe_through_a_vertex_and_an_edge():
    """Points whose first probe passes exactly through a box corner / along an edge midpoint still answer right."""
    from wtrace.engines.ray_mesh import _PROBES

    m = engine(trimesh.creation.box())
    probe = _PROBES[0] / np.linalg.norm(_PROBES[0])
    targets = np.array([[0.5, 0.5, 0.5], [0.5, 0.0, 0.5], [-0.5, -0.5, -0.5]])
    inside = targets[:2] - 0.2 * probe
    outside = targets[2:] - 0.2 * probe  # behind the (-,-,-) corner, outside the box
    assert m.ray.contains_points(np.vstack([inside, outside])).tolist() == [True, True, False]


def test_contains_is_repeatable_and_handles_non_watertight_meshes():
    """An open box (no top face): a point is outside exactly when its first probe leaves through the opening.

    Both probe rays then disagree (0 hits up, 1 down) and one escapes: outside.
    Otherwise both cross one wall: inside.  The answer never changes between calls.
    """
    from wtrace.engines.ray_mesh import _PROBES

    cup = trimesh.creation.box()
    cup.update_faces(np.abs(cup.face_normals[:, 2] - 1.0) > 1e-9)  # drop the top face
    cup.remove_unreferenced_vertices()
    assert not cup.is_watertight
    engine(cup)
    p = np.random.default_rng(1).uniform(-0.45, 0.45, (500, 3))
    probe = _PROBES[0] / np.linalg.norm(_PROBES[0])
    exit_axis = np.argmin((0.5 - p) / probe, axis=1)  # the probe's components are all positive
    got = cup.ray.contains_points(p)
    assert np.array_equal(got, exit_axis != 2)
    assert 0 < got.mean() < 1
    assert all(np.array_equal(cup.ray.contains_points(p), got) for _ in range(3))


# ------------------------------------------------------------------ trimesh conventions and bad input
def test_returns_numpy_arrays_of_trimesh_dtypes_for_lists_and_empty_input():
    m = engine(trimesh.creation.icosphere())
    tri, ray, loc = m.ray.intersects_id([[0, 0, -5]], [[0, 0, 1]], return_locations=True)
    assert tri.dtype == np.int64 and ray.dtype == np.int64 and loc.dtype == np.float64 and loc.shape == (2, 3)
    for fn in (m.ray.intersects_id, m.ray.intersects_location):
        out = fn(np.zeros((0, 3)), np.zeros((0, 3)))
        assert all(isinstance(a, np.ndarray) and len(a) == 0 for a in out)
    assert m.ray.intersects_location([], [])[0].shape == (0, 3)
    assert m.ray.intersects_first([], []).shape == (0,)
    assert m.ray.contains_points(np.zeros((0, 3))).shape == (0,)
    with pytest.raises(ValueError, match="don't match"):
        m.ray.intersects_id(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"\(n,3\)"):
        m.ray.contains_points([[1, 2]])


def test_unnormalised_float32_int_directions_and_bad_rays():
    m = engine(trimesh.creation.box())
    o = np.array([[0, 0, -5], [0, 0, -5], [0, 0, -5], [np.nan, 0, -5], [0, 0, -5]], np.float32)
    d = np.array([[0, 0, 1], [0, 0, 7], [0, 0, 1e300], [0, 0, 1], [0, 0, 0]])
    first = m.ray.intersects_first(o, d)
    assert np.array_equal(m.ray.intersects_first(o[:2], d[:2].astype(np.int64)), first[:2])
    assert (first[:3] >= 0).all() and first[3] == -1 and first[4] == -1
    loc, ray, _ = m.ray.intersects_location(o, d, multiple_hits=False)
    assert ray.tolist() == [0, 1, 2]
    np.testing.assert_allclose(loc[:, 2], -0.5, atol=1e-12)


def test_huge_and_tiny_coordinates():
    """A 1 mm box 10 km from the origin, and a 100 km box at 1e8: both crossed exactly twice, points exact."""
    for extent, offset in ((1e-3, 1e4), (1e5, 1e8), (1e-6, 0.0)):
        m = trimesh.creation.box(extents=[extent] * 3).apply_translation([offset, -offset, offset])
        engine(m)
        o = np.array([[offset + 0.1 * extent, -offset, offset + 10 * extent]])
        tri, ray, loc = m.ray.intersects_id(o, [-Z], return_locations=True)
        assert len(tri) == 2
        np.testing.assert_allclose(loc[:, 2], [offset + extent / 2, offset - extent / 2], rtol=0, atol=1e-9 * extent)
        assert m.ray.contains_points([[offset, -offset, offset]]).tolist() == [True]


def test_tree_follows_the_mesh_and_copies():
    m = engine(trimesh.creation.box())
    o, d = [[0.0, 0.0, -5.0]], [Z]
    assert m.ray.intersects_any(o, d).tolist() == [True]
    m.apply_translation([10.0, 0.0, 0.0])  # trimesh's cache key changes: the tree is rebuilt
    assert m.ray.intersects_any(o, d).tolist() == [False]
    assert m.ray.intersects_any([[10.0, 0.0, -5.0]], d).tolist() == [True]
    for other in (copy.copy(m.ray), copy.deepcopy(m.ray), pickle.loads(pickle.dumps(m.ray))):
        assert other.intersects_any([[10.0, 0.0, -5.0]], d).tolist() == [True]


def test_empty_and_degenerate_meshes_miss():
    empty = engine(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)))
    flat = engine(trimesh.Trimesh([[0, 0, 0], [1, 1, 1], [2, 2, 2]], [[0, 1, 2]], process=False))
    for m in (empty, flat):
        assert m.ray.intersects_first([[0.5, 0.5, -1]], [Z]).tolist() == [-1]
        assert m.ray.intersects_id([[0.5, 0.5, -1]], [Z])[0].shape == (0,)
        assert m.ray.contains_points([[0.5, 0.5, 0.5]]).tolist() == [False]
    with pytest.raises(TypeError, match="Trimesh"):
        RayMeshIntersector(np.zeros((3, 3))).intersects_any([[0, 0, 0]], [Z])


def test_threads_do_not_change_answers(bundled_scene):
    s = bundled_scene("conference")
    mesh = trimesh.Trimesh(np.asarray(s.vertices, np.float64), s.faces, process=False)
    o, d = general_rays(s.vertices, 5000, np.random.default_rng(8))
    one, two = RayMeshIntersector(mesh), RayMeshIntersector(mesh, threads=2)
    for q in ("intersects_first", "intersects_any"):
        np.testing.assert_array_equal(getattr(one, q)(o, d), getattr(two, q)(o, d))
    for multiple in (True, False):
        for a, b in zip(one.intersects_id(o, d, multiple, return_locations=True),
                        two.intersects_id(o, d, multiple, return_locations=True)):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(one.contains_points(o), two.contains_points(o))
    with pytest.raises(ValueError, match="threads"):
        RayMeshIntersector(mesh, threads=0)
