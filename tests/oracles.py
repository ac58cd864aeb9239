"""Reference ray tracers and comparison helpers for the wtrace tests.

Nothing here uses wtrace's own tracer: ``brute_force`` is a float64
Möller–Trumbore test of every ray against every triangle (numpy), and
``embree_closest`` / ``embree_occluded`` wrap Intel Embree through embreex.

``assert_hits_match`` compares our hits with a reference under the tie rule:
ids must agree, except where our (different) triangle is, in float64, hit at
the same distance as the reference's within a relative tolerance (two
triangles tie: a shared edge or vertex, coplanar overlapping triangles).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SCENE_DIR = REPO / "scenes"  # the bundled scenes in this checkout (a wheel carries them as wtrace/scenes)
SCENE_NAMES = ("bunny", "conference", "sibenik", "office", "sponza")


# --------------------------------------------------------------------- meshes
def load_ply(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float32 and faces (F, 3) int32 of ``scenes/<name>.ply`` in file order."""
    import trimesh

    m = trimesh.load(SCENE_DIR / f"{name}.ply", process=False, validate=False, maintain_order=True)
    return (
        np.ascontiguousarray(np.asarray(m.vertices), np.float32),
        np.ascontiguousarray(np.asarray(m.faces), np.int32),
    )


def scene_with_camera(name: str, width: int, height: int):
    """(vertices, faces, origins, directions) of a bundled scene and its camera's rays.

    No fallback: a loader that fails must fail the test that uses it.
    """
    from wtrace import load_scene

    sc = load_scene(name)
    o, d = sc.camera.rays(width, height)
    return sc.vertices, sc.faces, np.asarray(o, np.float32), np.asarray(d, np.float32)


def triangle_areas(vertices, faces) -> np.ndarray:
    v = np.asarray(vertices, np.float64)
    a, b, c = (v[faces[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def random_rays(vertices, faces, n: int, rng: np.random.Generator):
    """A mix of rays: from inside the bounds in random directions, and from
    outside aimed at random surface points, vertices and edge midpoints."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    used = v[f.reshape(-1)]
    lo, hi = used.min(0), used.max(0)
    ext = np.maximum(hi - lo, 1e-6 * max(float(np.max(hi - lo)), 1.0))
    size = float(np.linalg.norm(ext))
    n1 = n // 2
    n2 = n - n1
    # 1) origins inside (slightly enlarged) bounds, isotropic directions.
    o1 = lo - 0.05 * ext + rng.random((n1, 3)) * 1.1 * ext
    d1 = rng.normal(size=(n1, 3))
    # 2) origins on a sphere around the mesh aimed at surface points.
    tri = rng.integers(0, len(f), n2)
    a, b, c = (v[f[tri, k]] for k in range(3))
    kind = rng.integers(0, 3, n2)
    r1, r2 = rng.random(n2), rng.random(n2)
    s = np.sqrt(r1)
    bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)  # uniform interior point
    bary[kind == 1] = [0.5, 0.5, 0.0]  # edge midpoint
    bary[kind == 2] = [1.0, 0.0, 0.0]  # vertex
    target = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    dirs = rng.normal(size=(n2, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    o2 = 0.5 * (lo + hi) + dirs * size
    d2 = target - o2
    o = np.concatenate([o1, o2]).astype(np.float32)
    d = np.concatenate([d1, d2]).astype(np.float32)
    return o, d


# ---------------------------------------------------------------- brute force
def _mt(o, d, a, e1, e2):
    """Möller–Trumbore for rays (R,3) x triangles (T,3) in float64: t, u, v (R, T), nan where parallel."""
    p = np.cross(d[:, None, :], e2[None, :, :])  # (R, T, 3)
    det = np.einsum("rtk,tk->rt", p, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o[:, None, :] - a[None, :, :]
        u = np.einsum("rtk,rtk->rt", s, p) * inv
        q = np.cross(s, e1[None, :, :])
        v = np.einsum("rk,rtk->rt", d, q) * inv
        t = np.einsum("rtk,tk->rt", q, e2) * inv
    t = np.where(det == 0, np.nan, t)
    return t, u, v


def brute_force(vertices, faces, origins, dirs, tmin=0.0, tmax=np.inf, chunk=None):
    """Closest hit of every ray in float64: (t (R,), id (R,)), inf / -1 on miss.

    Hits count for ``tmin < t <= tmax`` with barycentrics in [0, 1]
    (edges inclusive); zero-area triangles are never hit; ties in ``t`` go
    to the lower triangle id.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    o = np.asarray(origins, np.float64)
    d = np.asarray(dirs, np.float64)
    r = len(o)
    tmin = np.broadcast_to(np.asarray(tmin, np.float64), (r,))
    tmax = np.broadcast_to(np.asarray(tmax, np.float64), (r,))
    keep = np.flatnonzero(triangle_areas(v, f) > 0)
    a, b, c = v[f[keep, 0]], v[f[keep, 1]], v[f[keep, 2]]
    e1, e2 = b - a, c - a
    best_t = np.full(r, np.inf)
    best_id = np.full(r, -1, np.int64)
    if chunk is None:
        chunk = max(1, 2_000_000 // max(len(keep), 1))
    for s in range(0, r, chunk):
        sl = slice(s, s + chunk)
        t, uu, vv = _mt(o[sl], d[sl], a, e1, e2)
        ok = (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (t > tmin[sl, None]) & (t <= tmax[sl, None])
        t = np.where(ok, t, np.inf)
        j = np.argmin(t, axis=1)  # first minimum: lowest id among exact ties
        tt = t[np.arange(len(j)), j]
        best_t[sl] = tt
        best_id[sl] = np.where(np.isfinite(tt), keep[j], -1)
    return best_t, best_id


def brute_force_occluded(vertices, faces, origins, dirs, tmin=0.0, tmax=np.inf) -> np.ndarray:
    """(R,) bool: some triangle is hit with ``tmin < t <= tmax`` (float64)."""
    t, _ = brute_force(vertices, faces, origins, dirs, tmin, tmax)
    return np.isfinite(t)


def ray_triangle_t(vertices, faces, origins, dirs, ids):
    """Float64 intersection of each ray with the plane of its own triangle ``ids[i]``.

    Returns (t, edge): ``t`` is the distance to the triangle's plane (nan if
    parallel or ``id < 0``); ``edge`` the world-space signed distance from
    that plane point to the nearest edge line (>= 0 inside the triangle,
    negative outside).
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    ids = np.asarray(ids, np.int64)
    good = ids >= 0
    idx = np.where(good, ids, 0)
    a, b, c = v[f[idx, 0]], v[f[idx, 1]], v[f[idx, 2]]
    o = np.asarray(origins, np.float64).reshape(-1, 3)
    d = np.asarray(dirs, np.float64).reshape(-1, 3)
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum("ik,ik->i", p, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - a
        u = np.einsum("ik,ik->i", s, p) * inv
        q = np.cross(s, e1)
        w = np.einsum("ik,ik->i", d, q) * inv
        t = np.einsum("ik,ik->i", q, e2) * inv
        dbl_area = np.linalg.norm(np.cross(e1, e2), axis=1)
        # barycentric x altitude = distance to the opposite edge
        alt = np.stack([dbl_area / np.linalg.norm(c - b, axis=1), dbl_area / np.linalg.norm(c - a, axis=1),
                        dbl_area / np.linalg.norm(b - a, axis=1)], 1)
        edge = np.min(np.stack([1 - u - w, u, w], 1) * alt, axis=1)
    ok = good & (det != 0) & np.isfinite(t)
    return np.where(ok, t, np.nan), np.where(ok, edge, -np.inf)


# --------------------------------------------------------------------- embree
def _embree_scene(vertices, faces):
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    s = rtcs.EmbreeScene(robust=True)
    v = np.asarray(vertices, np.float32)
    TriangleMesh(s, np.ascontiguousarray(v[np.asarray(faces)], np.float32))
    return s


class Embree:
    """An Embree scene over one mesh (built once, queried many times)."""

    def __init__(self, vertices, faces):
        self.vertices = np.asarray(vertices, np.float32)
        self.faces = np.asarray(faces)
        self.scene = _embree_scene(self.vertices, self.faces)

    def closest(self, o, d):
        """(t, id, u, v): inf / -1 on a miss (Embree's closest hit, tnear = 0)."""
        o = np.ascontiguousarray(o, np.float32)
        d = np.ascontiguousarray(d, np.float32)
        r = self.scene.run(o, d, output=True)
        ids = np.asarray(r["primID"], np.int64)
        t = np.where(ids >= 0, np.asarray(r["tfar"], np.float64), np.inf)
        return t, ids, np.asarray(r["u"]), np.asarray(r["v"])

    def occluded(self, o, d, tmax) -> np.ndarray:
        """(R,) bool: Embree finds a hit with 0 <= t <= tmax."""
        o = np.ascontiguousarray(o, np.float32)
        d = np.ascontiguousarray(d, np.float32)
        tmax = np.broadcast_to(np.asarray(tmax, np.float64), (len(o),))
        dists = np.ascontiguousarray(np.minimum(tmax, 1e37), np.float32)  # embreex writes into it
        return np.asarray(self.scene.run(o, d, dists=dists.copy(), query="OCCLUDED")) >= 0


def embree_closest(vertices, faces, o, d):
    """(t, id) of Embree's closest hit; inf / -1 on a miss."""
    t, ids, _, _ = Embree(vertices, faces).closest(o, d)
    return t, ids


def embree_occluded(vertices, faces, o, d, tmax) -> np.ndarray:
    """(R,) bool occlusion by Embree within ``tmax``."""
    return Embree(vertices, faces).occluded(o, d, tmax)


# ----------------------------------------------------------------- comparison
def _pos_scale(origins, dirs, t) -> np.ndarray:
    """World-space magnitude a float32 hit point is precise relative to: |o|_inf + t |d|."""
    o = np.asarray(origins, np.float64).reshape(-1, 3)
    tt = np.where(np.isfinite(t), t, 0.0)
    return np.abs(o).max(1) + np.abs(tt) * _norms(dirs)


def _perpendiculars(d):
    d = np.asarray(d, np.float64)
    n = d / _norms(d)[:, None]
    helper = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    return e1, e2


def perturbed_outcomes(vertices, faces, origins, dirs, offsets, tmin=0.0, tmax=np.inf):
    """Float64 closest hits (t, id) of each ray shifted sideways by ``offsets[i]`` in 8 directions: (R, 8) each."""
    o = np.asarray(origins, np.float64).reshape(-1, 3)
    d = np.asarray(dirs, np.float64).reshape(-1, 3)
    e1, e2 = _perpendiculars(d)
    s = np.sqrt(0.5)
    shifts = [e1, -e1, e2, -e2, s * (e1 + e2), s * (e1 - e2), s * (e2 - e1), -s * (e1 + e2)]
    po = np.concatenate([o + np.asarray(offsets)[:, None] * e for e in shifts])
    pd = np.concatenate([d] * 8)
    rt = np.broadcast_to(np.asarray(tmin, np.float64), (len(o),))
    rT = np.broadcast_to(np.asarray(tmax, np.float64), (len(o),))
    t, ids = brute_force(vertices, faces, po, pd, np.tile(rt, 8), np.tile(rT, 8))
    return t.reshape(8, len(o)).T, ids.reshape(8, len(o)).T


def assert_hits_match(
    ours_t,
    ours_id,
    ref_t,
    ref_id,
    vertices,
    faces,
    origins,
    dirs,
    *,
    tmin=0.0,
    tmax=np.inf,
    t_rtol: float = 1e-5,
    tie_rtol: float = 1e-6,
    shift_rtol: float = 2e-6,
    max_ambiguous_frac: float = 0.02,
    what: str = "",
) -> dict:
    """Fail unless our closest hits match a reference's.

    Tolerances are relative to ``scale = |o|_inf + t |d|``, the magnitude of
    the coordinates involved (float32 positions are no more precise).

    * Where ids agree, our hit point ``o + t d`` lies within ``t_rtol *
      scale`` of that triangle (float64 distance).
    * Where ids differ it must be a tie: our triangle, intersected with the
      ray in float64, is hit (within ``tie_rtol * scale`` of its edges) at a
      distance within ``tie_rtol * scale`` of the reference triangle's.
    * Also accepted (counted as ties): our hit point is, in float64, within
      ``t_rtol * scale`` of our triangle and not farther than the
      reference's hit (rounding at an edge or vertex, grazing triangles).
    * Misses agree.  The only exception is an *ambiguous* ray, one grazing a
      silhouette edge or vertex: we hit (as above) where the reference
      misses, or a ray shifted sideways by ``shift_rtol * scale`` gets our
      outcome (miss, or our triangle) in float64.  At most ``max_ambiguous_frac`` of the rays may be
      ambiguous; a ray through a hole in a closed surface never is.

    Returns counts: rays, hits, ties (accepted id differences), ambiguous.
    """
    ours_t = np.asarray(ours_t, np.float64)
    ours_id = np.asarray(ours_id, np.int64)
    ref_t = np.asarray(ref_t, np.float64)
    ref_id = np.asarray(ref_id, np.int64)
    origins = np.asarray(origins).reshape(-1, 3)
    dirs = np.asarray(dirs).reshape(-1, 3)
    n = len(ours_id)
    tmin = np.broadcast_to(np.asarray(tmin, np.float64), (n,))
    tmax = np.broadcast_to(np.asarray(tmax, np.float64), (n,))
    tag = f"{what}: " if what else ""
    miss_o, miss_r = ours_id < 0, ref_id < 0
    assert np.all(np.isinf(ours_t[miss_o])), f"{tag}a miss has finite t"
    assert np.all(np.isfinite(ours_t[~miss_o])), f"{tag}a hit has non-finite t"
    dn = _norms(dirs)
    pos = _pos_scale(origins, dirs, np.where(miss_r, ours_t, ref_t))

    # Same triangle: our hit point lies on it (distance, not t, so that
    # grazing rays, where t is ill-conditioned, are judged fairly).
    same = np.flatnonzero((ours_id == ref_id) & ~miss_o)
    p = origins[same].astype(np.float64) + ours_t[same, None] * dirs[same].astype(np.float64)
    terr = point_triangle_distance(vertices, faces, p, ours_id[same]) / pos[same]
    bad = np.flatnonzero(~(terr <= t_rtol))
    if len(bad):
        i = bad[:5]
        t64, _ = ray_triangle_t(vertices, faces, origins[same[i]], dirs[same[i]], ours_id[same[i]])
        raise AssertionError(
            f"{tag}{len(bad)} rays hit the right triangle at the wrong t; first {same[i].tolist()}: "
            f"ours {ours_t[same[i]].tolist()} float64 {t64.tolist()} ref {ref_t[same[i]].tolist()} "
            f"(distance of the hit point from the triangle / scale {terr[i].tolist()}, tolerance {t_rtol})"
        )

    # Different triangles, both hit: a tie?
    diff = np.flatnonzero((ours_id != ref_id) & ~miss_o & ~miss_r)
    tie = np.zeros(len(diff), bool)
    if len(diff):
        o, d = origins[diff], dirs[diff]
        t_ours, edge = ray_triangle_t(vertices, faces, o, d, ours_id[diff])
        t_ref, _ = ray_triangle_t(vertices, faces, o, d, ref_id[diff])
        sc = pos[diff] / dn[diff]
        tie = (edge >= -tie_rtol * pos[diff]) & (np.abs(t_ours - t_ref) <= tie_rtol * sc)
        tie &= np.abs(ours_t[diff] - t_ours) <= t_rtol * sc  # and our t is our triangle's
    ties = diff[tie]

    # Everything else: our hit is exact up to rounding (A: a tie at an edge
    # or vertex, or a triangle the reference missed by rounding), or the ray
    # is ambiguous (B: a ray shifted by a few ulps gets our outcome).
    rest = np.union1d(diff[~tie], np.flatnonzero(miss_o != miss_r))
    amb = np.zeros(0, np.int64)
    if len(rest):
        oid = ours_id[rest]
        sc = pos[rest] / dn[rest]
        p = origins[rest].astype(np.float64) + np.where(oid >= 0, ours_t[rest], 0.0)[:, None] * dirs[rest]
        dist = point_triangle_distance(vertices, faces, p, oid)
        a = (oid >= 0) & (dist <= t_rtol * pos[rest]) & ~(ours_t[rest] > ref_t[rest] + t_rtol * sc)
        ties = np.union1d(ties, rest[a & (ref_id[rest] >= 0)])
        amb = rest[a & (ref_id[rest] < 0)]  # we hit, the reference missed: grazing
        rest = rest[~a]
    if len(rest):
        o, d, oid = origins[rest], dirs[rest], ours_id[rest]
        shift = shift_rtol * pos[rest]
        sc = pos[rest] / dn[rest]
        t_x, _ = ray_triangle_t(vertices, faces, o, d, oid)
        ok_t = np.abs(ours_t[rest] - t_x) <= t_rtol * sc
        pt, pid = perturbed_outcomes(vertices, faces, o, d, shift, tmin[rest], tmax[rest])
        b = np.zeros(len(rest), bool)
        e1, e2 = _perpendiculars(d)
        r2 = np.sqrt(0.5)
        for k, e in enumerate([e1, -e1, e2, -e2, r2 * (e1 + e2), r2 * (e1 - e2), r2 * (e2 - e1), -r2 * (e1 + e2)]):
            tk, ek = ray_triangle_t(vertices, faces, o + shift[:, None] * e, d, oid)
            hit_k = (pid[:, k] == oid) | ((ek >= -shift) & (np.abs(tk - pt[:, k]) <= tie_rtol * sc))
            b |= np.where(oid < 0, np.isinf(pt[:, k]), hit_k & ok_t)
        nb = rest[~b]
        if len(nb):
            k = nb[:5]
            raise AssertionError(
                f"{tag}{len(nb)} rays disagree with the reference and are not ties or grazing rays; "
                f"first rays {k.tolist()}: ours id {ours_id[k].tolist()} t {ours_t[k].tolist()}, "
                f"ref id {ref_id[k].tolist()} t {ref_t[k].tolist()}; origins {origins[k].tolist()} "
                f"dirs {dirs[k].tolist()}"
            )
        amb = np.union1d(amb, rest)
    n_amb = len(amb)
    assert n_amb <= max(3, max_ambiguous_frac * n), (
        f"{tag}{n_amb} of {n} rays are ambiguous (grazing), more than expected"
    )
    return {"rays": n, "hits": int((~miss_o).sum()), "ties": int(len(ties)), "ambiguous": int(n_amb)}


def point_triangle_distance(vertices, faces, points, ids) -> np.ndarray:
    """Float64 distance from ``points[i]`` to triangle ``ids[i]`` (inf where ``id < 0``)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    ids = np.asarray(ids, np.int64)
    idx = np.where(ids >= 0, ids, 0)
    a, b, c = v[f[idx, 0]], v[f[idx, 1]], v[f[idx, 2]]
    p = np.asarray(points, np.float64).reshape(-1, 3)
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        nu = n / nn[:, None]
        h = np.einsum("ik,ik->i", p - a, nu)
        q = p - h[:, None] * nu  # projection onto the plane
        inside = np.ones(len(p), bool)
        for x, y in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("ik,ik->i", np.cross(y - x, q - x), n) >= 0
        seg = np.full(len(p), np.inf)
        for x, y in ((a, b), (b, c), (c, a)):
            e = y - x
            s = np.clip(np.einsum("ik,ik->i", p - x, e) / np.einsum("ik,ik->i", e, e), 0.0, 1.0)
            seg = np.minimum(seg, np.linalg.norm(p - (x + s[:, None] * e), axis=1))
    dist = np.where(inside & (nn > 0), np.abs(h), seg)
    return np.where(ids >= 0, dist, np.inf)


def _norms(d) -> np.ndarray:
    return np.maximum(np.linalg.norm(np.asarray(d, np.float64).reshape(-1, 3), axis=1), 1e-300)


def brute_force_all(vertices, faces, origins, dirs, margin: float = 1e-4, chunk=None):
    """Every hit of every ray in float64 (t >= 0, nearest first) and which rays are clear-cut.

    Returns ``(hits, clear)``: ``hits[r]`` is the list of triangle ids ray ``r``
    crosses, sorted by (t, id); ``clear[r]`` is True when no triangle's
    decision is within ``margin`` (barycentric) of its edges and no two hits
    lie within ``margin`` (relative) in t, so a float32 tracer must agree exactly.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    o = np.asarray(origins, np.float64)
    d = np.asarray(dirs, np.float64)
    keep = np.flatnonzero(triangle_areas(v, f) > 0)
    a, b, c = v[f[keep, 0]], v[f[keep, 1]], v[f[keep, 2]]
    e1, e2 = b - a, c - a
    if chunk is None:
        chunk = max(1, 2_000_000 // max(len(keep), 1))
    hits, clear = [], np.zeros(len(o), bool)
    for s in range(0, len(o), chunk):
        t, uu, vv = _mt(o[s:s + chunk], d[s:s + chunk], a, e1, e2)
        w = np.minimum(np.minimum(uu, vv), 1 - uu - vv)
        ok = (w >= 0) & (t >= 0)
        near = np.isfinite(t) & (np.abs(w) < margin) & (t > -margin * np.abs(t).max(initial=1))
        for r in range(len(t)):
            j = np.flatnonzero(ok[r])
            order = np.lexsort((keep[j], t[r, j]))
            tr = t[r, j][order]
            hits.append(keep[j][order].tolist())
            gaps = np.diff(tr) > margin * np.maximum(np.abs(tr[1:]), 1e-30) if len(tr) > 1 else np.ones(0, bool)
            clear[s + r] = not near[r].any() and bool(np.all(gaps))
    return hits, clear
