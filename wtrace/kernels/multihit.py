"""Multi-hit traversal (Gribble, Naveros, Kerzner, JCGT 3(1), 2014): every triangle a ray crosses, nearest first.

One walk of the 8-wide tree per ray (``wide.wide_walk`` with the visitor
``MULTI_HIT``) fills a buffer of the ``capacity`` nearest hits
kept sorted by (t, triangle id).  Once the buffer is full its last entry bounds
the walk exactly as a closest hit bounds PET: a box that starts beyond it
cannot hold one of the nearest ``capacity`` hits.  A ray that fills its buffer
may have more hits beyond it: the caller runs such rays again with more room.

**One hit per surface crossing.**  The watertight test reports a ray through
a shared edge (or vertex) on every triangle that meets there, because their
edge function there is exactly zero.  Such reports are one crossing and are
merged: two hits are the same crossing when both lie exactly on an edge, the
triangles share a vertex, the ray meets them from the same side (same sign of
the determinant) and their distances agree to ``rel_tol``.  The crossing keeps
the first of them in (t, id) order.  A ray that only touches a ridge (it meets
the two faces from opposite sides) reports both: it enters and leaves, so
parity counts stay right.  A face listed twice (the same three vertex indices,
met from the same side) is one crossing too; a coplanar copy with its own
vertices, or reversed, is two hits.
"""

import warp as wp

from .intersect import edge_functions, make_ray, sheared, triangle_hit
from .traverse import Visitor, precedes
from .types import T_FAR, BvhArrays, Ray
from .wide import WideArrays, wide_walk


#: Flag bits of a buffered hit.
ON_EDGE = wp.constant(1)  # an edge function is exactly zero: the ray meets an edge or a vertex
BACK = wp.constant(2)  # negative determinant: the ray meets the triangle from its other side


@wp.func
def hit_flags(ray: Ray, a: wp.vec3, b: wp.vec3, c: wp.vec3) -> int:
    """``ON_EDGE`` and ``BACK`` bits of a hit (recomputed for hits only: the test itself stays lean)."""
    e = edge_functions(sheared(ray, a), sheared(ray, b), sheared(ray, c))
    flags = int(0)
    if e[0] == 0.0 or e[1] == 0.0 or e[2] == 0.0:
        flags = ON_EDGE
    if e[0] + e[1] + e[2] < 0.0:
        flags += BACK
    return flags


@wp.func
def shared_vertices(faces: wp.array(dtype=wp.vec3i), p: int, q: int) -> int:
    """How many vertex indices triangles ``p`` and ``q`` have in common (3: the same triangle)."""
    a = faces[p]
    b = faces[q]
    n = int(0)
    for i in range(3):
        if a[i] == b[0] or a[i] == b[1] or a[i] == b[2]:
            n += 1
    return n


@wp.func
def same_crossing(
    faces: wp.array(dtype=wp.vec3i), t0: float, p0: int, f0: int, t1: float, p1: int, f1: int, tol: float
) -> bool:
    """Whether two hits are one crossing of the surface (module docstring)."""
    if (f0 & BACK) != (f1 & BACK) or wp.abs(t0 - t1) > tol:
        return False
    shared = shared_vertices(faces, p0, p1)
    if shared == 3:
        return True  # the same triangle twice
    return shared > 0 and (f0 & ON_EDGE) != 0 and (f1 & ON_EDGE) != 0


@wp.struct
class HitBuffer:
    """Buffer row ``k`` of a multi-hit walk, and what its leaf step reads (``lo`` is the walk's ``t_min``)."""

    faces: wp.array(dtype=wp.vec3i)
    t_buf: wp.array2d(dtype=float)
    id_buf: wp.array2d(dtype=wp.int32)
    flag_buf: wp.array2d(dtype=wp.int32)
    k: int
    hi: float
    rel_tol: float


@wp.func
def buffer_leaf(bvh: BvhArrays, ray: Ray, first: int, count: int, lo: float, t_eps: float, buf: HitBuffer,
                n: int) -> int:
    """Test a leaf's slots and merge their hits into buffer row ``buf.k`` (``n`` entries); return the new count."""
    faces = buf.faces
    t_buf = buf.t_buf
    id_buf = buf.id_buf
    flag_buf = buf.flag_buf
    k = buf.k
    hi = buf.hi
    rel_tol = buf.rel_tol
    cap = t_buf.shape[1]
    for slot in range(first, first + count):
        # Full buffer: only hits up to its last entry (inclusive, for ties) can enter.
        limit = hi
        if n == cap:
            limit = t_buf[k, n - 1]
        r = triangle_hit(ray, bvh.tri_a[slot], bvh.tri_b[slot], bvh.tri_c[slot], lo, limit)
        if r[0] < T_FAR:
            t = r[0]
            prim = bvh.prim_id[slot]
            fl = hit_flags(ray, bvh.tri_a[slot], bvh.tri_b[slot], bvh.tri_c[slot])
            tol = rel_tol * wp.abs(t) + t_eps
            # A second report of a crossing already buffered: keep the first in (t, id) order.
            twin = int(-1)
            j = int(0)
            while j < n and twin < 0:
                if same_crossing(faces, t, prim, fl, t_buf[k, j], id_buf[k, j], flag_buf[k, j], tol):
                    twin = j
                j += 1
            keep = int(1)
            if twin >= 0:
                if precedes(t, prim, t_buf[k, twin], id_buf[k, twin]):
                    for m in range(twin, n - 1):
                        t_buf[k, m] = t_buf[k, m + 1]
                        id_buf[k, m] = id_buf[k, m + 1]
                        flag_buf[k, m] = flag_buf[k, m + 1]
                    n -= 1
                else:
                    keep = 0
            if keep == 1 and n == cap:
                if precedes(t, prim, t_buf[k, n - 1], id_buf[k, n - 1]):
                    n -= 1  # the farthest entry makes room
                else:
                    keep = 0
            if keep == 1:
                m = n
                while m > 0 and precedes(t, prim, t_buf[k, m - 1], id_buf[k, m - 1]):
                    t_buf[k, m] = t_buf[k, m - 1]
                    id_buf[k, m] = id_buf[k, m - 1]
                    flag_buf[k, m] = flag_buf[k, m - 1]
                    m -= 1
                t_buf[k, m] = t
                id_buf[k, m] = prim
                flag_buf[k, m] = fl
                n += 1
    return n


@wp.func
def buffer_node(n: int) -> int:
    """Interior nodes are not counted."""
    return n


@wp.func
def buffer_done(buf: HitBuffer, n: int) -> bool:
    """A multi-hit walk never stops early: its bound does the culling."""
    return False


@wp.func
def buffer_reach(buf: HitBuffer, n: int) -> float:
    """Once the buffer is full its last entry bounds the walk, as a closest hit bounds PET."""
    if n == buf.t_buf.shape[1]:
        return buf.t_buf[buf.k, n - 1]
    return buf.hi


#: The multi-hit visitor: the nearest ``capacity`` hits, one per surface crossing.
MULTI_HIT = Visitor("multi_hit", HitBuffer, int, buffer_leaf, buffer_node, buffer_done, buffer_reach)


@wp.kernel(enable_backward=False)
def multi_hit_kernel(
    # In:
    bvh: BvhArrays,
    wide: WideArrays,
    faces: wp.array(dtype=wp.vec3i),
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    t_min: wp.array(dtype=float),
    t_max: wp.array(dtype=float),
    rows: wp.array(dtype=wp.int32),
    rel_tol: float,
    # Out (one buffer row of ``capacity`` entries per ray):
    t_buf: wp.array2d(dtype=float),
    id_buf: wp.array2d(dtype=wp.int32),
    flag_buf: wp.array2d(dtype=wp.int32),
    count_out: wp.array(dtype=wp.int32),
):
    """Buffer row ``k`` receives the nearest hits of ray ``rows[k]``, walking the 8-wide tree."""
    k = wp.tid()
    i = rows[k]
    ray = make_ray(origins[i], directions[i])
    n = int(0)
    if ray.valid != 0 and bvh.tri_a.shape[0] > 0:
        buf = HitBuffer()
        buf.faces = faces
        buf.t_buf = t_buf
        buf.id_buf = id_buf
        buf.flag_buf = flag_buf
        buf.k = k
        buf.hi = t_max[i]
        buf.rel_tol = rel_tol
        n = wp.static(wide_walk(MULTI_HIT))(bvh, wide, ray, t_min[i], buf, n)
    count_out[k] = n
