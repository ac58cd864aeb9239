"""What the camera and shadow packet kernels share: the node layout, the tile's pixels, its hull, slab and triangle tests.

A packet tile keeps its rays in local fixed-size vectors and tests boxes from
one shared origin (the eye for camera rays, the light for shadow rays), so a
box costs one subtraction per node and six multiplications per ray.  The
triangle test is ``intersect.triangle_hit``'s arithmetic split in two: the
vertex relative to the origin and the watertight axis permutation once per
tile (when the tile's rays share one permutation), the shear and edge
functions per ray, the same float operations in the same order, so the bits
match the single-ray test.
"""

import warp as wp

from .intersect import SLAB_EPS, fmax, fmin, pick
from .types import T_FAR


#: Tile sides compiled (rays per side; a tile is traced in Morton order).
TILE_SIZES = (4, 8, 16)
#: A ray that takes no further part in the tile (outside the image, invalid, or done).
RETIRED = wp.constant(-1.0)

#: Local per-tile vectors of each tile size, and the stack (depth < STACK_SIZE = 64 entries).
FLOATS = {t: wp.types.vector(length=t * t, dtype=wp.float32) for t in TILE_SIZES}
INTS = {t: wp.types.vector(length=t * t, dtype=wp.int32) for t in TILE_SIZES}
TileStack = wp.types.vector(length=64, dtype=wp.int32)


@wp.struct
class PacketNode:
    """One node in 48 bytes: its box (one ulp out), the children's centre gap (interior), (right | first slot, count)."""

    lo: wp.vec3
    hi: wp.vec3
    gap: wp.vec3  # (right lo + right hi) - (left lo + left hi): the near child is the one the tile looks at first
    link: wp.vec2i
    pad: int


@wp.func
def compact_bits(v: int) -> int:
    """Every other bit of an 8-bit value, packed: the x (or, shifted, y) of a Morton index."""
    v = v & 0x55
    v = (v | (v >> 1)) & 0x33
    return (v | (v >> 2)) & 0x0F


@wp.func
def tile_pixel(i: int, x0: int, y0: int, width: int, height: int) -> int:
    """Flat pixel of the tile's ``i``-th ray (Morton order inside the tile), -1 past the image edge."""
    x = x0 + compact_bits(i)
    y = y0 + compact_bits(i >> 1)
    if x >= width or y >= height:
        return -1
    return y * width + x


@wp.func
def min3(a: wp.vec3, b: wp.vec3) -> wp.vec3:
    return wp.vec3(fmin(a[0], b[0]), fmin(a[1], b[1]), fmin(a[2], b[2]))


@wp.func
def max3(a: wp.vec3, b: wp.vec3) -> wp.vec3:
    return wp.vec3(fmax(a[0], b[0]), fmax(a[1], b[1]), fmax(a[2], b[2]))


@wp.func
def same_signs(ilo: wp.vec3, ihi: wp.vec3) -> wp.vec3i:
    """Per axis 1 when every inverse direction of the hull has one sign (else that axis bounds nothing)."""
    return wp.vec3i(int(ilo[0] > 0.0 or ihi[0] < 0.0), int(ilo[1] > 0.0 or ihi[1] < 0.0), int(ilo[2] > 0.0 or ihi[2] < 0.0))


@wp.func
def span(lo: float, hi: float, i_lo: float, i_hi: float) -> wp.vec2:
    """(smallest entry, largest exit) along one axis over inverse directions in [i_lo, i_hi] of one sign."""
    if i_lo > 0.0:
        return wp.vec2(lo * wp.where(lo >= 0.0, i_lo, i_hi), hi * wp.where(hi >= 0.0, i_hi, i_lo))
    return wp.vec2(hi * wp.where(hi >= 0.0, i_lo, i_hi), lo * wp.where(lo >= 0.0, i_hi, i_lo))


@wp.func
def hull_misses(a: wp.vec3, b: wp.vec3, ilo: wp.vec3, ihi: wp.vec3, same: wp.vec3i, bound: float) -> bool:
    """No ray of the tile (shared origin, inverse directions in [ilo, ihi]) enters box [a, b] by ``bound``.

    ``a``, ``b`` are the box relative to the origin.  The interval products
    round the same way as the per-ray ones, so the cull is conservative.
    """
    near = float(0.0)
    far = float(T_FAR)
    if same[0] != 0:
        s = span(a[0], b[0], ilo[0], ihi[0])
        near = fmax(near, s[0])
        far = fmin(far, s[1])
    if same[1] != 0:
        s = span(a[1], b[1], ilo[1], ihi[1])
        near = fmax(near, s[0])
        far = fmin(far, s[1])
    if same[2] != 0:
        s = span(a[2], b[2], ilo[2], ihi[2])
        near = fmax(near, s[0])
        far = fmin(far, s[1])
    return near > far * SLAB_EPS or near > bound


@wp.func
def enters(a: wp.vec3, b: wp.vec3, ix: float, iy: float, iz: float, bound: float) -> bool:
    """``slab_entry(ray, lo, hi, 0, bound) < T_FAR`` for a ray from the shared origin (``a = lo - o``, ``b = hi - o``)."""
    tx0 = a[0] * ix
    tx1 = b[0] * ix
    ty0 = a[1] * iy
    ty1 = b[1] * iy
    tz0 = a[2] * iz
    tz1 = b[2] * iz
    t_near = fmax(fmax(fmin(tx0, tx1), fmin(ty0, ty1)), fmax(fmin(tz0, tz1), 0.0))
    t_far = fmin(fmin(fmax(tx0, tx1), fmax(ty0, ty1)), fmax(tz0, tz1)) * SLAB_EPS
    return t_near <= fmin(t_far, bound)


@wp.func
def axes(p: int) -> wp.vec3i:
    """The watertight axes (kx, ky, kz) packed in ``p`` as kx | ky << 2 | kz << 4."""
    return wp.vec3i(p & 3, (p >> 2) & 3, (p >> 4) & 3)


@wp.func
def permuted(q: wp.vec3, k: wp.vec3i) -> wp.vec3:
    return wp.vec3(pick(q, k[0]), pick(q, k[1]), pick(q, k[2]))


@wp.func
def in_ray_frame(q: wp.vec3, shared: wp.vec3, uni: int, p: int) -> wp.vec3:
    """Vertex ``q`` on the ray's watertight axes ``p``: the tile's ``shared`` permutation of it when every ray has that one."""
    if uni != 0:
        return shared
    return permuted(q, axes(p))


@wp.func
def watertight(A: wp.vec3, B: wp.vec3, C: wp.vec3, shx: float, shy: float, shz: float) -> wp.vec4:
    """``triangle_hit`` on vertices already relative to the origin and permuted: (t, u, v, 1) or (.., 0) on a miss.

    The same operations in the same order as ``intersect.triangle_hit``
    (double-precision edge functions on an exact zero included); the caller
    checks the interval on t.
    """
    ax = A[0] - shx * A[2]
    ay = A[1] - shy * A[2]
    bx = B[0] - shx * B[2]
    by = B[1] - shy * B[2]
    cx = C[0] - shx * C[2]
    cy = C[1] - shy * C[2]
    U = cx * by - cy * bx
    V = ax * cy - ay * cx
    W = bx * ay - by * ax
    if U == 0.0 or V == 0.0 or W == 0.0:
        U = float(wp.float64(cx) * wp.float64(by) - wp.float64(cy) * wp.float64(bx))
        V = float(wp.float64(ax) * wp.float64(cy) - wp.float64(ay) * wp.float64(cx))
        W = float(wp.float64(bx) * wp.float64(ay) - wp.float64(by) * wp.float64(ax))
    miss = wp.vec4(T_FAR, 0.0, 0.0, 0.0)
    if (U < 0.0 or V < 0.0 or W < 0.0) and (U > 0.0 or V > 0.0 or W > 0.0):
        return miss
    det = U + V + W
    if det == 0.0:
        return miss
    T = U * (shz * A[2]) + V * (shz * B[2]) + W * (shz * C[2])
    inv_det = 1.0 / det
    return wp.vec4(T * inv_det, V * inv_det, W * inv_det, 1.0)


@wp.func
def maxabs(v: wp.vec3) -> float:
    return fmax(fmax(wp.abs(v[0]), wp.abs(v[1])), wp.abs(v[2]))


@wp.func
def beyond_edge(p: wp.vec3, q: wp.vec3, r: wp.vec3, c0: wp.vec3, c1: wp.vec3, c2: wp.vec3, c3: wp.vec3) -> bool:
    """Every direction in the cone of the unit corners c0..c3 lies clearly outside the plane through the
    origin and edge pq (the triangle's third vertex r on the inside): no such ray can hit the triangle.

    "Clearly": by far more than float32 rounding of the watertight test (a margin relative to
    |p| |q|), and never for a triangle seen edge-on.
    """
    n = wp.cross(p, q)
    margin = 3.0e-5 * maxabs(p) * maxabs(q)
    side = wp.dot(n, r)
    if wp.abs(side) <= margin * maxabs(r) * 3.0:
        return False
    if side < 0.0:
        n = -n
    return wp.dot(n, c0) < -margin and wp.dot(n, c1) < -margin and wp.dot(n, c2) < -margin and wp.dot(n, c3) < -margin


@wp.func
def misses_tile(a: wp.vec3, b: wp.vec3, c: wp.vec3, c0: wp.vec3, c1: wp.vec3, c2: wp.vec3, c3: wp.vec3) -> bool:
    """No ray whose direction lies in the corners' cone can hit triangle abc (vertices relative to the eye)."""
    return beyond_edge(a, b, c, c0, c1, c2, c3) or beyond_edge(b, c, a, c0, c1, c2, c3) or beyond_edge(
        c, a, b, c0, c1, c2, c3)
