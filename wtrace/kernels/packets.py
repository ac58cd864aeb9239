"""Tile packets: one Warp thread traces a whole screen tile of coherent rays through the BVH.

A node is visited once for the tile.  Its box is first tested against the
tile's interval hull (all origins and inverse directions as intervals): if
no ray can enter it, the tile skips it after one test.  Otherwise the rays
are tried in order from the tile's *first active ray* (the first ray that
entered the parent); the first one that enters the box becomes the child's
first active ray, so in a coherent tile one slab test accepts a box for all.
Leaves test each active ray against the leaf box, then the leaf's triangles
that survive a tile-level cull (the triangle's box against the hull).

Every cull is conservative (interval bounds are computed with the same
rounded operations as the per-ray tests, which rounding keeps in order), and
triangles are kept by the same (t, id) rule as the single-ray loop, so every
ray gets exactly the hit ``trace()`` gives it.

Counters are the work spent on each ray: ``nodes`` interior box tests with
that ray (from first-active searches), ``leaves`` its leaf box tests, and
``tests`` its triangle tests.  Per tile, ``visits`` counts interior nodes the
packet visited and ``active`` the sum over those visits of the rays from the
first active one on: ``active / visits`` is the packet's width in use.

Variants (tile size, camera-generated or loaded rays, closest or any hit,
PET, occlusion cache) are compiled separately with ``wp.static``.
"""

import functools

import warp as wp

from .camera import PinholeCamera, camera_direction
from .intersect import SLAB_EPS, fmax, fmin, make_ray, safe_inverse, slab_entry, triangle_hit
from .traverse import empty_hit, rounding_slack, test_triangle, widen
from .types import MISS, T_FAR, BvhArrays, ChildBoxes, NodeStack, Ray

wp.config.enable_backward = False

#: Tiles a Warp thread traces in a row, carrying its occluder cache along (a
#: fixed number, so counters do not depend on how many threads share the work).
TILES_PER_STRAND = 16
#: Occluders remembered per strand of tiles for one light.
OCC_SLOTS = 4
OccCache = wp.types.vector(length=4, dtype=wp.int32)
#: Tile sizes compiled (rays per side).
TILE_SIZES = (4, 8, 16)
#: Light-side hulls reach s = 1 (the shadow ray's start) with room for rounding.
LIGHT_S_MAX = wp.constant(1.00001)
#: Growth of boxes tested against a light-side hull, relative to the scene's scale:
#: far above the ulp-level gap between a shadow ray and the segment from its light.
LIGHT_PAD_REL = 1.0e-5
#: Margin on the slack of camera rays for |dir| a few ulps off 1.
CAMERA_SLACK = wp.constant(1.001)
#: A ray that takes no further part in the packet (invalid, or blocked).
RETIRED = wp.constant(-1.0)


@wp.struct
class TileHull:
    """Interval hull of a tile's rays: every origin in [org_lo, org_hi], every inverse direction in [inv_lo, inv_hi]."""

    org_lo: wp.vec3
    org_hi: wp.vec3
    inv_lo: wp.vec3
    inv_hi: wp.vec3
    # Per axis 1 when all inverse directions share a sign (else that axis gives no bound).
    same_x: int
    same_y: int
    same_z: int
    bound: float  # largest box bound of any ray of the tile
    pad: float  # boxes are grown by this much before the test (light-side hulls)


@wp.func
def empty_hull() -> TileHull:
    h = TileHull()
    h.org_lo = wp.vec3(T_FAR)
    h.org_hi = wp.vec3(-T_FAR)
    h.inv_lo = wp.vec3(T_FAR)
    h.inv_hi = wp.vec3(-T_FAR)
    h.bound = RETIRED
    h.pad = 0.0
    return h


@wp.func
def vmin(a: wp.vec3, b: wp.vec3) -> wp.vec3:
    return wp.vec3(fmin(a[0], b[0]), fmin(a[1], b[1]), fmin(a[2], b[2]))


@wp.func
def vmax(a: wp.vec3, b: wp.vec3) -> wp.vec3:
    return wp.vec3(fmax(a[0], b[0]), fmax(a[1], b[1]), fmax(a[2], b[2]))


@wp.func
def grow_hull(h: TileHull, ray: Ray, bound: float) -> TileHull:
    h.org_lo = vmin(h.org_lo, ray.org)
    h.org_hi = vmax(h.org_hi, ray.org)
    h.inv_lo = vmin(h.inv_lo, ray.inv_dir)
    h.inv_hi = vmax(h.inv_hi, ray.inv_dir)
    h.bound = fmax(h.bound, bound)
    return h


@wp.func
def grow_light_hull(h: TileHull, light: wp.vec3, start: wp.vec3) -> TileHull:
    """Add the segment from ``light`` back to a shadow ray's start (parameter s in [0, 1])."""
    d = start - light
    inv = wp.vec3(safe_inverse(d[0]), safe_inverse(d[1]), safe_inverse(d[2]))
    h.org_lo = light
    h.org_hi = light
    h.inv_lo = vmin(h.inv_lo, inv)
    h.inv_hi = vmax(h.inv_hi, inv)
    h.bound = LIGHT_S_MAX
    return h


@wp.func
def close_hull(h: TileHull) -> TileHull:
    h.same_x = int(h.inv_lo[0] > 0.0 or h.inv_hi[0] < 0.0)
    h.same_y = int(h.inv_lo[1] > 0.0 or h.inv_hi[1] < 0.0)
    h.same_z = int(h.inv_lo[2] > 0.0 or h.inv_hi[2] < 0.0)
    return h


@wp.func
def axis_span(lo: float, hi: float, o_lo: float, o_hi: float, i_lo: float, i_hi: float, same: int) -> wp.vec2:
    """(smallest entry, largest exit) along one axis over every ray of the hull."""
    if same == 0:
        return wp.vec2(-T_FAR, T_FAR)
    a = lo - o_hi  # smallest lo - origin
    b = hi - o_lo  # largest hi - origin
    if i_lo > 0.0:
        return wp.vec2(a * wp.where(a >= 0.0, i_lo, i_hi), b * wp.where(b >= 0.0, i_hi, i_lo))
    return wp.vec2(b * wp.where(b >= 0.0, i_lo, i_hi), a * wp.where(a >= 0.0, i_hi, i_lo))


@wp.func
def hull_misses(h: TileHull, lo: wp.vec3, hi: wp.vec3, t_min: float) -> bool:
    """True when no ray of the hull can enter box [lo, hi] within its bound."""
    lo = lo - wp.vec3(h.pad)
    hi = hi + wp.vec3(h.pad)
    x = axis_span(lo[0], hi[0], h.org_lo[0], h.org_hi[0], h.inv_lo[0], h.inv_hi[0], h.same_x)
    y = axis_span(lo[1], hi[1], h.org_lo[1], h.org_hi[1], h.inv_lo[1], h.inv_hi[1], h.same_y)
    z = axis_span(lo[2], hi[2], h.org_lo[2], h.org_hi[2], h.inv_lo[2], h.inv_hi[2], h.same_z)
    near = fmax(fmax(x[0], y[0]), fmax(z[0], t_min))
    far = fmin(fmin(x[1], y[1]), z[1]) * SLAB_EPS
    return near > far or near > h.bound


@wp.func
def slab_shared(a: wp.vec3, b: wp.vec3, inv: wp.vec3, t_min: float, t_max: float) -> bool:
    """``slab_entry(...) < T_FAR`` for a ray from the tile's shared origin, ``a = lo - org``, ``b = hi - org``."""
    tx0 = a[0] * inv[0]
    tx1 = b[0] * inv[0]
    ty0 = a[1] * inv[1]
    ty1 = b[1] * inv[1]
    tz0 = a[2] * inv[2]
    tz1 = b[2] * inv[2]
    t_near = fmax(fmax(fmin(tx0, tx1), fmin(ty0, ty1)), fmax(fmin(tz0, tz1), t_min))
    t_far = fmin(fmin(fmax(tx0, tx1), fmax(ty0, ty1)), fmax(tz0, tz1)) * SLAB_EPS
    return t_near <= fmin(t_far, t_max)


@wp.func
def triangle_box_lo(a: wp.vec3, b: wp.vec3, c: wp.vec3) -> wp.vec3:
    return vmin(vmin(a, b), c)


@wp.func
def triangle_box_hi(a: wp.vec3, b: wp.vec3, c: wp.vec3) -> wp.vec3:
    return vmax(vmax(a, b), c)


@wp.func
def compact_bits(v: int) -> int:
    """Every other bit of an 8-bit value, packed: the x (or, shifted, y) of a Morton index."""
    v = v & 0x55
    v = (v | (v >> 1)) & 0x33
    return (v | (v >> 2)) & 0x0F


@wp.func
def tile_pixel(i: int, x0: int, y0: int, nx: int, ny: int, width: int) -> int:
    """Flat pixel of the tile's ``i``-th ray (Morton order inside the tile), -1 past the image edge."""
    tx = compact_bits(i)
    ty = compact_bits(i >> 1)
    if tx >= nx or ty >= ny:
        return -1
    return (y0 + ty) * width + x0 + tx


@wp.func
def near_first(boxes: ChildBoxes, d: wp.vec3) -> bool:
    """True when the left child lies first along the tile's direction."""
    gap = (boxes[2] + boxes[3]) - (boxes[0] + boxes[1])
    return wp.dot(gap, d) >= 0.0


@wp.func
def first_active(
    rays: wp.array(dtype=Ray),
    bound: wp.array(dtype=float),
    work: wp.array(dtype=wp.vec3i),
    base: int,
    start: int,
    n: int,
    lo: wp.vec3,
    hi: wp.vec3,
) -> int:
    """The first ray from ``start`` on that enters box [lo, hi] within its bound, or -1."""
    for i in range(start, n):
        b = bound[base + i]
        if b >= 0.0:
            work[base + i] = work[base + i] + wp.vec3i(1, 0, 0)
            if slab_entry(rays[base + i], lo, hi, 0.0, b) < T_FAR:
                return i
    return -1


@wp.func
def first_active_shared(
    inv: wp.array(dtype=wp.vec3),
    bound: wp.array(dtype=float),
    work: wp.array(dtype=wp.vec3i),
    base: int,
    start: int,
    n: int,
    a: wp.vec3,
    b: wp.vec3,
) -> int:
    """``first_active`` for rays sharing one origin (camera tiles): ``a = lo - org``, ``b = hi - org``."""
    for i in range(start, n):
        bd = bound[base + i]
        if bd >= 0.0:
            work[base + i] = work[base + i] + wp.vec3i(1, 0, 0)
            if slab_shared(a, b, inv[base + i], 0.0, bd):
                return i
    return -1


@functools.lru_cache(maxsize=None)
def packet_kernel(tile: int, camera: bool, any_hit: bool, pet: bool, occ: bool, light_hull: bool):
    """The packet kernel for one variant (compiled once per variant).

    ``camera``: rays made in the kernel from a ``PinholeCamera`` (else loaded
    per pixel); ``any_hit``: stop each ray at its first blocker; ``pet``:
    cull boxes beyond each ray's hit; ``occ``: test the strand's last
    blockers first; ``light_hull``: cull with the hull of the segments back
    to a shared light (shadow rays).
    """
    TT = tile * tile
    TPS = TILES_PER_STRAND

    @wp.func
    def find(rays: wp.array(dtype=Ray), inv: wp.array(dtype=wp.vec3), bound: wp.array(dtype=float),
             work: wp.array(dtype=wp.vec3i), base: int, start: int, n: int, lo: wp.vec3, hi: wp.vec3,
             eye: wp.vec3) -> int:
        """The first active ray of box [lo, hi] from ``start`` on, or -1 (camera tiles share the eye)."""
        if wp.static(camera):
            return first_active_shared(inv, bound, work, base, start, n, lo - eye, hi - eye)
        return first_active(rays, bound, work, base, start, n, lo, hi)

    def kernel(
        # In:
        bvh: BvhArrays,
        node_lo: wp.array(dtype=wp.vec3),
        node_hi: wp.array(dtype=wp.vec3),
        cam: PinholeCamera,  # camera rays (camera variant)
        origins: wp.array(dtype=wp.vec3),  # loaded rays, row-major pixels (other variants)
        directions: wp.array(dtype=wp.vec3),
        t_max: wp.array(dtype=float),
        light: wp.vec3,  # shared end point of shadow rays (light-hull variant)
        pad: float,  # box growth for the light-side hull
        width: int,
        height: int,
        first_strand: int,  # this launch runs strands first, first + stride, ...
        strand_stride: int,
        # Scratch (TT entries per Warp thread):
        rays: wp.array(dtype=Ray),
        best: wp.array(dtype=float),  # current closest t
        slot: wp.array(dtype=wp.int32),
        bound: wp.array(dtype=float),  # box bound, RETIRED when the ray is done
        slack: wp.array(dtype=float),
        work: wp.array(dtype=wp.vec3i),
        inv: wp.array(dtype=wp.vec3),
        best_uv: wp.array(dtype=wp.vec2),  # u, v of the current closest hit
        # Out (per pixel, row-major):
        t_out: wp.array(dtype=float),
        slot_out: wp.array(dtype=wp.int32),
        u_out: wp.array(dtype=float),
        v_out: wp.array(dtype=float),
        work_out: wp.array(dtype=wp.vec3i),
        cached_out: wp.array(dtype=wp.int32),
        # Out (per tile): interior visits, sum of active rays over visits
        tile_out: wp.array(dtype=wp.vec2i),
    ):
        tid = wp.tid()
        strand = first_strand + tid * strand_stride
        base = tid * TT
        tiles_x = (width + tile - 1) // tile
        n_tiles = tiles_x * ((height + tile - 1) // tile)
        t_start = strand * TPS
        t_end = wp.min(t_start + TPS, n_tiles)
        cache = OccCache(MISS, MISS, MISS, MISS)
        cam_eps = float(0.0)
        if wp.static(camera):
            # Every camera ray starts at the eye with |dir| = 1 (to float32 rounding): one slack for all.
            cam_eps = rounding_slack(make_ray(cam.eye, wp.vec3(1.0, 0.0, 0.0)), bvh.root_lo, bvh.root_hi) * CAMERA_SLACK
        empty = bvh.tri_a.shape[0] == 0
        for tl in range(t_start, t_end):
            x0 = (tl % tiles_x) * tile
            y0 = (tl // tiles_x) * tile
            nx = wp.min(tile, width - x0)
            ny = wp.min(tile, height - y0)
            n = TT  # Morton order inside the tile; rays past the image edge retire at once

            # Set-up: rays, bounds, the tile's hull.
            hull = empty_hull()
            alive = int(0)
            for i in range(n):
                px = tile_pixel(i, x0, y0, nx, ny, width)
                tmax = float(T_FAR)
                ray = Ray()
                if px < 0:
                    ray = make_ray(wp.vec3(0.0), wp.vec3(0.0))  # past the edge: an invalid ray
                elif wp.static(camera):
                    ray = make_ray(cam.eye, camera_direction(cam, px % width, px // width))
                else:
                    ray = make_ray(origins[px], directions[px])
                    tmax = t_max[px]
                rays[base + i] = ray
                inv[base + i] = ray.inv_dir
                eps = cam_eps
                if wp.static(not camera):
                    eps = rounding_slack(ray, bvh.root_lo, bvh.root_hi)
                slack[base + i] = eps
                best[base + i] = tmax
                slot[base + i] = MISS
                work[base + i] = wp.vec3i(0, 0, 0)
                b = widen(tmax, eps)
                if ray.valid == 0 or empty or not (tmax > 0.0):
                    b = RETIRED
                else:
                    alive += 1
                    if wp.static(light_hull):
                        hull = grow_light_hull(hull, light, ray.org)
                    else:
                        hull = grow_hull(hull, ray, b)
                bound[base + i] = b
                if px >= 0:
                    cached_out[px] = 0
            hull = close_hull(hull)
            if wp.static(light_hull):
                hull.pad = pad
            d_rep = rays[base + n // 2].dir

            # Occlusion cache: the strand's last blockers, culled by the hull first.
            if wp.static(occ):
                for c in range(OCC_SLOTS):
                    s = cache[c]
                    if s >= 0 and alive > 0:
                        a = bvh.tri_a[s]
                        bb = bvh.tri_b[s]
                        cc = bvh.tri_c[s]
                        if not hull_misses(hull, triangle_box_lo(a, bb, cc), triangle_box_hi(a, bb, cc), 0.0):
                            for i in range(n):
                                if bound[base + i] >= 0.0:
                                    work[base + i] = work[base + i] + wp.vec3i(0, 0, 1)
                                    r = triangle_hit(rays[base + i], a, bb, cc, 0.0, best[base + i])
                                    if r[0] < T_FAR:
                                        slot[base + i] = s
                                        bound[base + i] = RETIRED
                                        cached_out[tile_pixel(i, x0, y0, nx, ny, width)] = 1
                                        alive -= 1

            # Traversal.
            visits = int(0)
            active = int(0)
            unhit = alive
            stale = int(0)
            node_stack = NodeStack()
            first_stack = NodeStack()
            sp = int(0)
            node = int(-1)
            first = int(0)
            if alive > 0 and not hull_misses(hull, bvh.root_lo, bvh.root_hi, 0.0):
                first = find(rays, inv, bound, work, base, 0, n, bvh.root_lo, bvh.root_hi, cam.eye)
                node = wp.where(first >= 0, 0, -1)
            while node >= 0:
                link = bvh.node_link[node]
                count = link[1]
                if count > 0:
                    # Leaf: cull its triangles against the hull, then test each active ray.
                    keep = int(0)
                    for j in range(wp.min(count, 31)):
                        sl = link[0] + j
                        a = bvh.tri_a[sl]
                        bb = bvh.tri_b[sl]
                        cc = bvh.tri_c[sl]
                        if not hull_misses(hull, triangle_box_lo(a, bb, cc), triangle_box_hi(a, bb, cc), 0.0):
                            keep = keep | (1 << j)
                    if count > 31:
                        keep = keep | (1 << 31)  # slots past 31: always tested
                    if keep != 0:
                        lo = node_lo[node]
                        hi = node_hi[node]
                        for i in range(first, n):
                            b = bound[base + i]
                            if b < 0.0:
                                continue
                            w = work[base + i] + wp.vec3i(0, 1, 0)
                            enters = bool(False)
                            if wp.static(camera):
                                enters = slab_shared(lo - cam.eye, hi - cam.eye, inv[base + i], 0.0, b)
                            else:
                                enters = slab_entry(rays[base + i], lo, hi, 0.0, b) < T_FAR
                            if enters:
                                ray = rays[base + i]
                                h = empty_hit(best[base + i])
                                h.slot = slot[base + i]
                                for j in range(count):
                                    if ((keep >> wp.min(j, 31)) & 1) != 0:
                                        h = test_triangle(bvh, ray, link[0] + j, 0.0, h)
                                w = w + wp.vec3i(0, 0, h.tests)
                                if h.slot != slot[base + i]:
                                    if slot[base + i] < 0:
                                        unhit -= 1
                                    slot[base + i] = h.slot
                                    best[base + i] = h.t
                                    best_uv[base + i] = wp.vec2(h.u, h.v)
                                    if wp.static(any_hit):
                                        bound[base + i] = RETIRED
                                        alive -= 1
                                    elif wp.static(pet):
                                        if b >= hull.bound:
                                            stale = 1
                                        bound[base + i] = widen(h.t, slack[base + i])
                            work[base + i] = w
                        # The hull's bound only matters once every ray has a hit; then
                        # re-take the maximum when the ray that set it moved closer.
                        if wp.static(pet and not any_hit):
                            if stale != 0 and unhit == 0:
                                stale = 0
                                nb = float(RETIRED)
                                for i in range(n):
                                    nb = fmax(nb, bound[base + i])
                                hull.bound = nb
                    if wp.static(any_hit):
                        if alive == 0:
                            break
                    node = -1
                else:
                    # Interior: each child's first active ray; nearer child next, the other pushed.
                    visits += 1
                    active += n - first
                    boxes = bvh.child_box[node]
                    f_left = int(-1)
                    f_right = int(-1)
                    if not hull_misses(hull, boxes[0], boxes[1], 0.0):
                        f_left = find(rays, inv, bound, work, base, first, n, boxes[0], boxes[1], cam.eye)
                    if not hull_misses(hull, boxes[2], boxes[3], 0.0):
                        f_right = find(rays, inv, bound, work, base, first, n, boxes[2], boxes[3], cam.eye)
                    left = node + 1
                    right = link[0]
                    node = -1
                    if f_left >= 0 and f_right >= 0:
                        if near_first(boxes, d_rep):
                            node_stack[sp] = right
                            first_stack[sp] = f_right
                            node = left
                            first = f_left
                        else:
                            node_stack[sp] = left
                            first_stack[sp] = f_left
                            node = right
                            first = f_right
                        sp += 1
                    elif f_left >= 0:
                        node = left
                        first = f_left
                    elif f_right >= 0:
                        node = right
                        first = f_right
                # Pop; re-check the node's box with the bounds as they are now.
                while node < 0 and sp > 0:
                    sp -= 1
                    cand = node_stack[sp]
                    f = first_stack[sp]
                    if wp.static(pet or any_hit):
                        if hull_misses(hull, node_lo[cand], node_hi[cand], 0.0):
                            f = -1
                        else:
                            f = find(rays, inv, bound, work, base, f, n, node_lo[cand], node_hi[cand], cam.eye)
                    if f >= 0:
                        node = cand
                        first = f

            # Results, and this tile's blockers into the cache.
            for i in range(n):
                px = tile_pixel(i, x0, y0, nx, ny, width)
                if px < 0:
                    continue
                s = slot[base + i]
                t = float(T_FAR)
                u = float(0.0)
                v = float(0.0)
                if s >= 0:
                    t = best[base + i]
                    if wp.static(not any_hit):
                        uv = best_uv[base + i]
                        u = uv[0]
                        v = uv[1]
                    if wp.static(occ):
                        if s != cache[0] and s != cache[1] and s != cache[2] and s != cache[3]:
                            cache[3] = cache[2]
                            cache[2] = cache[1]
                            cache[1] = cache[0]
                            cache[0] = s
                t_out[px] = t
                slot_out[px] = s
                u_out[px] = u
                v_out[px] = v
                work_out[px] = work[base + i]
            tile_out[tl] = wp.vec2i(visits, active)

    kernel.__name__ = f"packet_{tile}_{'camera' if camera else 'rays'}_{'any' if any_hit else 'closest'}_{int(pet)}{int(occ)}{int(light_hull)}"
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")
