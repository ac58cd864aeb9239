"""``trace``: closest-hit or any-hit queries of a batch of rays against a ``Bvh``."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..base.counters import TraversalSteps
from ..accel.bvh import Bvh
from ..accel.device import bvh_arrays, no_wide, wide_arrays, wrap
from ..kernels.batch import trace_kernel
from ..base.checks import as_numbers
from ..base.limits import MAX_COORDINATE, MIN_EXTENT_RATIO, STACK_SIZE, T_FAR, WIDE_STACK_SIZE, WIDE_STACK_SMALL, WIDE_WIDTH, traceable
from ..base.parallel import map_slices, resolve_threads
from ..base.optimizations import Optimizations, OptimizationsLike


@dataclass(repr=False)
class Hits(TraversalSteps):
    """Per-ray results of :func:`trace`; all arrays have shape (N,).

    Attributes
    ----------
    t : float32, hit distance in units of the direction's length; ``inf`` on a miss.
    triangle : int32, original triangle id; -1 on a miss.
    u, v : float32, barycentric weights of the triangle's 2nd and 3rd vertices.
    nodes, leaves, tests : int32, interior nodes visited, leaves visited, ray/triangle tests.
    """

    t: np.ndarray
    triangle: np.ndarray
    u: np.ndarray
    v: np.ndarray
    nodes: np.ndarray
    leaves: np.ndarray
    tests: np.ndarray

    def __repr__(self) -> str:
        return f"Hits(rays={len(self.triangle)}, hit={int((self.triangle >= 0).sum())}, steps/ray={float(self.steps.mean()) if len(self.triangle) else 0.0:.2f})"

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool, True where the ray hit a triangle."""
        return self.triangle >= 0



#: Directions shorter than this are scaled up by a power of two before tracing.
TINY_DIRECTION = 2.0**-40


def _rescale_tiny(d: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Scale tiny (but non-zero) directions by exact powers of two to unit size.

    The kernels' slab test gives a component below 1e-30 a capped inverse
    (1e30), which a direction of 1e-30 would compete with; scaling by 2**k
    keeps the very same line and rounding, and ``t`` scales back exactly.
    """
    # Per row max |component| from the columns (numpy's max over a length-3 axis costs ~30x more).
    m = np.maximum(np.maximum(np.abs(d[:, 0]), np.abs(d[:, 1])), np.abs(d[:, 2]))
    tiny = (m > 0) & (m < TINY_DIRECTION)
    if not tiny.any():
        return d, None
    _, e = np.frexp(m[tiny].astype(np.float64))
    scale = np.ones(len(d))
    scale[tiny] = np.ldexp(1.0, -e.astype(np.int64))  # max component lands in [0.5, 1)
    return (d.astype(np.float64) * scale[:, None]).astype(np.float32), scale


def check_bvh(bvh) -> Bvh:
    """``bvh`` if it is a ``Bvh`` the kernels can walk; ``TypeError``/``ValueError`` otherwise."""
    if not isinstance(bvh, Bvh):
        raise TypeError(f"bvh must be a wtrace.Bvh, got {type(bvh).__name__}")
    depth = bvh._device_cache.get("depth")
    if depth is None:
        depth = bvh._device_cache["depth"] = bvh.depth
    if depth >= STACK_SIZE:
        raise ValueError(f"bvh is {depth} levels deep; the traversal stack holds {STACK_SIZE} (build it again with build_bvh)")
    return bvh


def as_rays(origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Check and convert ray arrays to contiguous float32 (N, 3); ``ValueError`` names the bad argument."""
    out = []
    for name, a in (("origins", origins), ("directions", directions)):
        a = np.asarray(a)
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name} must have shape (N, 3), got {a.shape}")
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise ValueError(f"{name} must be a float array, got dtype {a.dtype}")
        out.append(np.ascontiguousarray(a, np.float32))
    if out[0].shape != out[1].shape:
        raise ValueError(f"origins {out[0].shape} and directions {out[1].shape} differ in shape")
    return out[0], out[1]


def check_device(device) -> str:
    """``device`` if it names a Warp device on this machine; ``TypeError``/``ValueError`` naming it otherwise."""
    if not isinstance(device, str):
        raise TypeError(f"device must be a Warp device name such as 'cpu' or 'cuda:0', got {device!r}")
    try:
        wp.get_device(device)
    except (ValueError, RuntimeError) as exc:
        raise ValueError(f"device {device!r} is not available here: {exc}") from exc
    return device


def _interval(value, n: int, name: str, default: float) -> np.ndarray:
    if value is None:
        return np.full(n, default, np.float32)
    a = as_numbers(value, name)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {a.shape}")
    if np.any(np.isnan(a)):
        raise ValueError(f"{name} contains NaN")
    return np.minimum(a, T_FAR).astype(np.float32)


def far_origins(o: np.ndarray, bvh: Bvh | None = None) -> str | None:
    """Why finite ray origins ``o`` lie outside the range the tracer keeps hits in, or None.

    The vertices' rule (:func:`wtrace.accel.bvh.range_problem`) applied to the
    origins: |coordinates| up to ``MAX_COORDINATE`` and, with a tree, the
    mesh's extent at least ``MIN_EXTENT_RATIO`` times the largest |coordinate|
    (float32 origins further away cannot resolve the mesh).
    """
    if not len(o):
        return None
    biggest = max(float(o.max()), -float(o.min()))  # two reductions, no temporaries
    if not np.isfinite(biggest):  # some origin is not finite: the largest finite |coordinate|
        a = np.abs(o)
        biggest = float(np.where(np.isfinite(a), a, 0.0).max())
    extent = float((bvh.root_box[1] - bvh.root_box[0]).max()) if bvh is not None else 0.0
    if traceable(extent, biggest):
        return None
    return (
        f"ray origins reach |coordinate| {biggest:.3g} (mesh extent {extent:.3g}); the tracer keeps every hit "
        f"only for |coordinates| <= {MAX_COORDINATE:g} and a mesh extent >= {MIN_EXTENT_RATIO:g} x the largest "
        "|coordinate|: rays from further away may miss or hit a neighbouring triangle (recentre the rays and the mesh)"
    )


def ray_batch(origins, directions, tmin, tmax, bvh: Bvh | None = None):
    """Checked float32 rays and [tmin, tmax] intervals, tiny directions rescaled: ``(o, d, t0, t1, scale)``.

    A ``RuntimeWarning`` says when origins lie outside the traceable range (:func:`far_origins`).

    ``scale`` is None unless some direction was rescaled; then a kernel's ``t``
    along the rescaled direction times ``scale`` is the caller's ``t``, exactly.
    """
    o, d = as_rays(origins, directions)
    problem = far_origins(o, bvh)
    if problem:
        warnings.warn(problem, RuntimeWarning, stacklevel=3)
    n = len(o)
    t0 = _interval(tmin, n, "tmin", 0.0)
    t1 = _interval(tmax, n, "tmax", T_FAR)
    d, scale = _rescale_tiny(d)
    if scale is not None:  # t along the rescaled direction is t / scale, exactly
        t0 = (t0.astype(np.float64) / scale).astype(np.float32)
        t1 = (t1.astype(np.float64) / scale).astype(np.float32)
    return o, d, t0, t1, scale


def trace(
    bvh: Bvh,
    origins: np.ndarray,
    directions: np.ndarray,
    tmax: float | np.ndarray | None = None,
    any_hit: bool = False,
    *,
    tmin: float | np.ndarray | None = None,
    optimizations: OptimizationsLike = "pet",
    device: str = "cpu",
    threads: int | None = 1,
    counters: bool = True,
) -> Hits:
    """Trace rays against ``bvh``.

    Parameters
    ----------
    bvh : Bvh
    origins, directions : (N, 3) float arrays
        Directions need not be unit length; ``t`` is in their units.  A ray
        with a non-finite component or a zero direction misses.
    tmax, tmin : float or (N,) array, optional
        Hits count for ``tmin < t <= tmax`` (defaults 0 and infinity), and
        at ``t = 0`` when ``tmin`` is 0: a ray starting on a face hits it at
        t = 0 exactly, whatever its direction (pass a small ``tmin > 0`` to
        skip it); hits beyond ``T_FAR`` (3e38, in units of the direction)
        miss.  Ties in t go to the lower triangle id.
    any_hit : bool
        Stop at the first triangle found in the interval (occlusion query);
        ``t``/``triangle`` are then that triangle's, not necessarily the closest.
    optimizations : str or Optimizations
        Of the switches, ``pet`` (cull boxes beyond the current closest hit)
        and ``wide`` (walk the 8-wide tree, the fast path for rays that are
        not in a camera tile) apply; results are identical, only the counters
        change (``nodes`` counts wide nodes there).
    device : str
        Warp device; the kernels run unchanged on "cuda" where one exists.
    threads : int or None
        CPU threads (default 1; None: all cores), each launching a share of
        the rays; the result does not depend on it.
    counters : bool
        Count the work per ray (``nodes``, ``leaves``, ``tests``); False
        compiles the counting out (a few % faster) and leaves them 0.

    Returns
    -------
    Hits
        Per ray, in input order.

    Warns
    -----
    RuntimeWarning
        When finite origins lie outside the range the float32 tracer keeps
        every hit in (:func:`far_origins`: beyond ``MAX_COORDINATE``, or more
        than ``1 / MIN_EXTENT_RATIO`` mesh extents from the coordinate origin).
    """
    check_bvh(bvh)
    check_device(device)
    opts = Optimizations.parse(optimizations)
    for name, flag in (("any_hit", any_hit), ("counters", counters)):
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"{name} must be a bool, got {flag!r}")
    workers = resolve_threads(threads)
    o, d, t0, t1, scale = ray_batch(origins, directions, tmin, tmax, bvh)
    t, tri, u, v, nodes, leaves, tests = trace_batch(bvh, o, d, t0, t1, opts.pet, bool(any_hit), opts.wide,
                                                     device=device, threads=workers, counters=bool(counters))
    if scale is not None:
        with np.errstate(over="ignore"):
            t = (t.astype(np.float64) * scale).astype(np.float32)
    t = np.where(tri >= 0, t, np.inf).astype(np.float32)
    return Hits(t=t, triangle=tri, u=u, v=v, nodes=nodes, leaves=leaves, tests=tests)


#: Rays per thread slice below which more slices than threads do not pay.
_SLICE_RAYS = 16384


def trace_batch(bvh: Bvh, o: np.ndarray, d: np.ndarray, t0: np.ndarray, t1: np.ndarray, pet: bool, any_hit: bool,
                wide: bool, width: int = WIDE_WIDTH, device: str = "cpu", threads: int = 1,
                counters: bool = True) -> tuple[np.ndarray, ...]:
    """The kernel of :func:`trace` on checked float32 rays: (t, triangle, u, v, nodes, leaves, tests) arrays.

    ``wide`` walks the ``width``-wide tree (every width in ``WIDE_WIDTHS`` is
    compiled; tests compare them); ``threads`` launch independent slices;
    without ``counters`` the counter arrays are zeros.
    """
    n = len(o)
    arrays = bvh_arrays(bvh, device)
    outs = [wp.empty(n, dtype=dt, device=device) for dt in (float, wp.int32, float, float)]
    outs += [(wp.empty if counters else wp.zeros)(n, dtype=wp.int32, device=device) for _ in range(3)]
    if n:
        tree = wide_arrays(bvh, device, width) if wide else no_wide(device, width)
        kernel = trace_kernel(wide, width, WIDE_STACK_SMALL if tree.stack_need <= WIDE_STACK_SMALL else WIDE_STACK_SIZE,
                              counters)
        ins: list[wp.array] = [wrap(a, dt, device) for a, dt in ((o, wp.vec3), (d, wp.vec3), (t0, float), (t1, float))]

        def run(a: int, b: int) -> None:
            if b > a:
                wp.launch(kernel, dim=b - a, inputs=[arrays, tree, *(x[a:b] for x in ins), int(pet), int(any_hit)],
                          outputs=[x[a:b] for x in outs], device=device)

        wp.load_module(kernel.module, device=device)  # compile before threads start
        map_slices(run, n, threads, device, per_thread=max(1, min(8, n // (_SLICE_RAYS * max(threads, 1)))))
    return tuple(a.numpy() for a in outs)
