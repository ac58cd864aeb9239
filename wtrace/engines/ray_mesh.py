"""``RayMeshIntersector``: wtrace as a trimesh ray engine (``mesh.ray = wtrace.RayMeshIntersector(mesh)``).

Same names, arguments, defaults and return conventions as trimesh's
``trimesh.ray.ray_pyembree.RayMeshIntersector``.  What differs, on purpose:

* Multiple hits come from one multi-hit traversal per ray (``wtrace.trace_all``),
  not from casting again just past each hit, so no ray loops on one face or
  steps over a thin wall at large coordinates.
* A ray through a shared edge or vertex reports **one hit per surface
  crossing** (the first of the triangles meeting there in (t, id) order); a ray
  that only touches a ridge reports both faces (it enters and leaves).
* Hits at ``t >= 0`` count.  A ray starting exactly on a face reports that
  face at ``t = 0``, whatever its direction (Embree's answer: the kernels'
  triangle test reports a t within its rounding bound of 0 as 0); a ray
  lying in the face's plane never hits it.  Start a ray a little in front
  of the surface to skip the face it starts on.
* Only vertices that faces use take part (frame, checks): unused NaN or
  far-away vertices change no answer.
* The mesh is traced in a local frame (centred on its bounding box, scaled by a
  power of two to unit size), so coordinates far from the origin keep float32's
  full precision.  ``scale_to_box`` is accepted for compatibility; the frame is
  always used, because it only ever helps.
* Results are grouped by ray, nearest first (trimesh's embree engine groups
  them by hit depth); ids are int64, locations float64.

The tree is built on first use and rebuilt when the mesh's geometry changes
(trimesh's own cache key, ``mesh.__hash__()``).
"""

from __future__ import annotations

import numpy as np

from ..accel.bvh import build_bvh, referenced
from ..tracing.multihit import AllHits, trace_all
from ..base.cluster import is_dask_array
from ..base.parallel import map_slices, resolve_threads
from ..tracing.closest import trace

#: The negative float32 closest to zero (minus the smallest denormal): hits at t >= 0 count
#: (the kernels count t = 0 with tmin = 0 too; the multi-hit walk's merging is kept as it was).
_TMIN_BELOW_ZERO = float(-np.float32(1.4e-45))

#: Fixed probe directions of ``contains_points`` (trimesh's first one, then two others), for repeatable answers.
_PROBES = np.array([
    [0.4395064455, 0.617598629942, 0.652231566745],
    [-0.7745966692, 0.3872983346, 0.5],
    [0.2672612419, -0.5345224838, 0.8017837257],
])


#: Rays below which the directions are normalised on one thread.
_PARALLEL_ROWS = 65536


def _unit(d: np.ndarray) -> np.ndarray:
    """Unit directions; zero and non-finite ones become 0 (they miss).

    Row maxima and norms come from the columns (the same numbers as numpy's reductions over the
    length-3 axis, at half the cost).
    """
    a = np.abs(d)
    big = np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])[:, None]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        d = np.where(big > 0, d / big, 0.0)  # first to [-1, 1]: 1e300 components must not overflow the norm
        sq = d * d
        norm = np.sqrt(sq[:, 0] + sq[:, 1] + sq[:, 2])[:, None]
        return np.where(norm > 0, d / norm, 0.0)


class RayMeshIntersector:
    """Ray queries on a trimesh ``Trimesh`` with wtrace's BVH and watertight kernels.

    Parameters
    ----------
    geometry : trimesh.Trimesh
        The mesh; its current vertices and faces are used at each query.
    scale_to_box : bool
        Accepted for trimesh compatibility; the local frame is always used.
    threads : int or None
        CPU threads per query (default 1, as every wtrace function; None: all cores).
        Results do not depend on it.
    """

    def __init__(self, geometry, scale_to_box: bool = True, threads: int | None = 1):
        # trimesh builds its engine inside Trimesh.__init__, before the mesh has
        # geometry: the mesh is checked at the first query, not here.
        self.mesh = geometry
        self._scale_to_box = bool(scale_to_box)
        self.threads = resolve_threads(threads)
        self._key = None
        self._frame: _Frame | None = None

    def __repr__(self) -> str:
        faces = getattr(self.mesh, "faces", None)
        return f"wtrace.RayMeshIntersector(faces={len(faces) if faces is not None else 0}, threads={self.threads})"

    # ------------------------------------------------------------ geometry
    def _local(self) -> _Frame:
        """The mesh's local frame and tree, rebuilt when the geometry changed."""
        if not hasattr(self.mesh, "vertices") or not hasattr(self.mesh, "faces"):
            raise TypeError(f"geometry must be a trimesh.Trimesh, got {type(self.mesh).__name__}")
        key = self.mesh.__hash__()
        if self._frame is None or key != self._key:
            self._frame = _Frame(self.mesh)
            self._key = key
        return self._frame

    def _rays(self, ray_origins, ray_directions):
        """float64 (n, 3) origins and unit directions (trimesh's checks and message)."""
        return unit_rays(ray_origins, ray_directions, self.threads)

    # ------------------------------------------------------------ queries
    def intersects_id(
        self,
        ray_origins,
        ray_directions,
        multiple_hits: bool = True,
        max_hits: int = 100,
        return_locations: bool = False,
    ):
        """Triangles hit by each ray: ``(index_tri, index_ray[, locations])``.

        Parameters
        ----------
        ray_origins, ray_directions : (n, 3) float
        multiple_hits : bool
            Every surface crossing along the ray (up to ``max_hits``, nearest
            first) or only the first hit.
        max_hits : int or None
            Most hits reported per ray (None: every one); 0 or less reports
            none, as trimesh's Embree engine does.
        return_locations : bool
            Also return the (m, 3) float64 hit points.

        Returns
        -------
        index_tri : (m,) int64, indexes of ``mesh.faces``.
        index_ray : (m,) int64, indexes of the rays, grouped by ray, nearest first.
        locations : (m, 3) float64, only if ``return_locations``.
        """
        o, d = self._rays(ray_origins, ray_directions)
        if _no_hits_asked(max_hits):  # with multiple_hits or not, as trimesh's Embree engine
            none = np.empty(0, np.int64)
            return (none, none.copy(), np.empty((0, 3), np.float64)) if return_locations else (none, none.copy())
        frame = self._local()
        if multiple_hits:
            hits = frame.all_hits(o, d, max_hits, self.threads)
            tri, ray, t = hits.triangle, hits.ray, hits.t
        else:
            first, t_first = frame.first(o, d, self.threads)
            ray = np.flatnonzero(first >= 0)
            tri, t = first[ray], t_first[ray]
        if return_locations:
            return tri, ray, frame.locations(o[ray], d[ray], tri, t)
        return tri, ray

    def intersects_location(self, ray_origins, ray_directions, multiple_hits: bool = True):
        """Where rays hit the surface: ``(locations, index_ray, index_tri)``; see :meth:`intersects_id`.

        Given Dask arrays, three Dask arrays of unknown length (one chunk per chunk of rays, grouped by ray).
        """
        if is_dask_array(ray_origins) or is_dask_array(ray_directions):
            from .mesh_on_dask import intersects_location

            return intersects_location(self._local(), ray_origins, ray_directions, multiple_hits)
        tri, ray, loc = self.intersects_id(ray_origins, ray_directions, multiple_hits=multiple_hits,
                                           return_locations=True)
        return loc, ray, tri

    def intersects_first(self, ray_origins, ray_directions) -> np.ndarray:
        """(n,) int64 index of the first triangle each ray hits, -1 where it hits nothing.

        Given Dask arrays (rows chunked), the answer is an (n,) Dask array, traced chunk by chunk on Dask.
        """
        if is_dask_array(ray_origins) or is_dask_array(ray_directions):
            from .mesh_on_dask import intersects_first

            return intersects_first(self._local(), ray_origins, ray_directions)
        o, d = self._rays(ray_origins, ray_directions)
        return self._local().first(o, d, self.threads)[0]

    def intersects_any(self, ray_origins, ray_directions) -> np.ndarray:
        """(n,) bool: does each ray hit the surface (an any-hit query, which stops at the first triangle found).

        Given Dask arrays, an (n,) Dask array, as :meth:`intersects_first`.
        """
        if is_dask_array(ray_origins) or is_dask_array(ray_directions):
            from .mesh_on_dask import intersects_any

            return intersects_any(self._local(), ray_origins, ray_directions)
        o, d = self._rays(ray_origins, ray_directions)
        return self._local().any(o, d, self.threads)

    def contains_points(self, points) -> np.ndarray:
        """(n,) bool: is each point inside the mesh, by the parity of surface crossings along a ray.

        Each point inside the bounding box casts a ray both ways along a fixed
        direction; the crossings are counted with the one-per-crossing rule, so
        rays through edges and vertices count right.  If the two parities agree
        that is the answer; if one way escapes with no hit the point is outside;
        otherwise two more fixed directions vote.  On a mesh that is not
        watertight the answer is this same vote (as trimesh's engines give it):
        meaningful where the probes do not pass through a hole.  A point
        exactly on the surface is outside (False): each probe meets the face
        it lies on at t = 0 both ways, so the two ways always disagree and the
        six rays tie 3 to 3, which is outside (trimesh leaves such points
        undefined).
        """
        p = np.asanyarray(points, dtype=np.float64)
        if p.size == 0:
            return np.zeros(0, bool)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError("points must be (n,3)")
        contains = np.zeros(len(p), bool)
        if not len(self.mesh.faces):
            return contains
        bounds = np.asarray(self.mesh.bounds, np.float64)
        inside = np.all((p >= bounds[0]) & (p <= bounds[1]), axis=1)
        todo = np.flatnonzero(inside)
        votes = np.zeros(len(p), np.int64)
        frame = self._local()
        for k, probe in enumerate(_PROBES):
            if not len(todo):
                break
            q = p[todo]
            d = np.tile(probe / np.linalg.norm(probe), (len(q), 1))
            counts = frame.crossings(np.vstack([q, q]), np.vstack([d, -d]), self.threads).reshape(2, -1)
            odd = counts % 2 == 1
            votes[todo] += odd.sum(axis=0)
            agree = odd[0] == odd[1]
            escape = (counts == 0).any(axis=0) & ~agree
            contains[todo[agree]] = odd[0][agree]
            contains[todo[escape]] = False
            if k == len(_PROBES) - 1:
                rest = ~agree & ~escape  # six rays cast; the majority decides
                contains[todo[rest]] = votes[todo[rest]] > len(_PROBES)
            todo = todo[~agree & ~escape]
        return contains

    # ------------------------------------------------------------ copies
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_frame"] = None  # the tree holds Warp arrays; it is rebuilt on first use
        state["_key"] = None
        return state

    def __copy__(self):
        return RayMeshIntersector(self.mesh, scale_to_box=self._scale_to_box, threads=self.threads)

    def __deepcopy__(self, memo):
        return self.__copy__()


def unit_rays(ray_origins, ray_directions, threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """float64 (n, 3) origins and unit directions (trimesh's checks and message); zero and non-finite ones miss."""
    o = np.array(ray_origins, dtype=np.float64)
    d = np.array(ray_directions, dtype=np.float64)
    if o.size == 0 and d.size == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    if o.shape != d.shape:
        raise ValueError("Ray origin and direction don't match!")
    if o.ndim != 2 or o.shape[1] != 3:
        raise ValueError(f"rays must have shape (n, 3), got {o.shape}")
    out = np.empty_like(d)

    def unit(a: int, b: int) -> None:
        out[a:b] = _unit(d[a:b])

    map_slices(unit, len(d), threads if len(d) >= _PARALLEL_ROWS else 1)  # numpy lets go of the GIL
    return o, out


class _Frame:
    """A mesh in its local frame: ``x_local = (x - center) * scale`` with ``scale`` a power of two."""

    unit_rays = staticmethod(unit_rays)  # the queries' ray checks, for a chunk on a Dask worker

    def __init__(self, mesh):
        v = np.asarray(mesh.vertices, np.float64).reshape(-1, 3)
        f = np.asarray(mesh.faces, np.int64).reshape(-1, 3)
        self.vertices = v
        self.faces = f
        self.bvh = None
        if len(f) == 0:  # an empty mesh: every ray misses
            self.center, self.scale = np.zeros(3), 1.0
            return
        if f.min() < 0 or f.max() >= len(v):
            raise ValueError(f"mesh faces index vertices out of range 0..{len(v) - 1}")
        # Only vertices that faces use take part (process=False and update_faces keep the others).
        used = v[referenced(len(v), f)]
        if not np.all(np.isfinite(used)):
            raise ValueError("mesh vertices that faces use contain NaN or infinite values")
        lo, hi = used.min(axis=0), used.max(axis=0)
        self.center = 0.5 * (lo + hi)
        extent = float((hi - lo).max())
        self.scale = float(np.ldexp(1.0, -int(np.frexp(extent)[1]))) if extent > 0 else 1.0
        with np.errstate(invalid="ignore", over="ignore"):  # unused NaN / inf vertices stay what they are
            self.bvh = build_bvh((v - self.center) * self.scale, f)

    def _local(self, o: np.ndarray) -> np.ndarray:
        return (o - self.center) * self.scale

    def first(self, o: np.ndarray, d: np.ndarray, threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(id, t) of the closest hit per ray; id -1 and t inf on a miss (one ``trace`` call on ``threads``)."""
        if self.bvh is None or not len(o):
            return np.full(len(o), -1, np.int64), np.full(len(o), np.inf)
        h = trace(self.bvh, self._local(o), d, tmin=_TMIN_BELOW_ZERO, optimizations="pet,wide", threads=threads,
                  counters=False)
        return h.triangle.astype(np.int64), h.t.astype(np.float64) / self.scale

    def any(self, o: np.ndarray, d: np.ndarray, threads: int = 1) -> np.ndarray:
        if self.bvh is None or not len(o):
            return np.zeros(len(o), bool)
        return trace(self.bvh, self._local(o), d, any_hit=True, tmin=_TMIN_BELOW_ZERO, optimizations="pet,wide",
                     threads=threads, counters=False).hit

    def all_hits(self, o: np.ndarray, d: np.ndarray, max_hits, threads: int) -> AllHits:
        if self.bvh is None or not len(o):
            z = np.zeros(0, np.int64)
            return AllHits(z, z.copy(), np.zeros(0, np.float32), np.zeros(len(o), np.int64), np.zeros(len(o), bool))
        hits = trace_all(self.bvh, self._local(o), d, max_hits, tmin=_TMIN_BELOW_ZERO, threads=threads)
        hits.t = hits.t.astype(np.float64) / self.scale
        return hits

    def crossings(self, o: np.ndarray, d: np.ndarray, threads: int) -> np.ndarray:
        """Surface crossings along each ray (every one of them)."""
        return self.all_hits(o, d, None, threads).counts

    def locations(self, o: np.ndarray, d: np.ndarray, tri: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Hit points in float64: on the triangle's plane (as trimesh computes them), else at ``o + t d``."""
        if not len(tri):
            return np.zeros((0, 3))
        a, b, c = (self.vertices[self.faces[tri, k]] for k in range(3))
        n = np.cross(b - a, c - a)
        denom = np.einsum("ij,ij->i", n, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            t_plane = np.einsum("ij,ij->i", n, a - o) / denom
        ok = np.isfinite(t_plane) & (np.abs(denom) > 1e-12 * np.linalg.norm(n, axis=1))
        t64 = np.where(ok, t_plane, t)
        return o + d * t64[:, None]


def _no_hits_asked(max_hits) -> bool:
    """``max_hits`` is an int <= 0: trimesh's Embree engine then reports no hit (its loop runs ``max_hits`` times)."""
    return isinstance(max_hits, (int, np.integer)) and not isinstance(max_hits, bool) and bool(max_hits <= 0)
