"""Camera packets: one Warp thread traces a ``tile x tile`` block of primary rays (closest hit) through the BVH.

The walk keeps a stack of (node, first active ray).  A popped node's box is
tested once: with its first active ray (in a coherent tile this one test
accepts the node for the whole tile), then, only when that ray misses, with
the tile's interval hull, and only when the hull does not cull the box are
the other rays searched (branch-free, all at once).  Both children inherit
the found ray, the nearer one along the tile's mean direction popped first.
A leaf tests each active ray against its box (the ray's bound carries the
PET cull), then its triangles against the rays that enter, except those
lying clearly outside one of their edge planes through the eye for all
four corner rays of the tile (so for every ray of the tile).

Per-tile ray state (inverse direction, shear, bound, best hit) lives in
local vectors; the tile's counters are locals written once at the end.
Every ray gets exactly ``trace()``'s hit: culls are conservative and hits
are kept by the same (t, triangle id) rule.

Counters (``count`` variant) per ray: ``nodes`` interior box tests made
with that ray, ``leaves`` its leaf box tests, ``tests`` its triangle tests;
per tile, interior nodes visited and the sum over those visits of the rays
from the first active one on (the packet's width in use).
"""

import functools

import warp as wp

from .camera import PinholeCamera, camera_direction
from .intersect import fmax, make_ray
from .tile import (FLOATS, INTS, RETIRED, PacketNode, TileStack, axes, compact_bits, enters, hull_misses, in_ray_frame,
                   max3, min3, misses_tile, permuted, same_signs, tile_pixel, watertight)
from .traverse import rounding_slack, widen
from .types import MISS, T_FAR, BvhArrays


@functools.lru_cache(maxsize=None)
def camera_kernel(tile: int, count: bool):
    """The camera-packet kernel for one tile side, with or without per-ray counters (compiled once each)."""
    TT = tile * tile
    VF = FLOATS[tile]
    VI = INTS[tile]

    def kernel(
        # In:
        nodes: wp.array(dtype=PacketNode),
        bvh: BvhArrays,
        cam: PinholeCamera,
        first_tile: int,  # this launch traces tiles first, first + stride, ...
        tile_stride: int,
        # Out (per pixel, row-major; work only with counters):
        t_out: wp.array(dtype=float),
        slot_out: wp.array(dtype=wp.int32),
        u_out: wp.array(dtype=float),
        v_out: wp.array(dtype=float),
        work_out: wp.array(dtype=wp.vec3i),
        # Out (per tile, with counters): interior visits, active rays summed over visits
        tile_out: wp.array(dtype=wp.vec2i),
    ):
        tl = first_tile + wp.tid() * tile_stride
        width = cam.width
        height = cam.height
        tiles_x = (width + wp.static(tile - 1)) // wp.static(tile)
        x0 = (tl % tiles_x) * wp.static(tile)
        y0 = (tl // tiles_x) * wp.static(tile)
        eye = cam.eye

        # Set-up: each ray's inverse direction, shear, axes and bound; the tile's hull.
        ix = VF()
        iy = VF()
        iz = VF()
        sx = VF()
        sy = VF()
        sz = VF()
        best = VF()
        bnd = VF()
        eps = VF()
        uu = VF()
        vv = VF()
        slot = VI()
        perm = VI()
        ilo = wp.vec3(T_FAR)
        ihi = wp.vec3(-T_FAR)
        hb = float(RETIRED)  # the largest bound of any ray: the hull's
        perm0 = int(-1)
        uni = int(1)  # every ray of the tile shares perm0
        alive = int(0)
        dc = wp.vec3(0.0)  # sum of the directions: only an order hint
        empty = bvh.tri_a.shape[0] == 0
        # The tile's directions first, in a loop of its own (branch-free, so the compiler vectorises it).
        dxs = VF()
        dys = VF()
        dzs = VF()
        for i in range(TT):
            dd = camera_direction(cam, wp.min(x0 + compact_bits(i), width - 1), wp.min(y0 + compact_bits(i >> 1), height - 1))
            dxs[i] = dd[0]
            dys[i] = dd[1]
            dzs[i] = dd[2]
        # The tile's corner directions: every ray of the tile lies in their cone.
        xl = x0
        yl = y0
        xh = wp.min(x0 + wp.static(tile - 1), width - 1)
        yh = wp.min(y0 + wp.static(tile - 1), height - 1)
        c0 = camera_direction(cam, xl, yl)
        c1 = camera_direction(cam, xh, yl)
        c2 = camera_direction(cam, xl, yh)
        c3 = camera_direction(cam, xh, yh)
        for i in range(TT):
            slot[i] = MISS
            best[i] = RETIRED
            bnd[i] = RETIRED
            px = tile_pixel(i, x0, y0, width, height)
            if px >= 0 and not empty:
                ray = make_ray(eye, wp.vec3(dxs[i], dys[i], dzs[i]))
                if ray.valid != 0:
                    ix[i] = ray.inv_dir[0]
                    iy[i] = ray.inv_dir[1]
                    iz[i] = ray.inv_dir[2]
                    sx[i] = ray.shear[0]
                    sy[i] = ray.shear[1]
                    sz[i] = ray.shear[2]
                    p = ray.kx | (ray.ky << 2) | (ray.kz << 4)
                    perm[i] = p
                    if perm0 < 0:
                        perm0 = p
                    elif p != perm0:
                        uni = 0
                    e = rounding_slack(ray, bvh.root_lo, bvh.root_hi)
                    eps[i] = e
                    best[i] = T_FAR
                    b0 = widen(T_FAR, e)
                    bnd[i] = b0
                    hb = fmax(hb, b0)
                    ilo = min3(ilo, ray.inv_dir)
                    ihi = max3(ihi, ray.inv_dir)
                    alive += 1
                    dc = dc + ray.dir
        same = same_signs(ilo, ihi)
        k0 = axes(perm0)
        unhit = alive  # rays without a hit yet: the hull's bound stays T_FAR until none is left
        stale = int(0)  # a ray that set the hull's bound moved closer
        visits = int(0)
        active = int(0)
        n_node = VI()
        n_leaf = VI()
        n_tri = VI()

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
            a = nd.lo - eye
            b = nd.hi - eye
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
            if bf >= 0.0 and enters(a, b, ix[f], iy[f], iz[f], bf):
                found = f
            elif not hull_misses(a, b, ilo, ihi, same, hb):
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
                # Interior: both children from the found ray on, the nearer on top.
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
            # Leaf: which rays enter its box (their bounds carry the cull) ...
            enter = VI()
            for i in range(found, TT):
                bi = bnd[i]
                en = int(0)
                if bi >= 0.0:
                    if i == found:
                        en = 1
                    else:
                        if wp.static(count):
                            n_leaf[i] = n_leaf[i] + 1
                        if enters(a, b, ix[i], iy[i], iz[i], bi):
                            en = 1
                enter[i] = en
            # ... then each triangle, set up once for the tile, against those rays.
            for j in range(link[1]):
                s = link[0] + j
                qa = bvh.tri_a[s] - eye
                qb = bvh.tri_b[s] - eye
                qc = bvh.tri_c[s] - eye
                if misses_tile(qa, qb, qc, c0, c1, c2, c3):
                    continue  # outside the tile's cone of directions, by far more than rounding
                pa = permuted(qa, k0)
                pb = permuted(qb, k0)
                pc = permuted(qc, k0)
                for i in range(found, TT):
                    if enter[i] == 0:
                        continue
                    if wp.static(count):
                        n_tri[i] = n_tri[i] + 1
                    p = perm[i]
                    A = in_ray_frame(qa, pa, uni, p)
                    B = in_ray_frame(qb, pb, uni, p)
                    C = in_ray_frame(qc, pc, uni, p)
                    r = watertight(A, B, C, sx[i], sy[i], sz[i])
                    t = r[0]
                    bt = best[i]
                    if r[3] == 0.0 or not (t > 0.0 and t <= bt):
                        continue
                    closer = t < bt
                    if t == bt:
                        cur = slot[i]
                        closer = cur < 0 or bvh.prim_id[s] < bvh.prim_id[cur]
                    if closer:
                        if slot[i] < 0:
                            unhit -= 1
                        if bnd[i] >= hb:
                            stale = 1
                        slot[i] = s
                        best[i] = t
                        uu[i] = r[1]
                        vv[i] = r[2]
                        bnd[i] = widen(t, eps[i])
            # The hull's bound matters once every ray has a hit: re-take it when its ray moved closer.
            if stale != 0 and unhit == 0:
                stale = 0
                nb = float(RETIRED)
                for i in range(TT):
                    nb = fmax(nb, bnd[i])
                hb = nb

        # Results, and the tile's counters, written once.
        for i in range(TT):
            px = tile_pixel(i, x0, y0, width, height)
            if px >= 0:
                s = slot[i]
                slot_out[px] = s
                if s >= 0:
                    t_out[px] = best[i]
                    u_out[px] = uu[i]
                    v_out[px] = vv[i]
                else:
                    t_out[px] = T_FAR
                    u_out[px] = 0.0
                    v_out[px] = 0.0
                if wp.static(count):
                    work_out[px] = wp.vec3i(n_node[i], n_leaf[i], n_tri[i])
        if wp.static(count):
            tile_out[tl] = wp.vec2i(visits, active)

    kernel.__name__ = f"camera_packet_{tile}_{'counted' if count else 'lean'}"
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")
