"""The Whitted strand kernel: primary, shadow and secondary rays with PET, seed, OCC, SET and packets.

Each thread renders a run of consecutive pixels of the traversal order and
carries, from one pixel to the next: the previous primary ray's triangle,
the previous secondary ray's triangle at each depth (seeds), and the last
occluder found for each light (OCC).  With packets the primary rays and
their shadow rays were traced beforehand, a tile at a time
(``kernels/packets.py``); the kernel reads those answers instead of tracing
them.  The switches only change how much work a query takes, never its
answer, and shading is the same code either way, so every combination
renders the same image bit for bit.

The kernel is made of named steps: ``trace_at_depth`` (or ``packet_hit``),
``surface_at``, ``direct_light`` (the shadow rays, OCC state carried in
``Lit``), ``bounce`` and ``write_pixel``.  Its wavefront variant (the
``sort`` switch) stops after the primary hit's ``bounce`` and leaves the
rays in ``Children`` for ``kernels/wavefront.py``, which reuses the steps.
"""

import functools

import warp as wp

from ..base import limits
from .camera import PinholeCamera, camera_direction
from .intersect import make_ray
from .strands import ShadowAnswer, occlusion_query, strand_range
from .traverse import traverse
from .types import MISS, T_FAR, BvhArrays, Hit, Switches
from .wide import WideArrays, traverse_wide

#: A shadow answer the packet pass left to the render kernel (a tile too sparse or too incoherent to pay).
HANDED_BACK = wp.constant(-2)


MAX_LIGHTS = wp.constant(limits.MAX_LIGHTS)
MAX_DEPTH = wp.constant(limits.MAX_DEPTH)
#: Pending rays of one pixel's ray tree (depth-first: at most MAX_DEPTH + 2).
RAY_STACK = limits.MAX_DEPTH + 2

KIND_DIFFUSE = wp.constant(limits.MATERIAL_KINDS.index("diffuse"))
KIND_MIRROR = wp.constant(limits.MATERIAL_KINDS.index("mirror"))
KIND_GLASS = wp.constant(limits.MATERIAL_KINDS.index("glass"))
#: Shadow rays stop this fraction short of the light.
SHADOW_SHORTEN = wp.constant(limits.SHADOW_SHORTEN)

SlotPerLight = wp.types.vector(length=limits.MAX_LIGHTS, dtype=wp.int32)
SlotPerDepth = wp.types.vector(length=limits.MAX_DEPTH + 1, dtype=wp.int32)
Vec3Stack = wp.types.matrix(shape=(RAY_STACK, 3), dtype=wp.float32)
IntStack = wp.types.vector(length=RAY_STACK, dtype=wp.int32)


@wp.struct
class Materials:
    """Per-material parameters and the material of every leaf slot."""

    kind: wp.array(dtype=wp.int32)
    color: wp.array(dtype=wp.vec3)
    params: wp.array(dtype=wp.vec4)  # specular, shininess, reflectivity, ior
    slot_material: wp.array(dtype=wp.int32)


@wp.struct
class Lights:
    position: wp.array(dtype=wp.vec3)
    intensity: wp.array(dtype=wp.vec3)


@wp.struct
class Shading:
    """Shading parameters (the optimization switches are a struct of their own)."""

    max_depth: int
    eps: float  # surface offset of secondary and shadow ray origins
    ambient: float
    background: wp.vec3


@wp.func
def reflect(d: wp.vec3, n: wp.vec3) -> wp.vec3:
    return d - 2.0 * wp.dot(d, n) * n


@wp.func
def refract(d: wp.vec3, n: wp.vec3, eta: float) -> wp.vec4:
    """Snell refraction of unit ``d`` through unit ``n`` (facing against d); w = 0 on total internal reflection."""
    cos_i = -wp.dot(n, d)
    k = 1.0 - eta * eta * (1.0 - cos_i * cos_i)
    if k < 0.0:
        return wp.vec4(0.0, 0.0, 0.0, 0.0)
    t = eta * d + (eta * cos_i - wp.sqrt(k)) * n
    return wp.vec4(t[0], t[1], t[2], 1.0)


@wp.func
def schlick(cos_theta: float, ior: float) -> float:
    r0 = (1.0 - ior) / (1.0 + ior)
    r0 = r0 * r0
    c = 1.0 - wp.clamp(cos_theta, 0.0, 1.0)
    return r0 + (1.0 - r0) * c * c * c * c * c


@wp.struct
class Surface:
    """A hit point, its normal facing the incoming ray, and its material."""

    p: wp.vec3
    n: wp.vec3
    entering: bool
    kind: int
    base: wp.vec3
    prm: wp.vec4
    local: float  # weight of the local (Phong) term


@wp.func
def surface_at(bvh: BvhArrays, mats: Materials, slot: int, u: float, v: float, dir: wp.vec3) -> Surface:
    a = bvh.tri_a[slot]
    b = bvh.tri_b[slot]
    c = bvh.tri_c[slot]
    s = Surface()
    s.p = (1.0 - u - v) * a + u * b + v * c
    ng = wp.normalize(wp.cross(b - a, c - a))
    s.entering = wp.dot(dir, ng) < 0.0
    s.n = ng
    if not s.entering:
        s.n = -ng
    m = mats.slot_material[slot]
    s.kind = mats.kind[m]
    s.base = mats.color[m]
    s.prm = mats.params[m]
    s.local = 1.0
    if s.kind == KIND_MIRROR:
        s.local = 1.0 - s.prm[2]
    elif s.kind == KIND_GLASS:
        s.local = 0.0
    return s


@wp.struct
class ShadowRay:
    """The shadow ray from a lifted surface point to a light (``ok`` 0: none is sent)."""

    org: wp.vec3
    dir: wp.vec3
    dist: float
    t_max: float
    ok: int


@wp.func
def shadow_ray(above: wp.vec3, n: wp.vec3, light: wp.vec3, eps: float) -> ShadowRay:
    """The one shadow-ray rule: from ``above`` toward the light, none when the light is behind or on the surface."""
    r = ShadowRay()
    r.org = above
    to_light = light - above
    r.dist = wp.length(to_light)
    r.ok = 0
    if r.dist <= eps:
        return r
    r.dir = to_light / r.dist
    if wp.dot(r.dir, n) <= 0.0:
        return r  # light behind the surface: no shadow ray needed
    r.t_max = r.dist * (1.0 - SHADOW_SHORTEN)
    r.ok = 1
    return r


@wp.func
def phong(s: Surface, ray: ShadowRay, intensity: wp.vec3, view: wp.vec3) -> wp.vec3:
    """Lambert + Phong light from one unshadowed light."""
    e = intensity / (ray.dist * ray.dist)
    diffuse = wp.dot(s.n, ray.dir)
    spec = wp.pow(wp.max(wp.dot(reflect(-ray.dir, s.n), -view), 0.0), s.prm[1])
    return wp.cw_mul(s.base, e) * diffuse + e * (s.prm[0] * spec)


@wp.struct
class Bounce:
    """The secondary rays of a hit, in push order (so the reflected ray is traced first)."""

    count: int  # 0, 1 (mirror, or glass under total internal reflection) or 2 (glass)
    org0: wp.vec3
    dir0: wp.vec3
    w0: wp.vec3
    org1: wp.vec3
    dir1: wp.vec3
    w1: wp.vec3


@wp.func
def bounce(s: Surface, dir: wp.vec3, weight: wp.vec3, eps: float) -> Bounce:
    """Mirror reflection; glass refraction (Schlick-weighted) and reflection."""
    b = Bounce()
    b.count = 0
    above = s.p + eps * s.n
    if s.kind == KIND_MIRROR:
        b.count = 1
        b.org0 = above
        b.dir0 = wp.normalize(reflect(dir, s.n))
        b.w0 = weight * s.prm[2]
    elif s.kind == KIND_GLASS:
        ior = s.prm[3]
        eta = 1.0 / ior
        if not s.entering:
            eta = ior
        tr = refract(dir, s.n, eta)
        refl = float(1.0)
        if tr[3] > 0.0:
            # Schlick uses the angle on the optically thinner side.
            cos_f = -wp.dot(s.n, dir)
            if not s.entering:
                cos_f = -wp.dot(s.n, wp.vec3(tr[0], tr[1], tr[2]))
            refl = schlick(cos_f, ior)
            b.org0 = s.p - eps * s.n
            b.dir0 = wp.normalize(wp.vec3(tr[0], tr[1], tr[2]))
            b.w0 = wp.cw_mul(weight, s.base) * (1.0 - refl)
            b.count = 1
        if b.count == 0:
            b.org0 = above
            b.dir0 = wp.normalize(reflect(dir, s.n))
            b.w0 = weight * refl
        else:
            b.org1 = above
            b.dir1 = wp.normalize(reflect(dir, s.n))
            b.w1 = weight * refl
        b.count += 1
    return b


@wp.struct
class Counters:
    nodes: int
    leaves: int
    tests: int
    rays: int


@wp.func
def count(c: Counters, nodes: int, leaves: int, tests: int) -> Counters:
    c.nodes += nodes
    c.leaves += leaves
    c.tests += tests
    c.rays += 1
    return c


@wp.struct
class PrimaryHits:
    """Primary hits as the packet shadow pass reads them, to make each pixel's shadow ray itself."""

    cam: PinholeCamera  # the primary rays' camera (directions made bit for bit as Camera.rays)
    slot: wp.array(dtype=wp.int32)  # per pixel, row-major: leaf slot of the hit, -1 on a miss
    u: wp.array(dtype=float)
    v: wp.array(dtype=float)
    mats: Materials
    shading: Shading


@wp.func
def primary_shadow_ray(bvh: BvhArrays, hits: PrimaryHits, light: wp.vec3, px: int) -> ShadowRay:
    """The shadow ray the renderer sends from pixel ``px``'s primary hit toward ``light`` (``ok`` 0: none)."""
    r = ShadowRay()
    r.ok = 0
    s = hits.slot[px]
    if s < 0:
        return r
    d = camera_direction(hits.cam, px % hits.cam.width, px // hits.cam.width)
    surf = surface_at(bvh, hits.mats, s, hits.u[px], hits.v[px], d)
    if surf.local <= 0.0:
        return r
    return shadow_ray(surf.p + hits.shading.eps * surf.n, surf.n, light, hits.shading.eps)


@wp.kernel
def primary_shadow_rays_kernel(
    # In (per pixel, row-major):
    bvh: BvhArrays,
    mats: Materials,
    shading: Shading,
    light: wp.vec3,
    directions: wp.array(dtype=wp.vec3),
    slot: wp.array(dtype=wp.int32),
    u: wp.array(dtype=float),
    v: wp.array(dtype=float),
    # Out: a NaN origin where no shadow ray is sent
    org_out: wp.array(dtype=wp.vec3),
    dir_out: wp.array(dtype=wp.vec3),
    t_max_out: wp.array(dtype=float),
):
    """The shadow rays of the primary hits toward one light, for the packet shadow pass."""
    i = wp.tid()
    nan = wp.vec3(wp.nan)
    org_out[i] = nan
    dir_out[i] = nan
    t_max_out[i] = 0.0
    s = slot[i]
    if s < 0:
        return
    surf = surface_at(bvh, mats, s, u[i], v[i], directions[i])
    if surf.local <= 0.0:
        return
    r = shadow_ray(surf.p + shading.eps * surf.n, surf.n, light, shading.eps)
    if r.ok != 0:
        org_out[i] = r.org
        dir_out[i] = r.dir
        t_max_out[i] = r.t_max


@wp.struct
class PacketPass:
    """What the packet passes left for the render kernel, per pixel (row-major); empty arrays without packets."""

    slot: wp.array(dtype=wp.int32)  # primary hit's leaf slot, -1 on a miss
    t: wp.array(dtype=float)
    u: wp.array(dtype=float)
    v: wp.array(dtype=float)
    work: wp.array(dtype=wp.vec3i)  # primary work; empty when the packets kept no counters
    s_slot: wp.array2d(dtype=wp.int32)  # (light, pixel): the blocker's slot, -1 unblocked, HANDED_BACK
    s_cached: wp.array2d(dtype=wp.int32)  # (light, pixel): 1 when answered by OCC
    s_work: wp.array2d(dtype=wp.vec3i)  # (light, pixel), or (light, 0) without counters


@wp.struct
class PixelOut:
    """The render kernel's outputs, per pixel (row-major)."""

    image: wp.array(dtype=wp.vec3)
    prim: wp.array(dtype=wp.int32)  # primary triangle, -1 on a miss
    primary: wp.array(dtype=wp.vec3i)  # nodes, leaves, tests
    shadow: wp.array(dtype=wp.vec4i)  # nodes, leaves, tests, rays
    secondary: wp.array(dtype=wp.vec4i)
    occ: wp.array(dtype=wp.int32)  # shadow rays answered by OCC
    t: wp.array(dtype=float)  # primary hit distance, T_FAR on a miss


@wp.func
def packet_hit(pk: PacketPass, px: int) -> Hit:
    """Pixel ``px``'s primary hit as the packet pass left it (work zero when it kept no counters)."""
    h = Hit()
    h.slot = pk.slot[px]
    h.t = pk.t[px]
    h.u = pk.u[px]
    h.v = pk.v[px]
    if pk.work.shape[0] > 0:
        w = pk.work[px]
        h.nodes = w[0]
        h.leaves = w[1]
        h.tests = w[2]
    return h


@wp.func
def trace_at_depth(bvh: BvhArrays, wide: WideArrays, sw: Switches, org: wp.vec3, dir: wp.vec3, depth: int,
                   prev_slot: int) -> Hit:
    """Closest hit of a ray of the tree, seeded (``sw.seed``) by ``prev_slot``; ``sw.wide`` sends secondary rays
    (``depth`` > 0, incoherent) through the 8-wide BVH, primary rays always take the binary one."""
    seed_slot = wp.where(sw.seed != 0, prev_slot, MISS)
    ray = make_ray(org, dir)
    if depth > 0 and sw.wide != 0:
        return traverse_wide(bvh, wide, ray, 0.0, T_FAR, seed_slot, sw.pet, 0)
    return traverse(bvh, ray, 0.0, T_FAR, seed_slot, sw.pet, 0)


@wp.struct
class Lit:
    """Local light at a hit, and the strand's shadow state after its shadow rays."""

    color: wp.vec3  # ambient + Lambert + Phong from each unshadowed light
    occluder: SlotPerLight  # each light's last occluder (OCC)
    occ_hits: int  # shadow rays the cache answered
    shad: Counters  # shadow work so far


@wp.func
def packet_shadow(pk: PacketPass, l: int, px: int) -> ShadowAnswer:
    """The packet pass's answer for light ``l`` at pixel ``px`` (work zero when it kept no counters)."""
    a = ShadowAnswer()
    a.blocked = wp.where(pk.s_slot[l, px] >= 0, 1, 0)
    a.cached = pk.s_cached[l, px]
    if pk.s_work.shape[1] > 0:
        w = pk.s_work[l, px]
        a.nodes = w[0]
        a.leaves = w[1]
        a.tests = w[2]
    return a


@functools.lru_cache(maxsize=None)
def direct_light(packet: bool, occ_cache: str):
    """The local-light step (a ``wp.func``): ambient, then each light unless its shadow ray is blocked.

    With ``packet`` the shadow answers of primary hits come from the packet
    pass unless it handed them back; every other shadow ray is an OCC/SET
    query on ``occ_cache``, carrying each light's occluder along the strand.
    """
    query = occlusion_query(occ_cache, wide=True)

    def light(bvh: BvhArrays, wide: WideArrays, leaf_range: wp.array(dtype=wp.vec2i), lights: Lights, sw: Switches,
              shading: Shading,
              s: Surface, dir: wp.vec3, depth: int, px: int, pk: PacketPass, occluder: SlotPerLight,
              shad: Counters) -> Lit:
        above = s.p + shading.eps * s.n
        lit = shading.ambient * s.base
        occ = occluder
        occ_hits = int(0)
        shad_c = shad
        for l in range(wp.min(lights.position.shape[0], MAX_LIGHTS)):
            r = shadow_ray(above, s.n, lights.position[l], shading.eps)
            if r.ok == 0:
                continue
            packet_answer = False  # the packet pass answered this ray (not handed back)
            if wp.static(packet) and depth == 0:
                packet_answer = pk.s_slot[l, px] != HANDED_BACK
            ans = ShadowAnswer()
            if packet_answer:
                ans = packet_shadow(pk, l, px)
            else:
                ans = wp.static(query)(bvh, wide, leaf_range, make_ray(r.org, r.dir), r.t_max, occ[l], sw)
                occ[l] = ans.occluder
            occ_hits += ans.cached
            shad_c = count(shad_c, ans.nodes, ans.leaves, ans.tests)
            if ans.blocked == 0:
                lit += phong(s, r, lights.intensity[l], dir)
        out = Lit()
        out.color = lit
        out.occluder = occ
        out.occ_hits = occ_hits
        out.shad = shad_c
        return out

    light.__name__ = f"direct_light_{'packet' if packet else 'strand'}_{occ_cache}"
    light.__qualname__ = light.__name__
    return wp.func(light)


@wp.func
def no_occluders() -> SlotPerLight:
    """Every light's occluder cache empty."""
    occ = SlotPerLight()
    for l in range(MAX_LIGHTS):
        occ[l] = MISS
    return occ


@wp.func
def no_seeds() -> SlotPerDepth:
    """No previous ray at any depth."""
    seeds = SlotPerDepth()
    for d in range(MAX_DEPTH + 1):
        seeds[d] = MISS
    return seeds


@wp.func
def work_of(c: Counters) -> wp.vec4i:
    """Nodes, leaves, tests, rays."""
    return wp.vec4i(c.nodes, c.leaves, c.tests, c.rays)


@wp.func
def write_pixel(out: PixelOut, px: int, bvh: BvhArrays, color: wp.vec3, first: Hit, prim_c: Counters, shad: Counters,
                sec_c: Counters, occ_hits: int):
    """One pixel's colour and record: primary triangle and distance (from its hit ``first``), work per ray kind."""
    out.image[px] = color
    out.prim[px] = MISS
    out.t[px] = T_FAR
    if first.slot >= 0:
        out.prim[px] = bvh.prim_id[first.slot]
        out.t[px] = first.t
    out.primary[px] = wp.vec3i(prim_c.nodes, prim_c.leaves, prim_c.tests)
    out.shadow[px] = work_of(shad)
    out.secondary[px] = work_of(sec_c)
    out.occ[px] = occ_hits


@wp.struct
class Children:
    """Rays a batch spawns, two slots per parent ``i``: ``2 i`` is the one the depth-first kernel traces first."""

    org: wp.array(dtype=wp.vec3)
    dir: wp.array(dtype=wp.vec3)
    w: wp.array(dtype=wp.vec3)  # the ray's weight in its pixel's colour
    parent: wp.array(dtype=wp.int32)  # triangle the parent ray hit (the "parent" sort key)
    live: wp.array(dtype=wp.int32)  # 1 where a ray was spawned


@wp.func
def set_child(kids: Children, j: int, org: wp.vec3, dir: wp.vec3, w: wp.vec3, parent: int):
    kids.org[j] = org
    kids.dir[j] = dir
    kids.w[j] = w
    kids.parent[j] = parent
    kids.live[j] = 1


@wp.func
def emit_children(kids: Children, i: int, b: Bounce, parent: int):
    """Parent ``i``'s bounce rays in the depth-first kernel's pop order (it pushes ray 0, then ray 1)."""
    if b.count == 2:
        set_child(kids, 2 * i, b.org1, b.dir1, b.w1, parent)
        set_child(kids, 2 * i + 1, b.org0, b.dir0, b.w0, parent)
    elif b.count == 1:
        set_child(kids, 2 * i, b.org0, b.dir0, b.w0, parent)


@functools.lru_cache(maxsize=None)
def render_kernel(packet: bool, occ_cache: str = "triangle", wavefront: bool = False):
    """The render kernel; with ``packet`` it reads the primary hits and their shadow answers; OCC re-tests ``occ_cache``;
    with ``wavefront`` it shades the primary hits only and leaves their bounce rays in ``kids`` (``kernels/wavefront.py``)."""
    light = direct_light(packet, occ_cache)

    def kernel(
        # In:
        bvh: BvhArrays,
        wide: WideArrays,
        mats: Materials,
        lights: Lights,
        sw: Switches,
        leaf_range: wp.array(dtype=wp.vec2i),  # (first slot, count) of each slot's leaf (occ_cache "leaf")
        shading: Shading,
        cam: PinholeCamera,  # primary rays are made here, bit for bit as Camera.rays
        pixel: wp.array(dtype=wp.int32),  # flat pixel index of each ray, in traversal order
        pk: PacketPass,  # read by the packet variant
        out: PixelOut,
        kids: Children,  # the wavefront variant's bounce rays, 2 slots per pixel (``live`` zeroed beforehand)
        strand: int,
        strand_offset: int,  # this launch runs strands offset, offset + stride, ...
        strand_stride: int,
    ):
        rays = strand_range(wp.tid(), strand, strand_offset, strand_stride, pixel.shape[0])
        seeds = no_seeds()  # previous ray's slot at each depth (0: primary)
        occluder = no_occluders()
        for k in range(rays[0], rays[1]):
            px = pixel[k]
            color = wp.vec3(0.0)
            first, prim_c, sec_c = Hit(), Counters(), Counters()
            lit = Lit()  # carries the shadow state from light step to light step
            lit.occluder = occluder
            occ_hits = int(0)
            # Depth-first ray tree of this pixel.
            st_org, st_dir, st_w, st_depth = Vec3Stack(), Vec3Stack(), Vec3Stack(), IntStack()
            st_org[0] = cam.eye
            st_dir[0] = camera_direction(cam, px % cam.width, px // cam.width)
            st_w[0] = wp.vec3(1.0)
            sp = int(1)
            while sp > 0:
                sp -= 1
                dir, weight, depth = st_dir[sp], st_w[sp], st_depth[sp]
                h = Hit()
                if wp.static(packet) and depth == 0:
                    h = packet_hit(pk, px)
                else:
                    h = trace_at_depth(bvh, wide, sw, st_org[sp], dir, depth, seeds[depth])
                seeds[depth] = h.slot
                if depth == 0:
                    first = h
                    prim_c = count(prim_c, h.nodes, h.leaves, h.tests)
                else:
                    sec_c = count(sec_c, h.nodes, h.leaves, h.tests)
                if h.slot < 0:
                    color += wp.cw_mul(weight, shading.background)
                    continue
                s = surface_at(bvh, mats, h.slot, h.u, h.v, dir)
                if s.local > 0.0:
                    lit = wp.static(light)(bvh, wide, leaf_range, lights, sw, shading, s, dir, depth, px, pk, lit.occluder,
                                           lit.shad)
                    occ_hits += lit.occ_hits
                    color += wp.cw_mul(weight, lit.color) * s.local
                if depth + 1 > shading.max_depth:
                    continue
                b = bounce(s, dir, weight, shading.eps)
                if wp.static(wavefront):
                    emit_children(kids, px, b, bvh.prim_id[h.slot])
                    continue
                for j in range(b.count):
                    st_org[sp] = wp.where(j == 0, b.org0, b.org1)
                    st_dir[sp] = wp.where(j == 0, b.dir0, b.dir1)
                    st_w[sp] = wp.where(j == 0, b.w0, b.w1)
                    st_depth[sp] = depth + 1
                    sp += 1
            occluder = lit.occluder
            write_pixel(out, px, bvh, color, first, prim_c, lit.shad, sec_c, occ_hits)

    kernel.__name__ = kernel.__qualname__ = f"render_{'packet' if packet else 'strand'}_{occ_cache}{'_wavefront' * wavefront}"
    return wp.kernel(kernel, enable_backward=False, module="unique")


@wp.kernel
def optics_kernel(
    d: wp.array(dtype=wp.vec3),
    n: wp.array(dtype=wp.vec3),
    eta: wp.array(dtype=float),
    reflected: wp.array(dtype=wp.vec3),
    refracted: wp.array(dtype=wp.vec4),
):
    """Expose ``reflect``/``refract`` for hand-computed tests."""
    i = wp.tid()
    reflected[i] = reflect(d[i], n[i])
    refracted[i] = refract(d[i], n[i], eta[i])
