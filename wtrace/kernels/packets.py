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
local vectors; the tile's counters are locals written once at the end.  The
kernel is the walk; its steps are funcs: ray set-up, the corner cone, the box
search and child push (``tile.py``, shared with the shadow walk), the leaf
visit with its hit rule, the result write.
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
from .intersect import MISSED, REFINE, fmax, in_interval, make_ray, refine, watertight
from .tile import (RETIRED, PacketNode, TileRays, TileStack, add_ray, axes, box_search, close_hull,
                   compact_bits, descend, enters, in_ray_frame, misses_tile, no_rays, permuted, pop, read, stack_start,
                   tile_corner, tile_pixel, tile_types)
from .traverse import hit_triangle, precedes, rounding_slack, widen
from .types import MISS, T_FAR, BvhArrays


@wp.struct
class Cone:
    """The directions through a tile's four corner pixels: every ray of the tile lies in their cone."""

    c0: wp.vec3
    c1: wp.vec3
    c2: wp.vec3
    c3: wp.vec3


def variant(count: bool) -> str:
    return "counted" if count else "lean"


@functools.lru_cache(maxsize=None)
def camera_setup(tile: int):
    """The func that sets a tile's rays up: per ray inverse direction, shear, axes, slack and bound; the hull.

    A ray outside the image or invalid is retired (bound RETIRED) and never
    joins the hull; the tile's directions are made first, in a branch-free
    loop of their own (so the compiler vectorises it).
    """
    TT, VF, VI, RF, RI = tile_types(tile)

    def set_up_rays(cam: PinholeCamera, bvh: BvhArrays, corner: wp.vec2i, dxs: RF, dys: RF, dzs: RF, ix: RF, iy: RF,
                    iz: RF, sx: RF, sy: RF, sz: RF, best: RF, bnd: RF, eps: RF, slot: RI, perm: RI) -> TileRays:
        width = cam.width
        height = cam.height
        x0 = corner[0]
        y0 = corner[1]
        rays = no_rays()
        empty = bvh.tri_a.shape[0] == 0
        for i in range(TT):
            x = wp.min(x0 + compact_bits(i), width - 1)  # past the image edge: a copy of the last pixel
            y = wp.min(y0 + compact_bits(i >> 1), height - 1)
            dd = camera_direction(cam, x, y)
            dxs[i] = dd[0]
            dys[i] = dd[1]
            dzs[i] = dd[2]
        for i in range(TT):
            slot[i] = MISS
            best[i] = RETIRED
            bnd[i] = RETIRED
            px = tile_pixel(i, x0, y0, width, height)
            if px >= 0 and not empty:
                ray = make_ray(cam.eye, wp.vec3(read(dxs[i]), read(dys[i]), read(dzs[i])))
                if ray.valid != 0:
                    ix[i] = ray.inv_dir[0]
                    iy[i] = ray.inv_dir[1]
                    iz[i] = ray.inv_dir[2]
                    sx[i] = ray.shear[0]
                    sy[i] = ray.shear[1]
                    sz[i] = ray.shear[2]
                    p = ray.kx | (ray.ky << 2) | (ray.kz << 4)
                    perm[i] = p
                    e = rounding_slack(ray, bvh.root_lo, bvh.root_hi)
                    eps[i] = e
                    best[i] = T_FAR
                    b0 = widen(T_FAR, e)
                    bnd[i] = b0
                    rays.bound = fmax(rays.bound, b0)  # the largest bound of any ray: the hull's
                    add_ray(rays, ray.inv_dir, p, ray.dir)
        close_hull(rays)
        return rays

    return wp.func(set_up_rays, name=f"camera_set_up_rays_{tile}", module="unique")


@functools.lru_cache(maxsize=None)
def camera_cone(tile: int):
    """The func that gives the tile's corner directions (the last row and column clipped to the image)."""

    def corner_cone(cam: PinholeCamera, corner: wp.vec2i) -> Cone:
        xh = wp.min(corner[0] + wp.static(tile - 1), cam.width - 1)
        yh = wp.min(corner[1] + wp.static(tile - 1), cam.height - 1)
        cone = Cone()
        cone.c0 = camera_direction(cam, corner[0], corner[1])
        cone.c1 = camera_direction(cam, xh, corner[1])
        cone.c2 = camera_direction(cam, corner[0], yh)
        cone.c3 = camera_direction(cam, xh, yh)
        return cone

    return wp.func(corner_cone, name=f"camera_corner_cone_{tile}", module="unique")


@functools.lru_cache(maxsize=None)
def camera_keep(tile: int):
    """The func that keeps a triangle's hit on ray ``i`` when it is closer by ``trace()``'s rule (t, then triangle id).

    It counts the ray's first hit (``unhit``) and flags the hull's bound as
    ``stale`` when the ray that set it moves closer.
    """
    TT, VF, VI, RF, RI = tile_types(tile)

    def keep_closer(bvh: BvhArrays, i: int, s: int, r: wp.vec4, eps: RF, best: RF, bnd: RF, uu: RF, vv: RF, slot: RI,
                    rays: wp.ref[TileRays], unhit: wp.ref[int], stale: wp.ref[int]):
        t = r[0]
        bt = read(best[i])
        if r[3] == MISSED or not in_interval(t, 0.0, bt):
            return
        keep = t < bt  # precedes' first case, so the ids are loaded only for a tie in t
        if t == bt:
            keep = precedes(t, bvh.prim_id[s], bt, hit_triangle(bvh, read(slot[i])))
        if keep:
            if read(slot[i]) < 0:
                unhit -= 1
            if read(bnd[i]) >= rays.bound:
                stale = 1  # noqa: F841 (a wp.ref: the caller's flag)
            slot[i] = s
            best[i] = t
            uu[i] = r[1]
            vv[i] = r[2]
            bnd[i] = widen(t, read(eps[i]))

    return wp.func(keep_closer, name=f"camera_keep_closer_{tile}", module="unique")


@functools.lru_cache(maxsize=None)
def camera_leaf(tile: int, count: bool):
    """The func that visits a leaf the walk reached with ray ``found``.

    Which rays enter its box (their bounds carry the PET cull), then each
    triangle, set up once for the tile (relative to the eye, on the shared
    axes) unless it lies outside the tile's cone, against those rays.  Once
    every ray has a hit the hull's bound is re-taken when its ray moved closer.
    """
    TT, VF, VI, RF, RI = tile_types(tile)
    keep_closer = camera_keep(tile)

    def visit_leaf(bvh: BvhArrays, eye: wp.vec3, a: wp.vec3, b: wp.vec3, link: wp.vec2i, found: int,
                   rays: wp.ref[TileRays], cone: Cone, dxs: RF, dys: RF, dzs: RF, ix: RF, iy: RF, iz: RF, sx: RF,
                   sy: RF, sz: RF, eps: RF,
                   perm: RI, best: RF, bnd: RF, uu: RF, vv: RF, slot: RI, n_leaf: RI, n_tri: RI, unhit: wp.ref[int],
                   stale: wp.ref[int]):
        enter = VI()
        for i in range(found, TT):
            bi = read(bnd[i])
            en = int(0)
            if bi >= 0.0:
                if i == found:
                    en = 1
                else:
                    if wp.static(count):
                        n_leaf[i] = read(n_leaf[i]) + 1
                    if enters(a, b, read(ix[i]), read(iy[i]), read(iz[i]), bi):
                        en = 1
            enter[i] = en
        for j in range(link[1]):
            s = link[0] + j
            qa = bvh.tri_a[s] - eye
            qb = bvh.tri_b[s] - eye
            qc = bvh.tri_c[s] - eye
            if misses_tile(qa, qb, qc, cone.c0, cone.c1, cone.c2, cone.c3):
                continue  # outside the tile's cone of directions, by far more than rounding
            pa = permuted(qa, rays.k0)
            pb = permuted(qb, rays.k0)
            pc = permuted(qc, rays.k0)
            for i in range(found, TT):
                if enter[i] == 0:
                    continue
                if wp.static(count):
                    n_tri[i] = read(n_tri[i]) + 1
                p = read(perm[i])
                A = in_ray_frame(qa, pa, rays.uni, p)
                B = in_ray_frame(qb, pb, rays.uni, p)
                C = in_ray_frame(qc, pc, rays.uni, p)
                r = watertight(A, B, C, wp.vec3(read(sx[i]), read(sy[i]), read(sz[i])), 0.0, read(best[i]))
                if r[3] == REFINE:
                    k = axes(p)
                    r = refine(r, bvh.tri_a[s], bvh.tri_b[s], bvh.tri_c[s], permuted(eye, k),
                               permuted(wp.vec3(read(dxs[i]), read(dys[i]), read(dzs[i])), k), k)
                keep_closer(bvh, i, s, r, eps, best, bnd, uu, vv, slot, rays, unhit, stale)
        # The hull's bound matters once every ray has a hit: re-take it when its ray moved closer.
        if stale != 0 and unhit == 0:
            stale = 0
            nb = float(RETIRED)
            for i in range(TT):
                nb = fmax(nb, read(bnd[i]))
            rays.bound = nb

    return wp.func(visit_leaf, name=f"camera_visit_leaf_{tile}_{variant(count)}", module="unique")


@functools.lru_cache(maxsize=None)
def camera_results(tile: int, count: bool):
    """The func that writes a tile's hits (a miss as T_FAR, 0, 0) and, with ``count``, its rays' counters."""
    TT, VF, VI, RF, RI = tile_types(tile)

    def write_hits(width: int, height: int, corner: wp.vec2i, slot: RI, best: RF, uu: RF, vv: RF, n_node: RI,
                   n_leaf: RI, n_tri: RI, t_out: wp.array(dtype=float), slot_out: wp.array(dtype=wp.int32),
                   u_out: wp.array(dtype=float), v_out: wp.array(dtype=float), work_out: wp.array(dtype=wp.vec3i)):
        for i in range(TT):
            px = tile_pixel(i, corner[0], corner[1], width, height)
            if px >= 0:
                s = read(slot[i])
                slot_out[px] = s
                if s >= 0:
                    t_out[px] = read(best[i])
                    u_out[px] = read(uu[i])
                    v_out[px] = read(vv[i])
                else:
                    t_out[px] = T_FAR
                    u_out[px] = 0.0
                    v_out[px] = 0.0
                if wp.static(count):
                    work_out[px] = wp.vec3i(read(n_node[i]), read(n_leaf[i]), read(n_tri[i]))

    return wp.func(write_hits, name=f"camera_write_hits_{tile}_{variant(count)}", module="unique")


@functools.lru_cache(maxsize=None)
def camera_kernel(tile: int, count: bool):
    """The camera-packet kernel for one tile side, with or without per-ray counters (compiled once each)."""
    TT, VF, VI, RF, RI = tile_types(tile)
    set_up_rays, corner_cone = camera_setup(tile), camera_cone(tile)
    first_entering, push_children = box_search(tile, count), descend(tile, count)
    visit_leaf, write_hits = camera_leaf(tile, count), camera_results(tile, count)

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
        corner = tile_corner(tl, cam.width, wp.static(tile))
        eye = cam.eye
        dxs, dys, dzs = VF(), VF(), VF()  # per ray: direction
        ix, iy, iz, sx, sy, sz = VF(), VF(), VF(), VF(), VF(), VF()  # per ray: inverse direction, shear
        best, bnd, eps, uu, vv = VF(), VF(), VF(), VF(), VF()  # closest t, bound, slack, barycentrics
        slot, perm = VI(), VI()  # closest leaf slot, packed watertight axes
        n_node, n_leaf, n_tri = VI(), VI(), VI()
        rays = set_up_rays(cam, bvh, corner, dxs, dys, dzs, ix, iy, iz, sx, sy, sz, best, bnd, eps, slot, perm)
        cone = corner_cone(cam, corner)
        unhit = rays.alive  # rays without a hit yet: the hull's bound stays T_FAR until none is left
        stale = int(0)  # a ray that set the hull's bound moved closer
        visits = wp.vec2i(0)
        stk_node, stk_first = TileStack(), TileStack()
        sp = stack_start(stk_node, stk_first, rays.alive)
        while sp > 0:
            top = pop(stk_node, stk_first, sp)  # (node, first active ray)
            nd = nodes[top[0]]
            a = nd.lo - eye
            b = nd.hi - eye
            leaf = nd.link[1] > 0
            found = first_entering(a, b, top[1], leaf, rays, ix, iy, iz, bnd, n_node, n_leaf)
            if found < 0:
                continue
            if not leaf:
                push_children(stk_node, stk_first, sp, top[0], nd, rays.dc, found, visits)
                continue
            visit_leaf(bvh, eye, a, b, nd.link, found, rays, cone, dxs, dys, dzs, ix, iy, iz, sx, sy, sz, eps, perm,
                       best, bnd, uu, vv, slot, n_leaf, n_tri, unhit, stale)
        write_hits(cam.width, cam.height, corner, slot, best, uu, vv, n_node, n_leaf, n_tri, t_out, slot_out, u_out,
                   v_out, work_out)
        if wp.static(count):
            tile_out[tl] = visits

    kernel.__name__ = f"camera_packet_{tile}_{variant(count)}"
    kernel.__qualname__ = kernel.__name__
    return wp.kernel(kernel, enable_backward=False, module="unique")
