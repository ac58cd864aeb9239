"""wtrace on Dask: rays as Dask arrays in, hits as Dask arrays out (``pip install 'wtrace[dist]'``).

``wtrace.dask.trace(bvh, origins, directions, ...)`` is :func:`wtrace.trace`
on (N, 3) Dask arrays chunked by rows (or numpy arrays cut into ``chunk``
rows), lazily; ``RayMeshIntersector``'s ``intersects_first`` /
``intersects_any`` / ``intersects_location`` take Dask arrays as they are;
``wtrace.dask.coherence_map`` traces a frame's pixel order as tiles on Dask.
See docs/cluster.md.  Importing this module without Dask raises one
``ImportError`` line saying what to install; ``import wtrace`` never imports Dask.
"""

from .base.cluster import require_dask as _require_dask

_require_dask()

from .tracing.on_dask import DaskHits, compute_arrays, trace  # noqa: E402
from .study.coherence_on_dask import coherence_map  # noqa: E402

__all__ = ["DaskHits", "coherence_map", "compute_arrays", "trace"]
