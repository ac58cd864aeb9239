"""What every query on Dask arrays shares: the import, rays in row chunks, one copy of a tree per worker.

A query on Dask arrays builds a graph and returns at once; each chunk of rows
is traced on a worker with the same kernels as in this process.  The tree (or
any read-only object the chunks need) goes into the graph once: on a
``distributed`` cluster it is sent to every worker once as a worker plugin,
so a graph of 1,000 chunks names it only and each worker unpickles it once;
without a client it is one key of the local graph.

Dask stays optional: nothing here imports it until a query asks for it, and
then a missing Dask is one line saying what to install.
"""

from __future__ import annotations

import uuid
import weakref
from typing import Any

import numpy as np

from .held import Shipped

__all__ = ["DASK_MISSING", "ROW_CHUNK", "check_worker_memory", "client_or_none", "is_dask_array", "per_ray",
           "require_dask", "rows", "ship"]

#: The one line a missing Dask gives.
DASK_MISSING = "queries on Dask arrays need Dask: pip install 'wtrace[dist]' (or 'dask[array,distributed]')"
#: Rows per chunk when numpy rays are given without a chunk size.
ROW_CHUNK = 1 << 20


def require_dask():
    """``dask.array``, or ``ImportError`` with :data:`DASK_MISSING` (one line) where Dask is not installed."""
    try:
        import dask
        import dask.array as da
    except ImportError:
        raise ImportError(DASK_MISSING) from None
    del dask
    return da


def is_dask_array(x: object) -> bool:
    """True for a Dask array (told without importing Dask: a collection with chunks)."""
    return hasattr(x, "__dask_graph__") and hasattr(x, "chunks")


def client_or_none(client=None):
    """``client``, else the ``distributed`` client in use, else None (the local scheduler: threads)."""
    if client is not None:
        return client
    try:
        from distributed import default_client
    except ImportError:
        return None
    try:
        return default_client()
    except ValueError:  # no client was started
        return None


def _check_chunk(chunk) -> int:
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(f"chunk must be a positive int, got {chunk!r}")
    return int(chunk)


def rows(a, name: str, chunk: int | None = None, like=None):
    """``a`` as an (N, 3) Dask array chunked by rows only (``like``'s row chunks when given).

    A numpy array (or anything ``np.asarray`` takes) is cut into chunks of
    ``chunk`` rows (default :data:`ROW_CHUNK`); a Dask array keeps its row
    chunks unless ``chunk`` is given.  Shape and dtype are checked from the
    metadata, so nothing is computed; ``ValueError`` names the argument.
    """
    da = require_dask()
    if not is_dask_array(a):
        a = np.asarray(a)
        if chunk is None:
            chunk = ROW_CHUNK
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {a.shape}")
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"{name} must be a float array, got dtype {a.dtype}")
    if like is not None:
        if a.shape != like.shape:
            raise ValueError(f"origins {like.shape} and {name} {a.shape} differ in shape")
        return da.asarray(a).rechunk((like.chunks[0], 3))
    rows_per = _check_chunk(chunk) if chunk is not None else "auto"
    if not is_dask_array(a):
        return da.from_array(a, chunks=(rows_per, 3))
    return a.rechunk({0: rows_per, 1: 3}) if chunk is not None else a.rechunk({1: 3})


def per_ray(value, name: str, like) -> Any:
    """A per-ray argument (``tmin``, ``tmax``): None or a scalar as it is, an (N,) array in ``like``'s row chunks."""
    if value is None or np.ndim(value) == 0 and not is_dask_array(value):
        return value
    da = require_dask()
    if not is_dask_array(value):
        value = np.asarray(value)
    if value.shape != (like.shape[0],):
        raise ValueError(f"{name} must be a scalar or have shape ({like.shape[0]},), got {value.shape}")
    return da.asarray(value).rechunk((like.chunks[0],))


def ship(obj, client) -> Any:
    """What a graph passes its chunks for ``obj``: ``obj`` in one key, or a :class:`~.held.Shipped` name on a cluster.

    On a ``distributed`` client, ``obj`` goes to every worker once, as a
    worker plugin (:class:`~.cluster_plugin.Holder`): each worker unpickles it once and keeps
    it for every query; a worker that joins later (one restarted after a
    crash) gets it as it joins.  The graph names it only.  Done once per
    object and scheduler, and undone when the object is dropped (the objects
    shipped are immutable, so their identity is their content).
    """
    if client is None:
        import dask

        return dask.delayed(obj, pure=True)
    key = (id(obj), client.scheduler_info()["id"])  # plugins belong to the scheduler: any client of it reuses one
    held = _SHIPPED.get(key)
    if held is not None and held[0]() is obj:
        return held[1]
    name = f"wtrace-{type(obj).__name__.lower()}-{uuid.uuid4().hex}"
    from .cluster_plugin import Holder  # imports distributed: only once a client exists

    client.register_plugin(Holder(name, obj), name=name)
    shipped = Shipped(name)
    _SHIPPED[key] = (weakref.ref(obj), shipped)
    weakref.finalize(obj, _unship, key, client, name)
    return shipped


def _unship(key, client, name: str) -> None:
    """Drop a shipped object from the workers (through the client that shipped it, while it is open)."""
    _SHIPPED.pop(key, None)
    if client.status == "running":
        try:
            client.unregister_worker_plugin(name)
        except Exception:  # the cluster is gone or going: nothing is left to free
            pass


#: (id of the object, scheduler id) -> (a weak reference to the object, the name its workers hold it under).
_SHIPPED: dict[tuple[int, str], tuple[weakref.ref, Shipped]] = {}


def check_worker_memory(what: str, need: int, per_chunk: int, client) -> None:
    """``MemoryError`` (one line) when ``need`` bytes plus the chunks in flight exceed a worker's memory limit.

    Run before any task is sent: a worker that cannot hold the tree would be
    killed by its nanny again and again.  Workers without a limit pass.
    """
    if client is None:
        return
    for address, info in client.scheduler_info(n_workers=-1)["workers"].items():
        limit = info.get("memory_limit") or 0
        total = need + per_chunk * 2 * max(1, int(info.get("nthreads") or 1))
        if limit and total > limit:
            raise MemoryError(f"{what} needs about {total / 2**20:.1f} MiB on each worker ({need / 2**20:.1f} MiB "
                              f"of tree, {per_chunk / 2**20:.2f} MiB per chunk, two chunks in flight per thread); "
                              f"worker {address} has a memory limit of {limit / 2**20:.1f} MiB")
