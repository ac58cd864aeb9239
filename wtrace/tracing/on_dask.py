"""``trace`` on Dask arrays: rays chunked by rows in, a ``Hits`` of Dask arrays out, nothing run until asked.

Each chunk of rows is one task that calls :func:`~wtrace.tracing.closest.trace`
on its rays, so every per-ray answer (counters included) is the one ``trace``
gives in one process, bit for bit, whatever the chunking: no ray's answer
depends on another ray.  A chunk's task returns one record array; each field
of the ``Hits`` is a view of it, so a field the caller never computes is never
sent back.  The tree travels once per worker (:func:`wtrace.base.cluster.ship`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..accel.bvh import Bvh
from ..base import cluster
from ..base.held import arrived
from ..base.optimizations import Optimizations, OptimizationsLike
from ..base.progress import check_progress
from .closest import Hits, check_bvh, trace as trace_numpy

__all__ = ["DaskHits", "HIT_RECORD", "compute_arrays", "trace", "tree_bytes"]

#: One ray's answer as a record: the fields of :class:`Hits`, in order.
HIT_RECORD = np.dtype([("t", np.float32), ("triangle", np.int32), ("u", np.float32), ("v", np.float32),
                       ("nodes", np.int32), ("leaves", np.int32), ("tests", np.int32)])
HIT_NAMES: tuple[str, ...] = tuple(HIT_RECORD.fields or ())
#: Bytes a chunk holds per ray on a worker: its rays (float32 after the check, float64 as given), intervals,
#: the kernel's outputs and the record.
BYTES_PER_RAY = 2 * 24 + 2 * 24 + 8 + 2 * HIT_RECORD.itemsize
#: Bytes the traversal adds per leaf slot (its triangle's corners) and, for the 4-wide walk, per binary node.
SLOT_BYTES, WIDE_BYTES_PER_NODE = 36, 40


@dataclass(repr=False)
class DaskHits(Hits):
    """:class:`Hits` whose fields are (N,) Dask arrays; nothing is traced until they are computed.

    ``hits.t.compute()`` traces the rays and fetches ``t`` only;
    :meth:`compute` fetches every field at once (one trace) as a numpy ``Hits``.
    """

    def __repr__(self) -> str:
        chunks = getattr(self.t, "chunks", ((),))[0]
        return f"DaskHits(rays={self.t.shape[0]}, chunks={len(chunks)}, lazy)"

    def compute(self, progress: bool | None = None, client=None) -> Hits:
        """Every field, traced once, as a numpy :class:`Hits` (a progress bar on a terminal, as ``progress`` says).

        ``client``: the one given to :func:`trace`, if one was (default: the client in use, else threads).
        """
        names = [f.name for f in fields(Hits)]
        values = compute_arrays([getattr(self, n) for n in names], progress, "trace", client)
        return Hits(**dict(zip(names, values)))


def compute_arrays(arrays: list, progress: bool | None, desc: str, client=None) -> list[np.ndarray]:
    """Compute Dask arrays together (shared tasks run once) with a bar over their chunks; numpy arrays back.

    On a ``distributed`` client the chunks are futures counted as they finish;
    on the local scheduler (Dask's default for arrays, threads, unless
    configured otherwise) a callback counts the finished tasks.
    """
    from ..base.progress import bar

    cluster.require_dask()
    import dask
    from dask.core import flatten

    check_progress(progress)
    client = cluster.client_or_none(client)
    if client is None:
        from dask.callbacks import Callback

        with bar(None, desc, progress, unit="task") as b:
            class _Count(Callback):
                def _start_state(self, dsk, state):
                    b.total = len(dsk)

                def _posttask(self, key, result, dsk, state, worker_id):
                    b.update(1)

            with _Count():
                values = list(dask.compute(*arrays))
            b.update(max(0, (b.total or 0) - b.n))  # literal keys are not tasks: end the bar full
            return values
    from distributed import as_completed, futures_of

    persisted = client.persist(arrays)  # one graph; each chunk becomes a future held on the cluster
    chunks = futures_of(persisted)
    with bar(len(chunks), desc, progress, unit="chunk") as b:
        for _ in as_completed(chunks):
            b.update(1)
    by_key = {f.key: f for f in chunks}
    values = []
    for p in persisted:
        parts = client.gather([by_key[k] for k in flatten(p.__dask_keys__())])
        values.append(np.concatenate(parts) if len(parts) > 1 else parts[0])
    return values


def tree_bytes(bvh: Bvh, wide: bool) -> int:
    """Bytes a worker holds for ``bvh`` once it traces: the tree's arrays, its slot triangles, the wide tree."""
    from ..base.memory import held_bytes

    stored = held_bytes(bvh.__getstate__())
    return stored + SLOT_BYTES * len(bvh.prim_idx) + (WIDE_BYTES_PER_NODE * len(bvh.node_link) if wide else 0)


def _trace_chunk(o, d, t0, t1, bvh, any_hit, optimizations) -> np.ndarray:
    """One chunk's ``trace`` as one record array (the task each chunk is)."""
    h = trace_numpy(arrived(bvh), o, d, t1, any_hit, tmin=t0, optimizations=optimizations)
    out = np.empty(len(o), HIT_RECORD)
    for name in HIT_NAMES:
        out[name] = getattr(h, name)
    return out


def records_to(cls, records) -> Any:
    """A result of class ``cls`` whose fields are the record array's fields (lazy views)."""
    return cls(**{name: records[name] for name in records.dtype.names})


def trace(
    bvh: Bvh,
    origins,
    directions,
    tmax=None,
    any_hit: bool = False,
    *,
    tmin=None,
    optimizations: OptimizationsLike = "pet,wide",
    chunk: int | None = None,
    client=None,
) -> DaskHits:
    """Trace rays given as Dask arrays (or numpy arrays cut into ``chunk`` rows) lazily, on Dask.

    Parameters
    ----------
    bvh, tmax, any_hit, tmin, optimizations
        As :func:`wtrace.trace`; ``tmin`` / ``tmax`` may also be (N,) Dask arrays.
    origins, directions : (N, 3) Dask arrays chunked by rows, or numpy arrays
        A Dask array keeps its row chunks (``chunk`` rechunks it); a numpy
        array is cut into ``chunk`` rows (default 2**20).  A ray with a
        non-finite component or a zero direction misses, as in ``trace``.
    client : distributed.Client, optional
        Where the tree is scattered; default the client in use, else none:
        the graph then runs on Dask's local scheduler (threads).

    Returns
    -------
    DaskHits
        The fields as (N,) Dask arrays in input order, equal to ``trace``'s.

    Raises
    ------
    MemoryError
        Before any task runs, when the tree plus the chunks in flight exceed
        a worker's memory limit (one line with the bytes needed).
    """
    check_bvh(bvh)
    opts = Optimizations.parse(optimizations)
    if not isinstance(any_hit, (bool, np.bool_)):
        raise TypeError(f"any_hit must be a bool, got {any_hit!r}")
    da = cluster.require_dask()
    o = cluster.rows(origins, "origins", chunk)
    d = cluster.rows(directions, "directions", like=o)
    t0, t1 = cluster.per_ray(tmin, "tmin", o), cluster.per_ray(tmax, "tmax", o)
    client = cluster.client_or_none(client)
    cluster.check_worker_memory("tracing on this cluster", tree_bytes(bvh, opts.wide),
                                max(o.chunks[0], default=0) * BYTES_PER_RAY, client)
    tree = cluster.ship(bvh, client)
    index = [None if t is None or np.ndim(t) == 0 and not cluster.is_dask_array(t) else "i" for t in (t0, t1)]
    records = da.blockwise(_trace_chunk, "i", o, "ij", d, "ij", t0, index[0], t1, index[1], tree, None,
                           bool(any_hit), None, opts, None, dtype=HIT_RECORD, meta=np.empty(0, HIT_RECORD),
                           concatenate=True, token="wtrace-trace")
    return records_to(DaskHits, records)
