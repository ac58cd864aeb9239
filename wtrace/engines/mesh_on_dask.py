"""``RayMeshIntersector``'s queries on Dask arrays: each chunk of rays answered on a worker as in one process.

A chunk runs the very code the numpy query runs (the frame's ``unit_rays``,
then the mesh's local frame and tree: ``ray_mesh._Frame``, passed in), so answers equal the numpy ones for any
chunking.  The frame (vertices, faces and tree) travels once per worker
(:func:`wtrace.base.cluster.ship`).
"""

from __future__ import annotations

import numpy as np

from ..base import cluster
from ..base.held import arrived
from ..tracing.on_dask import BYTES_PER_RAY, tree_bytes

__all__ = ["intersects_any", "intersects_first", "intersects_location"]

#: One hit of ``intersects_location``: where, which ray (its index among all rays), which triangle.
LOCATION_RECORD = np.dtype([("x", np.float64), ("y", np.float64), ("z", np.float64), ("ray", np.int64),
                            ("tri", np.int64)])


def _rays_and_frame(frame, ray_origins, ray_directions):
    """Row-chunked Dask rays, the frame as a graph argument, after the memory check."""
    o = cluster.rows(ray_origins, "ray_origins")
    d = cluster.rows(ray_directions, "ray_directions", like=o)
    client = cluster.client_or_none()
    need = frame.vertices.nbytes + frame.faces.nbytes + (tree_bytes(frame.bvh, True) if frame.bvh is not None else 0)
    cluster.check_worker_memory("this mesh's queries", need, max(o.chunks[0], default=0) * 2 * BYTES_PER_RAY, client)
    return o, d, cluster.ship(frame, client)


def _first_chunk(o, d, frame) -> np.ndarray:
    frame = arrived(frame)
    return frame.first(*frame.unit_rays(o, d))[0]


def _any_chunk(o, d, frame) -> np.ndarray:
    frame = arrived(frame)
    return frame.any(*frame.unit_rays(o, d))


def _per_ray(fn, frame, ray_origins, ray_directions, dtype):
    da = cluster.require_dask()
    o, d, shipped = _rays_and_frame(frame, ray_origins, ray_directions)
    return da.blockwise(fn, "i", o, "ij", d, "ij", shipped, None, dtype=dtype, meta=np.empty(0, dtype),
                        concatenate=True, token="wtrace-mesh")


def intersects_first(frame, ray_origins, ray_directions):
    """(n,) int64 Dask array: the first triangle each ray hits, -1 on a miss."""
    return _per_ray(_first_chunk, frame, ray_origins, ray_directions, np.int64)


def intersects_any(frame, ray_origins, ray_directions):
    """(n,) bool Dask array: does each ray hit the surface."""
    return _per_ray(_any_chunk, frame, ray_origins, ray_directions, bool)


def _location_chunk(o, d, frame, start: int, multiple_hits: bool) -> np.ndarray:
    """One chunk's hits as records, ray indices counted from the first ray of all (``start`` is this chunk's)."""
    frame = arrived(frame)
    o, d = frame.unit_rays(o, d)
    if multiple_hits:
        hits = frame.all_hits(o, d, 100, 1)  # intersects_id's default max_hits, as the numpy query
        tri, ray, t = hits.triangle, hits.ray, hits.t
    else:
        first, t_first = frame.first(o, d)
        ray = np.flatnonzero(first >= 0)
        tri, t = first[ray], t_first[ray]
    loc = frame.locations(o[ray], d[ray], tri, t)
    out = np.empty(len(ray), LOCATION_RECORD)
    out["x"], out["y"], out["z"] = loc.T if len(ray) else (np.zeros(0),) * 3
    out["ray"], out["tri"] = np.asarray(ray, np.int64) + start, tri
    return out


def intersects_location(frame, ray_origins, ray_directions, multiple_hits: bool = True):
    """``(locations, index_ray, index_tri)`` as Dask arrays of unknown length, grouped by ray as the numpy query."""
    da = cluster.require_dask()
    import dask

    o, d, shipped = _rays_and_frame(frame, ray_origins, ray_directions)
    starts = np.concatenate([[0], np.cumsum(o.chunks[0])[:-1]]).astype(int)
    task = dask.delayed(_location_chunk, pure=True)
    parts = [da.from_delayed(task(oc, dc, shipped, int(a), bool(multiple_hits)), shape=(np.nan,),
                             dtype=LOCATION_RECORD)
             for oc, dc, a in zip(o.to_delayed().ravel(), d.to_delayed().ravel(), starts)]
    rec = da.concatenate(parts) if len(parts) > 1 else parts[0]
    locations = rec.map_blocks(_xyz, new_axis=1, chunks=(rec.chunks[0], (3,)), dtype=np.float64,
                               meta=np.empty((0, 3)))
    return locations, rec["ray"], rec["tri"]


def _xyz(rec: np.ndarray) -> np.ndarray:
    """(n, 3) float64 hit points of a chunk's records."""
    return np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
