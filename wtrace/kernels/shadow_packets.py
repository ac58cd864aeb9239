"""Shadow packets: one Warp thread traces strands of ``tile x tile`` blocks of shadow rays toward one point light (any hit).

Every ray of a tile ends at the light, so boxes are tested from the light as
the tile's shared origin: along the segment light -> ray start (s in
[0, LIGHT_S_MAX]), with boxes grown by a pad far above the ulp-level gap
between the float ray and that segment, so the cull stays conservative.
The walk is the camera packets' (a node's box tested once at its pop: the
first active ray, the hull, then the rest).  At a leaf the rays that enter
its box are compacted into a list (few rays of a shadow tile enter a leaf),
and each triangle is tested on the original ray with ``triangle_hit``'s
arithmetic over ``0 < t <= t_max``.  A ray retires at its first blocker and
the tile stops when every ray has.

With ``occ`` the strand's last blockers (up to four distinct triangles, from
the previous tiles) are tested on every ray of a tile before its walk.

Counters (``count`` variant) per ray: ``nodes`` box tests of interior
nodes, ``leaves`` of leaves, ``tests`` triangle tests (cache tests
included); per tile, interior visits and active rays summed over them.
"""

import functools

import warp as wp

from .intersect import make_ray, pick, safe_inverse
from .render import HANDED_BACK, PrimaryHits, primary_shadow_ray
from .tile import (FLOATS, INTS, RETIRED, PacketNode, TileStack, axes, enters, hull_misses, in_ray_frame, max3, min3,
                   permuted, same_signs, tile_pixel, watertight)
from .types import MISS, T_FAR, BvhArrays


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
def blocks(A: wp.vec3, B: wp.vec3, C: wp.vec3, po: wp.vec3, shx: float, shy: float, shz: float, t_max: float) -> bool:
    """Permuted vertices (relative to the light-free frame) block the ray from permuted origin ``po`` by ``t_max``."""
    r = watertight(A - po, B - po, C - po, shx, shy, shz)
    return r[3] != 0.0 and r[0] > 0.0 and r[0] <= t_max


@wp.func
def remember(cache: OccCache, s: int) -> OccCache:
    """``cache`` with blocker ``s`` in front, unless it holds it already (oldest dropped)."""
    if s < 0 or s == cache[0] or s == cache[1] or s == cache[2] or s == cache[3]:
        return cache
    return OccCache(s, cache[0], cache[1], cache[2])


@functools.lru_cache(maxsize=None)
def shadow_kernel(tile: int, occ: bool, count: bool, from_hits: bool = False):
    """The shadow-packet kernel for one tile side, with or without the occluder cache and counters.

    ``from_hits``: each pixel's shadow ray is made in the kernel from the
    primary hit (the renderer's own rule, ``render.primary_shadow_ray``)
    instead of being loaded from ``origins``, ``directions``, ``t_max``.
    """
    TT = tile * tile
    VF = FLOATS[tile]
    VI = INTS[tile]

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
        empty = bvh.tri_a.shape[0] == 0
        for tl in range(strand * wp.static(TILES_PER_STRAND), t_end):
            x0 = (tl % tiles_x) * wp.static(tile)
            y0 = (tl // tiles_x) * wp.static(tile)
            # Set-up: per ray the light-side inverse direction (box tests), the permuted
            # origin, shear and axes (triangle tests); the tile's hull of the former.
            ix = VF()
            iy = VF()
            iz = VF()
            pox = VF()
            poy = VF()
            poz = VF()
            sx = VF()
            sy = VF()
            sz = VF()
            tm = VF()
            bnd = VF()  # LIGHT_S_MAX while the ray is live
            perm = VI()
            slot = VI()
            hit_by_cache = VI()
            ilo = wp.vec3(T_FAR)
            ihi = wp.vec3(-T_FAR)
            perm0 = int(-1)
            uni = int(1)
            alive = int(0)
            dc = wp.vec3(0.0)  # sum of light -> start: only an order hint
            for i in range(TT):
                slot[i] = MISS
                bnd[i] = RETIRED
                px = tile_pixel(i, x0, y0, width, height)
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
                        if perm0 < 0:
                            perm0 = p
                        elif p != perm0:
                            uni = 0
                        pox[i] = pick(o, ray.kx)
                        poy[i] = pick(o, ray.ky)
                        poz[i] = pick(o, ray.kz)
                        sx[i] = ray.shear[0]
                        sy[i] = ray.shear[1]
                        sz[i] = ray.shear[2]
                        tm[i] = tmax
                        bnd[i] = LIGHT_S_MAX
                        ilo = min3(ilo, inv)
                        ihi = max3(ihi, inv)
                        alive += 1
                        dc = dc + D
            if wp.static(from_hits):
                # A tile with too few rays for a packet to pay: they go back to the render
                # kernel, traced one at a time.
                if alive * wp.static(SPARSE) < TT:
                    for i in range(TT):
                        if bnd[i] >= 0.0:
                            slot[i] = HANDED_BACK
                            bnd[i] = RETIRED
                    alive = 0
            same = same_signs(ilo, ihi)
            k0 = axes(perm0)
            visits = int(0)
            active = int(0)
            n_node = VI()
            n_leaf = VI()
            n_tri = VI()

            # Occluder cache: the strand's last blockers, on every live ray whose hull may reach them.
            if wp.static(occ):
                for c in range(4):
                    s = cache[c]
                    if s >= 0 and alive > 0:
                        va = bvh.tri_a[s]
                        vb = bvh.tri_b[s]
                        vc = bvh.tri_c[s]
                        lo = min3(min3(va, vb), vc) - light - grow
                        hi = max3(max3(va, vb), vc) - light + grow
                        if not hull_misses(lo, hi, ilo, ihi, same, LIGHT_S_MAX):
                            pa = permuted(va, k0)
                            pb = permuted(vb, k0)
                            pc = permuted(vc, k0)
                            for i in range(TT):
                                if bnd[i] < 0.0:
                                    continue
                                if wp.static(count):
                                    n_tri[i] = n_tri[i] + 1
                                p = perm[i]
                                A = in_ray_frame(va, pa, uni, p)
                                B = in_ray_frame(vb, pb, uni, p)
                                C = in_ray_frame(vc, pc, uni, p)
                                if blocks(A, B, C, wp.vec3(pox[i], poy[i], poz[i]), sx[i], sy[i], sz[i], tm[i]):
                                    slot[i] = s
                                    bnd[i] = RETIRED
                                    hit_by_cache[i] = 1
                                    alive -= 1

            stk_node = TileStack()
            stk_first = TileStack()
            sp = int(0)
            if alive > 0:
                stk_node[0] = 0
                stk_first[0] = 0
                sp = 1
            while sp > 0:
                sp -= 1
                node = stk_node[sp]
                f = stk_first[sp]
                nd = nodes[node]
                a = nd.lo - light - grow
                b = nd.hi - light + grow
                link = nd.link
                leaf = link[1] > 0
                # The box, once: the first active ray, then the hull, then the other rays.
                found = int(-1)
                bf = bnd[f]
                if wp.static(count):
                    if bf >= 0.0:
                        if leaf:
                            n_leaf[f] = n_leaf[f] + 1
                        else:
                            n_node[f] = n_node[f] + 1
                if bf >= 0.0 and enters(a, b, ix[f], iy[f], iz[f], LIGHT_S_MAX):
                    found = f
                elif not hull_misses(a, b, ilo, ihi, same, LIGHT_S_MAX):
                    m = int(TT)
                    for i in range(TT):
                        bi = bnd[i]
                        live = wp.where(bi >= 0.0, 1, 0) & wp.where(i > f, 1, 0)
                        hit = wp.where(enters(a, b, ix[i], iy[i], iz[i], bi), 1, 0) & live
                        m = wp.min(m, wp.where(hit != 0, i, TT))
                        if wp.static(count):
                            if leaf:
                                n_leaf[i] = n_leaf[i] + live
                            else:
                                n_node[i] = n_node[i] + live
                    if m < TT:
                        found = m
                if found < 0:
                    continue
                if not leaf:
                    if wp.static(count):
                        visits += 1
                        active += TT - found
                    left = node + 1
                    right = link[0]
                    if wp.dot(nd.gap, dc) >= 0.0:
                        stk_node[sp] = right
                        stk_node[sp + 1] = left
                    else:
                        stk_node[sp] = left
                        stk_node[sp + 1] = right
                    stk_first[sp] = found
                    stk_first[sp + 1] = found
                    sp += 2
                    continue
                # Leaf: a branch-free mask of the rays entering its box, compacted into a list ...
                enter = VI()
                for i in range(TT):
                    bi = bnd[i]
                    live = wp.where(bi >= 0.0, 1, 0) & wp.where(i > found, 1, 0)
                    enter[i] = wp.where(enters(a, b, ix[i], iy[i], iz[i], bi), 1, 0) & live
                    if wp.static(count):
                        n_leaf[i] = n_leaf[i] + live
                enter[found] = 1
                rays = VI()
                m = int(0)
                for i in range(found, TT):
                    rays[m] = i
                    m += enter[i]
                # ... then each triangle against the listed rays still live.
                for j in range(link[1]):
                    s = link[0] + j
                    va = bvh.tri_a[s]
                    vb = bvh.tri_b[s]
                    vc = bvh.tri_c[s]
                    pa = permuted(va, k0)
                    pb = permuted(vb, k0)
                    pc = permuted(vc, k0)
                    for q in range(m):
                        i = rays[q]
                        if bnd[i] < 0.0:
                            continue
                        if wp.static(count):
                            n_tri[i] = n_tri[i] + 1
                        p = perm[i]
                        A = in_ray_frame(va, pa, uni, p)
                        B = in_ray_frame(vb, pb, uni, p)
                        C = in_ray_frame(vc, pc, uni, p)
                        if blocks(A, B, C, wp.vec3(pox[i], poy[i], poz[i]), sx[i], sy[i], sz[i], tm[i]):
                            slot[i] = s
                            bnd[i] = RETIRED
                            alive -= 1
                if alive == 0:
                    break

            # Results; this tile's blockers into the strand's cache.
            for i in range(TT):
                s = slot[i]
                if wp.static(occ):
                    cache = remember(cache, s)
                px = tile_pixel(i, x0, y0, width, height)
                if px >= 0:
                    slot_out[px] = s
                    cached_out[px] = hit_by_cache[i]
                    if wp.static(count):
                        work_out[px] = wp.vec3i(n_node[i], n_leaf[i], n_tri[i])
            if wp.static(count):
                tile_out[tl] = wp.vec2i(visits, active)

    kernel.__name__ = (f"shadow_packet_{tile}_{'occ' if occ else 'plain'}_{'counted' if count else 'lean'}"
                       f"{'_from_hits' if from_hits else ''}")
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")
