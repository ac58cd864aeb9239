"""Ties on shared edges and vertices, and rays that start on a surface: every kernel, every switch set.

The meshes are exact grids (integer vertices times a power of two, so every
coordinate and every plane is float32-exact), the cameras symmetric and axis
aligned with odd image sizes, so the central row and column of rays have an
exactly zero direction component and run along grid lines: their hits lie on
shared edges and vertices, where two to six triangles tie.  Every kernel
(``trace`` binary and 4-wide, ``trace_camera`` packets, ``coherence_map``
strands seeded or not, ``render``, the trimesh engine) must give the very
hit (id and t, bit for bit) of ``trace(..., "none")``, and that hit must be
the float64 brute force's within rounding, won by the (t, id) rule among the
tied triangles (the same winner in a tree of the tied triangles alone).

On-surface: a ray from a point exactly on a face (axis-aligned or not)
reports that face at t = 0 in every kernel; a ray starting just off the
surface is traced as before (against the float64 brute force).
"""

from __future__ import annotations

import numpy as np
import oracles as O
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import wtrace
from wtrace import Camera, build_bvh, trace
from wtrace.scene import Light, Material, Scene
from wtrace.tracing.packets import trace_camera, trace_shadows
from wtrace.tracing.shadows import trace_shadow_strands

TRACE_SETS = ("none", "pet", "wide", "pet,wide")
STRAND_SETS = ("none", "pet", "seed", "pet,seed")
RENDER_SETS = ("none", "pet,seed", "thesis", "all", "every")
SHADOW_SETS = ("none", "pet", "occ", "set", "pet,occ,set")


# --------------------------------------------------------------------------- #
# Exact-grid meshes
# --------------------------------------------------------------------------- #
def _quads(n: int, flips: int, plane) -> tuple[list, list]:
    """A (2n x 2n) grid of unit quads over [-n, n]^2 mapped by ``plane(i, j)``, each split along a diagonal
    chosen by the bits of ``flips``."""
    idx = {}
    verts: list = []
    faces: list = []

    def vid(i, j):
        if (i, j) not in idx:
            idx[(i, j)] = len(verts)
            verts.append(plane(i, j))
        return idx[(i, j)]

    k = 0
    for i in range(-n, n):
        for j in range(-n, n):
            a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            if (flips >> (k % 31)) & 1:
                faces += [[a, b, c], [a, c, d]]
            else:
                faces += [[a, b, d], [b, c, d]]
            k += 1
    return verts, faces


def grid_mesh(kind: str, n: int, flips: int, scale_exp: int):
    """``flat`` (z = 0), ``tilted`` (z = x + y) or ``box`` (the closed cube [-n, n]^3), vertices integer x 2^scale_exp."""
    if kind == "flat":
        verts, faces = _quads(n, flips, lambda i, j: (i, j, 0))
    elif kind == "tilted":
        verts, faces = _quads(n, flips, lambda i, j: (i, j, i + j))
    else:
        verts, faces = [], []
        for axis in range(3):
            for side in (-n, n):
                def plane(i, j, axis=axis, side=side):
                    p = [0, 0, 0]
                    p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3] = side, i, j
                    return tuple(p)

                v, f = _quads(n, flips, plane)
                faces += [[x + len(verts) for x in tri] for tri in f]
                verts += v
        # Weld the cube's edges and corners: one vertex per position, so neighbours share indices.
        uniq, inv = np.unique(np.asarray(verts), axis=0, return_inverse=True)
        verts, faces = uniq.tolist(), inv.reshape(-1)[np.asarray(faces)].tolist()
    v = (np.asarray(verts, np.float64) * 2.0**scale_exp).astype(np.float32)
    return v, np.asarray(faces, np.int32)


def scene_of(v, f, camera: Camera, kind: str = "diffuse") -> Scene:
    light = Light(np.float32(camera.eye) + np.float32([0.25, 0.5, 0.75]), np.ones(3, np.float32))
    return Scene(name="grid", vertices=v, faces=f, camera=camera, lights=[light],
                 materials=[Material(name="m", kind=kind, color=np.full(3, 0.7, np.float32))],
                 material_ids=np.zeros(len(f), np.int32), mesh_triangles=len(f))


@st.composite
def grid_views(draw):
    """(vertices, faces, camera, width, height): an exact grid seen by a symmetric camera at odd sizes."""
    kind = draw(st.sampled_from(("flat", "tilted", "box")))
    n = draw(st.integers(1, 3))
    flips = draw(st.integers(0, 2**31 - 1))
    s = draw(st.integers(-2, 3))
    v, f = grid_mesh(kind, n, flips, s)
    u = 2.0**s
    # Eye over a grid line or a quad's centre, looking straight down or tilted along x by whole cells.
    ex = draw(st.sampled_from((0.0, 0.5, 1.0))) * u
    ey = draw(st.sampled_from((0.0, 0.5, -1.0))) * u
    tx = draw(st.sampled_from((0, 0, 1, -2))) * u
    if kind == "box":  # inside the cube, looking at its floor
        eye, target = (ex, ey, 0.0), (ex + tx, ey, -n * u)
    else:
        h = draw(st.integers(2, 5)) * n * u
        eye, target = (ex, ey, h + (n * 2 * u if kind == "tilted" else 0.0)), (ex + tx, ey, 0.0)
    fov = draw(st.sampled_from((40.0, 70.0, 100.0)))
    cam = Camera(eye=eye, target=target, up=(0.0, 1.0, 0.0), fov=fov)
    w = 2 * draw(st.integers(1, 7)) + 1
    h = 2 * draw(st.integers(1, 7)) + 1
    return v, f, cam, w, h


# --------------------------------------------------------------------------- #
# The float64 oracle with the (t, id) rule
# --------------------------------------------------------------------------- #
BARY_TOL = 1e-7
T_RTOL = 1e-5


def tied_candidates(v, f, o, d):
    """Per ray, the float64 triangles hit at the nearest t within rounding (edges inclusive): a list of id arrays,
    and the nearest float64 t (inf where none is hit clearly enough)."""
    a = v[f[:, 0]].astype(np.float64)
    e1 = v[f[:, 1]].astype(np.float64) - a
    e2 = v[f[:, 2]].astype(np.float64) - a
    with np.errstate(invalid="ignore"):  # nan where a ray is parallel to a triangle: not a hit
        t, uu, vv = O._mt(o.astype(np.float64), d.astype(np.float64), a, e1, e2)
        t = np.where(np.isnan(t), np.inf, t)
    ok = (uu >= -BARY_TOL) & (vv >= -BARY_TOL) & (uu + vv <= 1 + BARY_TOL) & (t >= 0)
    t = np.where(ok, t, np.inf)
    best = t.min(axis=1)
    slack = T_RTOL * O._pos_scale(o, d, best) / O._norms(d)
    cands = [np.flatnonzero(t[i] <= best[i] + slack[i]) if np.isfinite(best[i]) else np.zeros(0, np.int64)
             for i in range(len(o))]
    # A ray that only grazes a triangle's outline (within BARY_TOL, not on it) may be hit or missed.
    clear = (uu > BARY_TOL) & (vv > BARY_TOL) & (uu + vv < 1 - BARY_TOL) & (t >= 0)
    return cands, best, clear.any(axis=1)


def assert_hits_are_the_oracles(v, f, o, d, h, what):
    cands, best, clear = tied_candidates(v, f, o, d)
    checked = 0
    for i in range(len(o)):
        if h.triangle[i] < 0:
            assert not clear[i], f"{what}: ray {i} misses, float64 hits {cands[i]} at {best[i]}"
            continue
        assert h.triangle[i] in cands[i], f"{what}: ray {i} hits {h.triangle[i]}, float64's nearest: {cands[i]}"
        slack = T_RTOL * O._pos_scale(o[i:i + 1], d[i:i + 1], best[i:i + 1])[0] / O._norms(d[i:i + 1])[0]
        assert abs(float(h.t[i]) - best[i]) <= slack, f"{what}: ray {i} t {h.t[i]} vs float64 {best[i]}"
        if len(cands[i]) > 1 and checked < 12:
            # The winner of the tie is the (t, id) minimum among the tied triangles, whatever else the tree holds.
            checked += 1
            sub = np.sort(cands[i])
            alone = trace(build_bvh(v, f[sub]), o[i:i + 1], d[i:i + 1], optimizations="none")
            assert sub[alone.triangle[0]] == h.triangle[i] and alone.t[0] == h.t[i], (what, i, sub, alone.t, h.t[i])


def assert_same(h_tri, h_t, ref, what):
    np.testing.assert_array_equal(np.asarray(h_tri).reshape(-1), ref.triangle, err_msg=f"{what}: ids")
    np.testing.assert_array_equal(np.asarray(h_t, np.float32).reshape(-1).view(np.uint32),
                                  ref.t.view(np.uint32), err_msg=f"{what}: t")


# --------------------------------------------------------------------------- #
# Every kernel, every switch set, on rays through edges and vertices
# --------------------------------------------------------------------------- #
@settings(max_examples=12)
@given(view=grid_views())
def test_every_kernel_and_switch_set_breaks_ties_alike(view):
    v, f, cam, w, h = view
    scene = scene_of(v, f, cam)
    bvh = build_bvh(v, f)
    o, d = cam.rays(w, h)
    ref = trace(bvh, o, d, optimizations="none")
    assert_hits_are_the_oracles(v, f, o, d, ref, "trace none")
    for opts in TRACE_SETS[1:]:
        r = trace(bvh, o, d, optimizations=opts)
        assert_same(r.triangle, r.t, ref, f"trace {opts}")
        np.testing.assert_array_equal(r.u.view(np.uint32)[ref.hit], ref.u.view(np.uint32)[ref.hit])
    for tile in (4, 8):
        p = trace_camera(bvh, cam, w, h, tile=tile)
        assert_same(p.triangle, p.t, ref, f"trace_camera tile {tile}")
    for order in ("scanline", "hilbert"):
        for opts in STRAND_SETS:
            c = wtrace.coherence_map(scene, w, h, order, optimizations=opts)
            assert_same(c.triangle, c.t, ref, f"coherence_map {order} {opts}")
    for opts in RENDER_SETS:
        img = wtrace.render(scene, w, h, optimizations=opts, max_depth=0)
        assert_same(img.triangle, img.t, ref, f"render {opts}")


@settings(max_examples=8)
@given(view=grid_views())
def test_engine_breaks_ties_as_trace(view):
    trimesh = pytest.importorskip("trimesh")
    v, f, cam, w, h = view
    o, d = cam.rays(w, h)
    ref = trace(build_bvh(v, f), o, d)
    mesh = trimesh.Trimesh(v.astype(np.float64), f, process=False)
    ids = wtrace.RayMeshIntersector(mesh).intersects_first(o.astype(np.float64), d.astype(np.float64))
    # The grid is centred on 0, so the engine's local frame is a power-of-two scaling: the same rounding.
    np.testing.assert_array_equal(ids, ref.triangle)


@settings(max_examples=6)
@given(n=st.integers(1, 2), flips=st.integers(0, 2**31 - 1), size=st.integers(2, 5))
def test_secondary_and_wavefront_rays_break_ties_alike(n, flips, size):
    """Mirror walls inside the cube: reflected rays from the symmetric camera hit edges and corners; every switch
    set (the wavefront pass with ``sort`` included) draws the same image."""
    v, f = grid_mesh("box", n, flips, 0)
    cam = Camera(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, -float(n)), up=(0.0, 1.0, 0.0), fov=100.0)
    scene = scene_of(v, f, cam, kind="mirror")
    w = h = 2 * size + 1
    ref = wtrace.render(scene, w, h, optimizations="none", max_depth=2)
    for opts in ("pet,seed", "thesis", "all", "every"):
        img = wtrace.render(scene, w, h, optimizations=opts, max_depth=2)
        np.testing.assert_array_equal(img.image.view(np.uint32), ref.image.view(np.uint32), err_msg=opts)
        np.testing.assert_array_equal(img.triangle, ref.triangle, err_msg=opts)


def test_sibenik_centre_column_seed_changes_nothing():
    """Issue 30's repro, smaller: sibenik's centre column lies in the plane z = 0 of many box faces."""
    scene = wtrace.load_scene("sibenik")
    a = wtrace.coherence_map(scene, 3, 513, optimizations="pet")
    b = wtrace.coherence_map(scene, 3, 513, optimizations="pet,seed")
    np.testing.assert_array_equal(a.triangle, b.triangle)
    np.testing.assert_array_equal(a.t.view(np.uint32), b.t.view(np.uint32))
    assert a.count == b.count


# --------------------------------------------------------------------------- #
# Rays that start on a surface
# --------------------------------------------------------------------------- #
def octahedron(scale_exp: int):
    """|x| + |y| + |z| = 2^scale_exp: eight faces, none perpendicular to an axis."""
    u = 2.0**scale_exp
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64) * u
    f = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    return v.astype(np.float32), np.asarray(f, np.int32)


@st.composite
def surface_points(draw):
    """(vertices, faces, points, face of each point, directions): float32-exact points inside faces."""
    kind = draw(st.sampled_from(("box", "octahedron")))
    s = draw(st.integers(-3, 4))
    if kind == "box":
        v, f = grid_mesh("box", 1, draw(st.integers(0, 2**31 - 1)), s)
    else:
        v, f = octahedron(s)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    m = 24
    tri = rng.integers(0, len(f), m)
    # Dyadic barycentrics (k / 16, strictly inside): the point is exactly on the face in float32.
    k = rng.integers(1, 14, (m, 2))
    k[:, 1] = np.minimum(k[:, 1], 15 - k[:, 0])
    w = np.column_stack([16 - k.sum(1), k]) / 16.0
    p = np.einsum("mk,mkj->mj", w, v[f[tri]].astype(np.float64))
    assert np.array_equal(p.astype(np.float32).astype(np.float64), p)
    d = rng.normal(size=(m, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return v, f, p.astype(np.float32), tri, d.astype(np.float32)


@settings(max_examples=15)
@given(case=surface_points())
def test_rays_from_a_face_hit_it_at_t_zero_in_every_kernel(case):
    trimesh = pytest.importorskip("trimesh")
    v, f, p, tri, d = case
    assert np.all(O.point_triangle_distance(v, f, p, tri) <= 1e-12 * np.abs(v).max())  # float64: on the face
    bvh = build_bvh(v, f)
    for opts in TRACE_SETS:
        h = trace(bvh, p, d, optimizations=opts)
        np.testing.assert_array_equal(h.triangle, tri, err_msg=opts)
        np.testing.assert_array_equal(h.t, 0.0, err_msg=opts)
        assert trace(bvh, p, d, any_hit=True, optimizations=opts).hit.all(), opts
    # Shadow strands and packets: every ray from a face toward a light is blocked by that face at t = 0.
    tmax = np.full(len(p), 10.0, np.float32)
    for opts in SHADOW_SETS:
        s = trace_shadow_strands(bvh, p, d, tmax, optimizations=opts)
        assert s.blocked.all(), opts
    light = np.float32([3.0, 5.0, 11.0]) * np.abs(v).max()  # in no face's plane (an edge-on ray never hits)
    assert trace_shadows(bvh, p, light, len(p), 1, tile=4).blocked.all()
    # Packets and strands: a camera whose eye lies on a face sees that face at t = 0 in every pixel.
    eye = p[0]
    cam = Camera(eye=tuple(eye), target=tuple(eye + d[0]), up=(0.3, 0.5, 0.7), fov=60.0)
    pk = trace_camera(bvh, cam, 5, 3, tile=4)
    np.testing.assert_array_equal(pk.triangle, tri[0])
    np.testing.assert_array_equal(pk.t, 0.0)
    c = wtrace.coherence_map(scene_of(v, f, cam), 5, 3, optimizations="pet,seed")
    np.testing.assert_array_equal(c.triangle, tri[0])
    np.testing.assert_array_equal(c.t, 0.0)
    # The engine (its local frame is a power-of-two scaling of these centred meshes).
    mesh = trimesh.Trimesh(v.astype(np.float64), f, process=False)
    np.testing.assert_array_equal(wtrace.RayMeshIntersector(mesh).intersects_first(p, d), tri)


@settings(max_examples=15)
@given(case=surface_points(), off=st.sampled_from((1e-3, -1e-3, 1e-2)))
def test_rays_from_just_off_a_face_are_traced_as_before(case, off):
    """Start a hair off the face (along its normal): the float64 brute force decides, nothing is clamped to 0."""
    v, f, p, tri, d = case
    a, b, c = (v[f[tri, k]].astype(np.float64) for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    o = (p + off * np.abs(v).max() * n).astype(np.float32)
    ref_t, ref_id = O.brute_force(v, f, o, d)
    bvh = build_bvh(v, f)
    for opts in TRACE_SETS:
        h = trace(bvh, o, d, optimizations=opts)
        assert np.all(h.t[h.hit] > 0), opts
        O.assert_hits_match(h.t, h.triangle, ref_t, ref_id, v, f, o, d, t_rtol=1e-5, max_ambiguous_frac=0.05,
                            what=f"just off, {opts}")


def test_contains_points_on_the_surface_is_outside():
    """The stated rule: a point exactly on the surface of a closed mesh is not contained."""
    trimesh = pytest.importorskip("trimesh")
    for kind in ("box", "octahedron"):
        v, f = grid_mesh("box", 1, 12345, 0) if kind == "box" else octahedron(0)
        mesh = trimesh.Trimesh(v.astype(np.float64), f, process=False)
        rng = np.random.default_rng(1)
        tri = rng.integers(0, len(f), 40)
        w = rng.integers(1, 6, (40, 3)).astype(np.float64)
        w /= w.sum(1)[:, None]
        p = np.einsum("mk,mkj->mj", w, v[f[tri]].astype(np.float64))
        p = p.astype(np.float32).astype(np.float64)
        on = O.point_triangle_distance(v, f, p, tri) <= 1e-12
        got = wtrace.RayMeshIntersector(mesh).contains_points(p[on])
        assert not got.any(), kind
        # Just inside and just outside keep their answers.
        centre = np.zeros(3)
        inside = centre + (p[on] - centre) * 0.99
        outside = centre + (p[on] - centre) * 1.01
        assert wtrace.RayMeshIntersector(mesh).contains_points(inside).all(), kind
        assert not wtrace.RayMeshIntersector(mesh).contains_points(outside).any(), kind
