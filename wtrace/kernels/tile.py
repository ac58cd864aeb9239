"""What the camera and shadow packet kernels share: the node layout, the tile's pixels, its hull, slab and triangle tests.

A packet tile keeps its rays in local fixed-size vectors and tests boxes from
one shared origin (the eye for camera rays, the light for shadow rays), so a
box costs one subtraction per node and six multiplications per ray.  The
triangle test is ``intersect.watertight``, the one every kernel calls, on
vertices made relative to the origin and permuted onto the watertight axes
once per tile (when the tile's rays share one permutation): the same float
operations as the single-ray test, so the bits match.

Both walks are built from the steps here: ``TileRays`` (the hull and shared
axes of a tile's live rays), the stack (``stack_start``, ``pop``), the box
test at a pop (``box_search``) and the child push (``descend``).  The steps
take the tile's vectors by reference (``tile_types``) and read them with
``read``, so no step copies a vector.
"""

import functools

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


def tile_types(tile: int) -> tuple:
    """(rays per tile, float vector, int vector, and the two by reference): the types a tile side's steps use.

    The steps take the tile's vectors by reference (``wp.ref``): by value each
    call would copy them, and a step that writes them must reach the caller's.
    """
    return tile * tile, FLOATS[tile], INTS[tile], wp.ref[FLOATS[tile]], wp.ref[INTS[tile]]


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


@wp.func
def read(x: wp.ref[wp.float32]) -> wp.float32:
    """Element ``v[i]`` of a vector passed by reference, read alone.

    The packet steps take the tile's vectors by reference (by value each call
    would copy them); a plain ``v[i]`` on a reference loads the whole vector
    first, ``read(v[i])`` only its element.
    """
    return x


@wp.func
def read(x: wp.ref[wp.int32]) -> wp.int32:  # noqa: F811 (a Warp overload of the float read)
    """Element ``v[i]`` of an int vector passed by reference, read alone."""
    return x


@wp.struct
class TileRays:
    """A tile's live rays as a whole: the hull of their inverse directions, their shared axes, their mean direction."""

    ilo: wp.vec3  # per axis the smallest inverse direction of a live ray
    ihi: wp.vec3  # ... and the largest
    same: wp.vec3i  # per axis 1 when every live inverse direction has one sign (see same_signs)
    bound: float  # no live ray reaches a box further away: the hull's bound
    perm0: int  # the first live ray's watertight axes, packed
    uni: int  # 1 while every live ray has perm0
    k0: wp.vec3i  # perm0 unpacked: the axes a triangle is set up on once for the tile
    alive: int  # live rays
    dc: wp.vec3  # sum of the live rays' directions: only an order hint


@wp.func
def no_rays() -> TileRays:
    """An empty tile: no live ray, an inside-out hull."""
    rays = TileRays()
    rays.ilo = wp.vec3(T_FAR)
    rays.ihi = wp.vec3(-T_FAR)
    rays.same = wp.vec3i(0)
    rays.bound = RETIRED
    rays.perm0 = -1
    rays.uni = 1
    rays.k0 = wp.vec3i(0)
    rays.alive = 0
    rays.dc = wp.vec3(0.0)
    return rays


@wp.func
def add_ray(rays: wp.ref[TileRays], inv: wp.vec3, p: int, d: wp.vec3):
    """A live ray with inverse direction ``inv``, packed axes ``p`` and direction ``d`` joins the tile."""
    if rays.perm0 < 0:
        rays.perm0 = p
    elif p != rays.perm0:
        rays.uni = 0
    rays.ilo = min3(rays.ilo, inv)
    rays.ihi = max3(rays.ihi, inv)
    rays.alive += 1
    rays.dc = rays.dc + d


@wp.func
def close_hull(rays: wp.ref[TileRays]):
    """Every ray has joined: the hull's sign pattern and the shared axes."""
    rays.same = same_signs(rays.ilo, rays.ihi)
    rays.k0 = axes(rays.perm0)


@wp.func
def tile_corner(tl: int, width: int, tile: int) -> wp.vec2i:
    """Pixel (x, y) of the top-left corner of tile ``tl`` (tiles row-major over an image ``width`` wide)."""
    tiles_x = (width + tile - 1) // tile
    return wp.vec2i((tl % tiles_x) * tile, (tl // tiles_x) * tile)


@wp.func
def stack_start(stk_node: wp.ref[TileStack], stk_first: wp.ref[TileStack], alive: int) -> int:
    """The walk's stack pointer: the root, from ray 0 on, pushed when any ray of the tile is live."""
    if alive == 0:
        return 0
    stk_node[0] = 0
    stk_first[0] = 0
    return 1


@wp.func
def pop(stk_node: wp.ref[TileStack], stk_first: wp.ref[TileStack], sp: wp.ref[int]) -> wp.vec2i:
    """The top of the stack, taken off: (node, first active ray)."""
    top = sp - 1
    sp = top
    return wp.vec2i(read(stk_node[top]), read(stk_first[top]))


@functools.lru_cache(maxsize=None)
def descend(tile: int, count: bool):
    """The func that pushes an interior node's children (both from the found ray on), counting the visit.

    The nearer child along the tile's mean direction goes on top; with
    ``count`` the visit and the rays from the found one on are added to
    ``visits`` (interior visits, active rays summed over them).
    """

    def push_children(stk_node: wp.ref[TileStack], stk_first: wp.ref[TileStack], sp: wp.ref[int], node: int,
                      nd: PacketNode, dc: wp.vec3, found: int, visits: wp.ref[wp.vec2i]):
        if wp.static(count):
            visits[0] += 1
            visits[1] += wp.static(tile * tile) - found
        left = node + 1
        right = nd.link[0]
        if wp.dot(nd.gap, dc) >= 0.0:
            stk_node[sp] = right
            stk_node[sp + 1] = left
        else:
            stk_node[sp] = left
            stk_node[sp + 1] = right
        stk_first[sp] = found
        stk_first[sp + 1] = found
        sp += 2

    return wp.func(push_children, name=f"push_children_{tile}_{'counted' if count else 'lean'}", module="unique")


@functools.lru_cache(maxsize=None)
def box_search(tile: int, count: bool):
    """The func that tests a popped node's box once for the tile: the first ray from ``f`` on that enters it, or -1.

    First ray ``f`` alone (in a coherent tile this one test accepts the node
    for the whole tile); only when it misses the tile's hull, and only when
    the hull does not cull the box the other rays, branch-free, all at once.
    With ``count`` each box test is counted on its ray, as a leaf or an
    interior test.
    """
    TT, VF, VI, RF, RI = tile_types(tile)

    def first_entering(a: wp.vec3, b: wp.vec3, f: int, leaf: bool, rays: wp.ref[TileRays], ix: RF, iy: RF, iz: RF,
                       bnd: RF, n_node: RI, n_leaf: RI) -> int:
        bf = read(bnd[f])
        if wp.static(count):
            if bf >= 0.0:
                if leaf:
                    n_leaf[f] = read(n_leaf[f]) + 1
                else:
                    n_node[f] = read(n_node[f]) + 1
        if bf >= 0.0 and enters(a, b, read(ix[f]), read(iy[f]), read(iz[f]), bf):
            return f
        if hull_misses(a, b, rays.ilo, rays.ihi, rays.same, rays.bound):
            return -1
        m = int(TT)
        for i in range(TT):
            bi = read(bnd[i])
            live = wp.where(bi >= 0.0, 1, 0) & wp.where(i > f, 1, 0)
            hit = wp.where(enters(a, b, read(ix[i]), read(iy[i]), read(iz[i]), bi), 1, 0) & live
            m = wp.min(m, wp.where(hit != 0, i, TT))
            if wp.static(count):
                if leaf:
                    n_leaf[i] = read(n_leaf[i]) + live
                else:
                    n_node[i] = read(n_node[i]) + live
        if m < TT:
            return m
        return -1

    return wp.func(first_entering, name=f"first_entering_{tile}_{'counted' if count else 'lean'}", module="unique")
