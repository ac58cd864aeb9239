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
"""

import functools

import warp as wp

from ..base import limits
from .camera import PinholeCamera, camera_direction
from .intersect import make_ray
from .strands import occlusion_query, strand_range
from .traverse import traverse
from .types import MISS, T_FAR, BvhArrays, Hit, Switches
from .wide import traverse_wide, WideArrays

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


@wp.func
def trace_single(bvh: BvhArrays, wide: WideArrays, sw: Switches, org: wp.vec3, dir: wp.vec3, seed_slot: int) -> Hit:
    """Closest hit of one ray: the binary tree, or the 4-wide one for incoherent rays when ``sw.wide``."""
    ray = make_ray(org, dir)
    if sw.wide != 0:
        return traverse_wide(bvh, wide, ray, 0.0, T_FAR, seed_slot, sw.pet, 0)
    return traverse(bvh, ray, 0.0, T_FAR, seed_slot, sw.pet, 0)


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


@functools.lru_cache(maxsize=None)
def render_kernel(packet: bool, occ_cache: str = "triangle"):
    """The render kernel; with ``packet`` it reads the primary hits and their shadow answers; OCC re-tests ``occ_cache``."""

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
        # In (packet variant, per pixel): primary hits and work, primary shadow answers and work per light
        p_slot: wp.array(dtype=wp.int32),
        p_t: wp.array(dtype=float),
        p_u: wp.array(dtype=float),
        p_v: wp.array(dtype=float),
        p_work: wp.array(dtype=wp.vec3i),  # empty when the packets kept no counters
        s_slot: wp.array2d(dtype=wp.int32),  # (light, pixel): the blocker's slot, -1 when unblocked
        s_cached: wp.array2d(dtype=wp.int32),  # (light, pixel): 1 when answered by OCC
        s_work: wp.array2d(dtype=wp.vec3i),  # (light, pixel), or (light, 0) without counters
        strand: int,
        strand_offset: int,  # this launch runs strands offset, offset + stride, ...
        strand_stride: int,
        # Out (per pixel):
        image_out: wp.array(dtype=wp.vec3),
        prim_out: wp.array(dtype=wp.int32),
        primary_out: wp.array(dtype=wp.vec3i),  # nodes, leaves, tests
        shadow_out: wp.array(dtype=wp.vec4i),  # nodes, leaves, tests, rays
        secondary_out: wp.array(dtype=wp.vec4i),
        occ_out: wp.array(dtype=wp.int32),
        t_out: wp.array(dtype=float),  # primary hit distance, T_FAR on a miss
    ):
        rays = strand_range(wp.tid(), strand, strand_offset, strand_stride, pixel.shape[0])
        n_lights = wp.min(lights.position.shape[0], MAX_LIGHTS)

        prev_primary = int(MISS)
        prev_secondary = SlotPerDepth()
        occluder = SlotPerLight()
        for d in range(MAX_DEPTH + 1):
            prev_secondary[d] = MISS
        for l in range(MAX_LIGHTS):
            occluder[l] = MISS

        for k in range(rays[0], rays[1]):
            px = pixel[k]
            color = wp.vec3(0.0)
            prim_c = Counters()
            shad_c = Counters()
            sec_c = Counters()
            occ_hits = int(0)
            first_prim = int(MISS)
            first_t = float(T_FAR)

            # Depth-first ray tree of this pixel.
            st_org = Vec3Stack()
            st_dir = Vec3Stack()
            st_w = Vec3Stack()
            st_depth = IntStack()
            st_org[0] = cam.eye
            st_dir[0] = camera_direction(cam, px % cam.width, px // cam.width)
            st_w[0] = wp.vec3(1.0)
            st_depth[0] = 0
            sp = int(1)
            while sp > 0:
                sp -= 1
                org = st_org[sp]
                dir = st_dir[sp]
                weight = st_w[sp]
                depth = st_depth[sp]

                h = Hit()
                if wp.static(packet) and depth == 0:
                    h.slot = p_slot[px]
                    h.t = p_t[px]
                    h.u = p_u[px]
                    h.v = p_v[px]
                    if p_work.shape[0] > 0:
                        w = p_work[px]
                        h.nodes = w[0]
                        h.leaves = w[1]
                        h.tests = w[2]
                else:
                    seed_slot = int(MISS)
                    if sw.seed != 0:
                        if depth == 0:
                            seed_slot = prev_primary
                        else:
                            seed_slot = prev_secondary[depth]
                    if depth == 0:
                        h = traverse(bvh, make_ray(org, dir), 0.0, T_FAR, seed_slot, sw.pet, 0)
                    else:
                        h = trace_single(bvh, wide, sw, org, dir, seed_slot)
                if depth == 0:
                    prim_c = count(prim_c, h.nodes, h.leaves, h.tests)
                    prev_primary = h.slot
                    if h.slot >= 0:
                        first_prim = bvh.prim_id[h.slot]
                        first_t = h.t
                else:
                    sec_c = count(sec_c, h.nodes, h.leaves, h.tests)
                    prev_secondary[depth] = h.slot
                if h.slot < 0:
                    color += wp.cw_mul(weight, shading.background)
                    continue

                s = surface_at(bvh, mats, h.slot, h.u, h.v, dir)

                # Local shading: ambient + Lambert + Phong from each unshadowed light.
                above = s.p + shading.eps * s.n
                if s.local > 0.0:
                    lit = shading.ambient * s.base
                    for l in range(n_lights):
                        r = shadow_ray(above, s.n, lights.position[l], shading.eps)
                        if r.ok == 0:
                            continue
                        blocked = int(0)
                        packet_answer = False  # the packet pass answered this ray (not handed back)
                        if wp.static(packet) and depth == 0:
                            packet_answer = s_slot[l, px] != HANDED_BACK
                        if packet_answer:
                            blocked = wp.where(s_slot[l, px] >= 0, 1, 0)
                            occ_hits += s_cached[l, px]
                            if s_work.shape[1] > 0:
                                sw_work = s_work[l, px]
                                shad_c = count(shad_c, sw_work[0], sw_work[1], sw_work[2])
                            else:
                                shad_c = count(shad_c, 0, 0, 0)
                        else:
                            ans = wp.static(occlusion_query(occ_cache))(bvh, leaf_range, make_ray(r.org, r.dir), r.t_max, occluder[l], sw)
                            occluder[l] = ans.occluder
                            occ_hits += ans.cached
                            blocked = ans.blocked
                            shad_c = count(shad_c, ans.nodes, ans.leaves, ans.tests)
                        if blocked == 0:
                            lit += phong(s, r, lights.intensity[l], dir)
                    color += wp.cw_mul(weight, lit) * s.local

                # Secondary rays.
                if depth + 1 > shading.max_depth:
                    continue
                b = bounce(s, dir, weight, shading.eps)
                for j in range(b.count):
                    st_org[sp] = wp.where(j == 0, b.org0, b.org1)
                    st_dir[sp] = wp.where(j == 0, b.dir0, b.dir1)
                    st_w[sp] = wp.where(j == 0, b.w0, b.w1)
                    st_depth[sp] = depth + 1
                    sp += 1

            image_out[px] = color
            prim_out[px] = first_prim
            primary_out[px] = wp.vec3i(prim_c.nodes, prim_c.leaves, prim_c.tests)
            shadow_out[px] = wp.vec4i(shad_c.nodes, shad_c.leaves, shad_c.tests, shad_c.rays)
            secondary_out[px] = wp.vec4i(sec_c.nodes, sec_c.leaves, sec_c.tests, sec_c.rays)
            occ_out[px] = occ_hits
            t_out[px] = first_t

    kernel.__name__ = f"render_{'packet' if packet else 'strand'}_{occ_cache}"
    kernel.__qualname__ = kernel.__name__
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
