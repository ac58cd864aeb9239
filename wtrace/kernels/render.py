"""The Whitted strand kernel: primary, shadow and secondary rays with PET, seed, OCC, SET.

Each thread renders a run of consecutive pixels of the traversal order and
carries, from one pixel to the next: the previous primary ray's triangle,
the previous secondary ray's triangle at each depth (seeds), and the last
occluder found for each light (OCC).  The switches only change how much
work a query takes, never its answer, so every combination renders the same
image bit for bit.
"""

import warp as wp

from .intersect import make_ray
from .strands import occluded, strand_range
from .traverse import traverse
from .types import MISS, T_FAR, BvhArrays, Hit

wp.config.enable_backward = False

MAX_LIGHTS = wp.constant(8)
MAX_DEPTH = wp.constant(8)
#: Pending rays of one pixel's ray tree (depth-first: at most MAX_DEPTH + 2).
RAY_STACK = wp.constant(16)

KIND_DIFFUSE = wp.constant(0)
KIND_MIRROR = wp.constant(1)
KIND_GLASS = wp.constant(2)

SlotPerLight = wp.types.vector(length=8, dtype=wp.int32)
SlotPerDepth = wp.types.vector(length=9, dtype=wp.int32)
Vec3Stack = wp.types.matrix(shape=(16, 3), dtype=wp.float32)
IntStack = wp.types.vector(length=16, dtype=wp.int32)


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
class Switches:
    pet: int
    seed: int
    occ: int
    set: int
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
class Counters:
    nodes: int
    leaves: int
    tests: int
    rays: int


@wp.func
def count(c: Counters, h: Hit) -> Counters:
    c.nodes += h.nodes
    c.leaves += h.leaves
    c.tests += h.tests
    c.rays += 1
    return c


@wp.kernel
def render_kernel(
    # In:
    bvh: BvhArrays,
    mats: Materials,
    lights: Lights,
    sw: Switches,
    origins: wp.array(dtype=wp.vec3),  # primary rays in traversal order
    directions: wp.array(dtype=wp.vec3),
    pixel: wp.array(dtype=wp.int32),  # flat pixel index of each ray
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
):
    rays = strand_range(wp.tid(), strand, strand_offset, strand_stride, origins.shape[0])
    n_lights = wp.min(lights.position.shape[0], MAX_LIGHTS)

    prev_primary = int(MISS)
    prev_secondary = SlotPerDepth()
    occluder = SlotPerLight()
    for d in range(9):
        prev_secondary[d] = MISS
    for l in range(8):
        occluder[l] = MISS

    for k in range(rays[0], rays[1]):
        color = wp.vec3(0.0)
        prim_c = Counters()
        shad_c = Counters()
        sec_c = Counters()
        occ_hits = int(0)
        first_prim = int(MISS)

        # Depth-first ray tree of this pixel.
        st_org = Vec3Stack()
        st_dir = Vec3Stack()
        st_w = Vec3Stack()
        st_depth = IntStack()
        st_org[0] = origins[k]
        st_dir[0] = directions[k]
        st_w[0] = wp.vec3(1.0)
        st_depth[0] = 0
        sp = int(1)
        while sp > 0:
            sp -= 1
            org = st_org[sp]
            dir = st_dir[sp]
            weight = st_w[sp]
            depth = st_depth[sp]
            ray = make_ray(org, dir)

            seed_slot = int(MISS)
            if sw.seed != 0:
                if depth == 0:
                    seed_slot = prev_primary
                else:
                    seed_slot = prev_secondary[depth]
            h = traverse(bvh, ray, 0.0, T_FAR, seed_slot, sw.pet, 0)
            if depth == 0:
                prim_c = count(prim_c, h)
                prev_primary = h.slot
                if h.slot >= 0:
                    first_prim = bvh.prim_id[h.slot]
            else:
                sec_c = count(sec_c, h)
                prev_secondary[depth] = h.slot
            if h.slot < 0:
                color += wp.cw_mul(weight, sw.background)
                continue

            a = bvh.tri_a[h.slot]
            b = bvh.tri_b[h.slot]
            c = bvh.tri_c[h.slot]
            p = (1.0 - h.u - h.v) * a + h.u * b + h.v * c
            ng = wp.normalize(wp.cross(b - a, c - a))
            entering = wp.dot(dir, ng) < 0.0
            n = ng
            if not entering:
                n = -ng
            m = mats.slot_material[h.slot]
            kind = mats.kind[m]
            base = mats.color[m]
            prm = mats.params[m]
            local = float(1.0)  # weight of the local (Phong) term
            if kind == KIND_MIRROR:
                local = 1.0 - prm[2]
            elif kind == KIND_GLASS:
                local = 0.0

            # Local shading: ambient + Lambert + Phong from each unshadowed light.
            above = p + sw.eps * n
            if local > 0.0:
                lit = sw.ambient * base
                for l in range(n_lights):
                    to_light = lights.position[l] - above
                    dist = wp.length(to_light)
                    if dist <= sw.eps:
                        continue
                    ldir = to_light / dist
                    if wp.dot(ldir, n) <= 0.0:
                        continue  # light behind the surface: no shadow ray needed
                    t_max = dist * (1.0 - 1.0e-4)
                    ans = occluded(bvh, make_ray(above, ldir), t_max, occluder[l], sw.pet, sw.occ, sw.set)
                    occluder[l] = ans.occluder
                    occ_hits += ans.cached
                    shad_c.nodes += ans.nodes
                    shad_c.leaves += ans.leaves
                    shad_c.tests += ans.tests
                    shad_c.rays += 1
                    if ans.blocked == 0:
                        e = lights.intensity[l] / (dist * dist)
                        diffuse = wp.dot(n, ldir)
                        spec = wp.pow(wp.max(wp.dot(reflect(-ldir, n), -dir), 0.0), prm[1])
                        lit += wp.cw_mul(base, e) * diffuse + e * (prm[0] * spec)
                color += wp.cw_mul(weight, lit) * local

            # Secondary rays.
            if depth + 1 > sw.max_depth:
                continue
            if kind == KIND_MIRROR:
                st_org[sp] = above
                st_dir[sp] = wp.normalize(reflect(dir, n))
                st_w[sp] = weight * prm[2]
                st_depth[sp] = depth + 1
                sp += 1
            elif kind == KIND_GLASS:
                ior = prm[3]
                eta = 1.0 / ior
                if not entering:
                    eta = ior
                tr = refract(dir, n, eta)
                refl = float(1.0)
                if tr[3] > 0.0:
                    # Schlick uses the angle on the optically thinner side.
                    cos_f = -wp.dot(n, dir)
                    if not entering:
                        cos_f = -wp.dot(n, wp.vec3(tr[0], tr[1], tr[2]))
                    refl = schlick(cos_f, ior)
                    st_org[sp] = p - sw.eps * n
                    st_dir[sp] = wp.normalize(wp.vec3(tr[0], tr[1], tr[2]))
                    st_w[sp] = wp.cw_mul(weight, base) * (1.0 - refl)
                    st_depth[sp] = depth + 1
                    sp += 1
                st_org[sp] = above
                st_dir[sp] = wp.normalize(reflect(dir, n))
                st_w[sp] = weight * refl
                st_depth[sp] = depth + 1
                sp += 1

        px = pixel[k]
        image_out[px] = color
        prim_out[px] = first_prim
        primary_out[px] = wp.vec3i(prim_c.nodes, prim_c.leaves, prim_c.tests)
        shadow_out[px] = wp.vec4i(shad_c.nodes, shad_c.leaves, shad_c.tests, shad_c.rays)
        secondary_out[px] = wp.vec4i(sec_c.nodes, sec_c.leaves, sec_c.tests, sec_c.rays)
        occ_out[px] = occ_hits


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
