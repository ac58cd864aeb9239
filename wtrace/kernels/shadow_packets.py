"""Shadow packets: one Warp thread traces strands of ``tile x tile`` blocks of shadow rays toward one point light (any hit).

Every ray of a tile ends at the light, so boxes are tested from the light as
the tile's shared origin: along the segment light -> ray start (s in
[0, LIGHT_S_MAX]), with boxes grown by a pad far above the ulp-level gap
between the float ray and that segment, so the cull stays conservative.
The walk is the camera packets' (a node's box tested once at its pop: the
first active ray, the hull, then the rest).  At a leaf the rays that enter
its box are compacted into a list (few rays of a shadow tile enter a leaf),
and each triangle is tested on the original ray with ``intersect.watertight``
over ``in_interval(t, 0, t_max)``.  A ray retires at its first blocker and
the tile stops when every ray has.

With ``occ`` the strand's last blockers (up to four distinct triangles, from
the previous tiles) are tested on every ray of a tile before its walk.

The kernel is the strand's loop over tiles and the walk; its steps are
funcs: ray set-up (with the renderer's hand-back), the OCC pre-pass, the box
search and child push (``tile.py``, shared with the camera walk), the leaf
visit, one ray's blocker test, the result write.

Counters (``count`` variant) per ray: ``nodes`` box tests of interior
nodes, ``leaves`` of leaves, ``tests`` triangle tests (cache tests
included); per tile, interior visits and active rays summed over them.
"""

import functools

import warp as wp

from .intersect import MISSED, REFINE, in_interval, make_ray, pick, refine, safe_inverse, watertight
from .render import HANDED_BACK, PrimaryHits, primary_shadow_ray
from .tile import (RETIRED, PacketNode, TileRays, TileStack, add_ray, axes, box_search, close_hull, descend,
                   enters, hull_misses, in_ray_frame, max3, min3, no_rays, permuted, pop, read, stack_start,
                   tile_corner, tile_pixel, tile_types)
from .types import MISS, BvhArrays


#: Tiles a Warp thread traces in a row, carrying its occluder cache along (a
#: fixed number, so counters do not depend on how many threads share the work).
TILES_PER_STRAND = 16
#: Light-side segments reach s = 1 (the shadow ray's start) with room for rounding.
LIGHT_S_MAX = wp.constant(1.00001)
#: Growth of boxes tested from the light, relative to the scene's scale.
LIGHT_PAD_REL = 1.0e-5
#: The renderer's shadow pass hands a tile back to single rays when fewer than 1 / SPARSE of
#: its rays are live (measured: so sparse a tile costs a packet more than it shares).
SPARSE = 4
OccCache = wp.types.vector(length=4, dtype=wp.int32)


@wp.func
def blocks(A: wp.vec3, B: wp.vec3, C: wp.vec3, po: wp.vec3, sh: wp.vec3, t_max: float) -> wp.vec4:
    """Permuted vertices block the ray from permuted origin ``po`` by ``t_max``: :func:`watertight`'s answer
    (a REFINE hit is left to the caller)."""
    return watertight(A - po, B - po, C - po, sh, 0.0, t_max)


@wp.func
def remember(cache: OccCache, s: int) -> OccCache:
    """``cache`` with blocker ``s`` in front, unless it holds it already (oldest dropped)."""
    if s < 0 or s == cache[0] or s == cache[1] or s == cache[2] or s == cache[3]:
        return cache
    return OccCache(s, cache[0], cache[1], cache[2])


def variant(occ: bool, count: bool, from_hits: bool) -> str:
    return f"{'occ' if occ else 'plain'}_{'counted' if count else 'lean'}{'_from_hits' if from_hits else ''}"


@functools.lru_cache(maxsize=None)
def shadow_setup(tile: int, from_hits: bool):
    """The func that sets a tile's shadow rays up; the tile's hull of their light-side inverse directions.

    Per ray: the light-side inverse direction (box tests from the light),
    the permuted origin, shear and axes (triangle tests), ``t_max``.  A pixel
    without a ray is retired.  With ``from_hits`` each ray is made from the
    pixel's primary hit, and a tile with too few rays for a packet to pay
    hands them back to the render kernel (``HANDED_BACK``), traced one at a time.
    """
    TT, VF, VI, RF, RI = tile_types(tile)

    def set_up_rays(bvh: BvhArrays, origins: wp.array(dtype=wp.vec3), directions: wp.array(dtype=wp.vec3),
                    t_max: wp.array(dtype=float), hits: PrimaryHits, light: wp.vec3, width: int, height: int,
                    corner: wp.vec2i, ix: RF, iy: RF, iz: RF, pox: RF, poy: RF, poz: RF, pdx: RF, pdy: RF, pdz: RF, sx: RF, sy: RF, sz: RF,
                    tm: RF, bnd: RF, perm: RI, slot: RI) -> TileRays:
        rays = no_rays()
        empty = bvh.tri_a.shape[0] == 0
        for i in range(TT):
            slot[i] = MISS
            bnd[i] = RETIRED
            px = tile_pixel(i, corner[0], corner[1], width, height)
            if px >= 0 and not empty:
                o = wp.vec3(0.0)
                dd = wp.vec3(0.0)
                tmax = float(0.0)
                if wp.static(from_hits):
                    sr = primary_shadow_ray(bvh, hits, light, px)
                    if sr.ok != 0:
                        o = sr.org
                        dd = sr.dir
                        tmax = sr.t_max
                else:
                    o = origins[px]
                    dd = directions[px]
                    tmax = t_max[px]
                ray = make_ray(o, dd)
                if ray.valid != 0 and tmax > 0.0:
                    D = o - light
                    inv = wp.vec3(safe_inverse(D[0]), safe_inverse(D[1]), safe_inverse(D[2]))
                    ix[i] = inv[0]
                    iy[i] = inv[1]
                    iz[i] = inv[2]
                    p = ray.kx | (ray.ky << 2) | (ray.kz << 4)
                    perm[i] = p
                    pox[i] = pick(o, ray.kx)
                    poy[i] = pick(o, ray.ky)
                    poz[i] = pick(o, ray.kz)
                    pdx[i] = pick(ray.dir, ray.kx)
                    pdy[i] = pick(ray.dir, ray.ky)
                    pdz[i] = pick(ray.dir, ray.kz)
                    sx[i] = ray.shear[0]
                    sy[i] = ray.shear[1]
                    sz[i] = ray.shear[2]
                    tm[i] = tmax
                    bnd[i] = LIGHT_S_MAX
                    add_ray(rays, inv, p, D)  # D, light -> start: the order hint
        if wp.static(from_hits):
            if rays.alive * wp.static(SPARSE) < TT:
                for i in range(TT):
                    if read(bnd[i]) >= 0.0:
                        slot[i] = HANDED_BACK
                        bnd[i] = RETIRED
                rays.alive = 0
        rays.bound = LIGHT_S_MAX  # every ray ends at the light
        close_hull(rays)
        return rays

    return wp.func(set_up_rays, name=f"shadow_set_up_rays_{tile}{'_from_hits' if from_hits else ''}",
                   module="unique")


@functools.lru_cache(maxsize=None)
def shadow_block(tile: int, count: bool):
    """The func that tests triangle slot ``s`` (its vertices set up once for the tile) on ray ``i``.

    A retired ray is not tested; a blocked one keeps ``s`` and retires.
    Returns 1 when the ray was blocked here.
    """
    TT, VF, VI, RF, RI = tile_types(tile)

    def block_ray(i: int, s: int, va: wp.vec3, vb: wp.vec3, vc: wp.vec3, pa: wp.vec3, pb: wp.vec3, pc: wp.vec3,
                  rays: wp.ref[TileRays], pox: RF, poy: RF, poz: RF, pdx: RF, pdy: RF, pdz: RF, sx: RF, sy: RF, sz: RF, tm: RF, perm: RI,
                  bnd: RF, slot: RI, n_tri: RI) -> int:
        if read(bnd[i]) < 0.0:
            return 0
        if wp.static(count):
            n_tri[i] = read(n_tri[i]) + 1
        p = read(perm[i])
        A = in_ray_frame(va, pa, rays.uni, p)
        B = in_ray_frame(vb, pb, rays.uni, p)
        C = in_ray_frame(vc, pc, rays.uni, p)
        po = wp.vec3(read(pox[i]), read(poy[i]), read(poz[i]))
        r = blocks(A, B, C, po, wp.vec3(read(sx[i]), read(sy[i]), read(sz[i])), read(tm[i]))
        if r[3] == REFINE:
            r = refine(r, va, vb, vc, po, wp.vec3(read(pdx[i]), read(pdy[i]), read(pdz[i])), axes(p))
            if not in_interval(r[0], 0.0, read(tm[i])):
                return 0
        elif r[3] == MISSED:
            return 0
        slot[i] = s
        bnd[i] = RETIRED
        rays.alive -= 1
        return 1

    return wp.func(block_ray, name=f"shadow_block_ray_{tile}_{'counted' if count else 'lean'}", module="unique")


@functools.lru_cache(maxsize=None)
def shadow_cache(tile: int, count: bool):
    """The func of the OCC pre-pass: the strand's last blockers, on every live ray whose hull may reach them."""
    TT, VF, VI, RF, RI = tile_types(tile)
    block_ray = shadow_block(tile, count)

    def test_cache(cache: OccCache, bvh: BvhArrays, light: wp.vec3, grow: wp.vec3, rays: wp.ref[TileRays], pox: RF,
                   poy: RF, poz: RF, pdx: RF, pdy: RF, pdz: RF, sx: RF, sy: RF, sz: RF, tm: RF, perm: RI, bnd: RF, slot: RI, hit_by_cache: RI,
                   n_tri: RI):
        for c in range(4):
            s = cache[c]
            if s >= 0 and rays.alive > 0:
                va = bvh.tri_a[s]
                vb = bvh.tri_b[s]
                vc = bvh.tri_c[s]
                lo = min3(min3(va, vb), vc) - light - grow
                hi = max3(max3(va, vb), vc) - light + grow
                if not hull_misses(lo, hi, rays.ilo, rays.ihi, rays.same, LIGHT_S_MAX):
                    pa = permuted(va, rays.k0)
                    pb = permuted(vb, rays.k0)
                    pc = permuted(vc, rays.k0)
                    for i in range(TT):
                        if block_ray(i, s, va, vb, vc, pa, pb, pc, rays, pox, poy, poz, pdx, pdy, pdz, sx, sy, sz, tm, perm, bnd,
                                     slot, n_tri) != 0:
                            hit_by_cache[i] = 1

    return wp.func(test_cache, name=f"shadow_test_cache_{tile}_{'counted' if count else 'lean'}", module="unique")


@functools.lru_cache(maxsize=None)
def shadow_leaf(tile: int, count: bool):
    """The func that visits a leaf the walk reached with ray ``found``.

    A branch-free mask of the rays entering its box, compacted into a list
    (few rays of a shadow tile enter a leaf), then each triangle, set up
    once for the tile, against the listed rays still live.
    """
    TT, VF, VI, RF, RI = tile_types(tile)
    block_ray = shadow_block(tile, count)

    def visit_leaf(bvh: BvhArrays, a: wp.vec3, b: wp.vec3, link: wp.vec2i, found: int, rays: wp.ref[TileRays], ix: RF,
                   iy: RF, iz: RF, pox: RF, poy: RF, poz: RF, pdx: RF, pdy: RF, pdz: RF, sx: RF, sy: RF, sz: RF, tm: RF, perm: RI, bnd: RF,
                   slot: RI, n_leaf: RI, n_tri: RI):
        enter = VI()
        for i in range(TT):
            bi = read(bnd[i])
            live = wp.where(bi >= 0.0, 1, 0) & wp.where(i > found, 1, 0)
            enter[i] = wp.where(enters(a, b, read(ix[i]), read(iy[i]), read(iz[i]), bi), 1, 0) & live
            if wp.static(count):
                n_leaf[i] = read(n_leaf[i]) + live
        enter[found] = 1
        listed = VI()
        m = int(0)
        for i in range(found, TT):
            listed[m] = i
            m += enter[i]
        for j in range(link[1]):
            s = link[0] + j
            va = bvh.tri_a[s]
            vb = bvh.tri_b[s]
            vc = bvh.tri_c[s]
            pa = permuted(va, rays.k0)
            pb = permuted(vb, rays.k0)
            pc = permuted(vc, rays.k0)
            for q in range(m):
                block_ray(listed[q], s, va, vb, vc, pa, pb, pc, rays, pox, poy, poz, pdx, pdy, pdz, sx, sy, sz, tm, perm, bnd, slot,
                          n_tri)

    return wp.func(visit_leaf, name=f"shadow_visit_leaf_{tile}_{'counted' if count else 'lean'}", module="unique")


@functools.lru_cache(maxsize=None)
def shadow_results(tile: int, occ: bool, count: bool):
    """The func that writes a tile's blockers (with ``count`` its counters too); returns the strand's cache after it."""
    TT, VF, VI, RF, RI = tile_types(tile)

    def write_blockers(cache: OccCache, width: int, height: int, corner: wp.vec2i, slot: RI, hit_by_cache: RI,
                       n_node: RI, n_leaf: RI, n_tri: RI, slot_out: wp.array(dtype=wp.int32),
                       cached_out: wp.array(dtype=wp.int32), work_out: wp.array(dtype=wp.vec3i)) -> OccCache:
        kept = cache
        for i in range(TT):
            s = read(slot[i])
            if wp.static(occ):
                kept = remember(kept, s)
            px = tile_pixel(i, corner[0], corner[1], width, height)
            if px >= 0:
                slot_out[px] = s
                cached_out[px] = read(hit_by_cache[i])
                if wp.static(count):
                    work_out[px] = wp.vec3i(read(n_node[i]), read(n_leaf[i]), read(n_tri[i]))
        return kept

    return wp.func(write_blockers, name=f"shadow_write_blockers_{tile}_{variant(occ, count, False)}",
                   module="unique")


@functools.lru_cache(maxsize=None)
def shadow_kernel(tile: int, occ: bool, count: bool, from_hits: bool = False):
    """The shadow-packet kernel for one tile side, with or without the occluder cache and counters.

    ``from_hits``: each pixel's shadow ray is made in the kernel from the
    primary hit (the renderer's own rule, ``render.primary_shadow_ray``)
    instead of being loaded from ``origins``, ``directions``, ``t_max``.
    """
    TT, VF, VI, RF, RI = tile_types(tile)
    set_up_rays, test_cache = shadow_setup(tile, from_hits), shadow_cache(tile, count)
    first_entering, push_children = box_search(tile, count), descend(tile, count)
    visit_leaf, write_blockers = shadow_leaf(tile, count), shadow_results(tile, occ, count)

    def kernel(
        # In:
        nodes: wp.array(dtype=PacketNode),
        bvh: BvhArrays,
        origins: wp.array(dtype=wp.vec3),  # per pixel, row-major; a non-finite row sends no ray
        directions: wp.array(dtype=wp.vec3),
        t_max: wp.array(dtype=float),
        hits: PrimaryHits,  # the from_hits variant's source of rays
        light: wp.vec3,  # where every ray ends
        pad: float,  # box growth for tests from the light
        width: int,
        height: int,
        first_strand: int,  # this launch traces strands first, first + stride, ...
        strand_stride: int,
        # Out (per pixel): blocker's leaf slot or -1, answered by the cache; work only with counters
        slot_out: wp.array(dtype=wp.int32),
        cached_out: wp.array(dtype=wp.int32),
        work_out: wp.array(dtype=wp.vec3i),
        # Out (per tile, with counters): interior visits, active rays summed over visits
        tile_out: wp.array(dtype=wp.vec2i),
    ):
        strand = first_strand + wp.tid() * strand_stride
        tiles_x = (width + wp.static(tile - 1)) // wp.static(tile)
        n_tiles = tiles_x * ((height + wp.static(tile - 1)) // wp.static(tile))
        t_end = wp.min((strand + 1) * wp.static(TILES_PER_STRAND), n_tiles)
        cache = OccCache(MISS, MISS, MISS, MISS)
        grow = wp.vec3(pad)
        for tl in range(strand * wp.static(TILES_PER_STRAND), t_end):
            corner = tile_corner(tl, width, wp.static(tile))
            ix, iy, iz, pox, poy, poz = VF(), VF(), VF(), VF(), VF(), VF()  # light-side inverse direction, origin
            pdx, pdy, pdz = VF(), VF(), VF()  # direction (on the ray's axes, as the origin)
            sx, sy, sz, tm, bnd = VF(), VF(), VF(), VF(), VF()  # shear, t_max, LIGHT_S_MAX while the ray is live
            perm, slot, hit_by_cache = VI(), VI(), VI()
            n_node, n_leaf, n_tri = VI(), VI(), VI()
            rays = set_up_rays(bvh, origins, directions, t_max, hits, light, width, height, corner, ix, iy, iz, pox,
                               poy, poz, pdx, pdy, pdz, sx, sy, sz, tm, bnd, perm, slot)
            if wp.static(occ):
                test_cache(cache, bvh, light, grow, rays, pox, poy, poz, pdx, pdy, pdz, sx, sy, sz, tm, perm, bnd, slot,
                           hit_by_cache, n_tri)
            visits = wp.vec2i(0)
            stk_node, stk_first = TileStack(), TileStack()
            sp = stack_start(stk_node, stk_first, rays.alive)
            while sp > 0:
                top = pop(stk_node, stk_first, sp)  # (node, first active ray)
                nd = nodes[top[0]]
                a = nd.lo - light - grow
                b = nd.hi - light + grow
                leaf = nd.link[1] > 0
                found = first_entering(a, b, top[1], leaf, rays, ix, iy, iz, bnd, n_node, n_leaf)
                if found < 0:
                    continue
                if not leaf:
                    push_children(stk_node, stk_first, sp, top[0], nd, rays.dc, found, visits)
                    continue
                visit_leaf(bvh, a, b, nd.link, found, rays, ix, iy, iz, pox, poy, poz, pdx, pdy, pdz, sx, sy, sz, tm, perm, bnd,
                           slot, n_leaf, n_tri)
                if rays.alive == 0:
                    break
            cache = write_blockers(cache, width, height, corner, slot, hit_by_cache, n_node, n_leaf, n_tri, slot_out,
                                   cached_out, work_out)
            if wp.static(count):
                tile_out[tl] = visits

    kernel.__name__ = f"shadow_packet_{tile}_{variant(occ, count, from_hits)}"
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")
