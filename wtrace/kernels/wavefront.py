"""The renderer's wavefront pass: the secondary rays of one bounce traced and shaded as a batch.

The render kernel's wavefront variant shades the primary hits and leaves
each pixel's bounce rays in a :class:`Children` buffer instead of tracing
them.  ``bounce_kernel`` then traces, shades and spawns one bounce at a
time, in the batch's order (pixel order, or sorted), with the render
kernel's own steps (``trace_at_depth``, ``direct_light``, ``bounce``), so
every ray has the same answer and the same colour contribution.
``gather_kernel`` adds each pixel's contributions up in the depth-first
order of the render kernel (the reflected ray of a glass hit before the
refracted one), so the float sums, and with them the image, are bit for
bit those of the depth-first kernel.
"""

import functools

import warp as wp

from .render import (
    IntStack,
    Lights,
    Lit,
    Materials,
    PacketPass,
    PixelOut,
    Shading,
    Children,
    Counters,
    bounce,
    count,
    direct_light,
    emit_children,
    no_occluders,
    surface_at,
    trace_at_depth,
    work_of,
)
from .strands import strand_range
from .traverse import hit_triangle
from .types import MISS, BvhArrays, Switches
from .wide import WideArrays


@wp.struct
class Batch:
    """The rays of one bounce, and the order to trace them in (a permutation of their indices)."""

    org: wp.array(dtype=wp.vec3)
    dir: wp.array(dtype=wp.vec3)
    w: wp.array(dtype=wp.vec3)
    order: wp.array(dtype=wp.int32)


@wp.struct
class RayOut:
    """What each secondary ray adds to its pixel, indexed like the batch (not like its order)."""

    color: wp.array(dtype=wp.vec3)  # its term of the pixel's colour
    adds: wp.array(dtype=wp.int32)  # 1 when it has one (a glass hit adds none)
    work: wp.array(dtype=wp.vec4i)  # its own nodes, leaves, tests, 1
    shadow: wp.array(dtype=wp.vec4i)  # its shadow rays' nodes, leaves, tests, rays
    occ: wp.array(dtype=wp.int32)  # of those, answered by OCC
    prim: wp.array(dtype=wp.int32)  # the ray's hit triangle, -1 on a miss
    t: wp.array(dtype=float)  # its hit distance (T_FAR on a miss)


@functools.lru_cache(maxsize=None)
def bounce_kernel(occ_cache: str = "triangle"):
    """Trace and shade one bounce's batch in strands of its order; seeds and OCC state run along each strand."""
    light = direct_light(False, occ_cache)

    def kernel(
        # In:
        bvh: BvhArrays,
        wide: WideArrays,
        mats: Materials,
        lights: Lights,
        sw: Switches,
        leaf_range: wp.array(dtype=wp.vec2i),
        shading: Shading,
        batch: Batch,
        depth: int,  # of the batch's rays (1: spawned at the primary hits)
        # Out:
        rays_out: RayOut,
        kids: Children,  # 2 slots per ray of the batch, ``live`` zeroed beforehand
        strand: int,
        strand_offset: int,
        strand_stride: int,
    ):
        rng = strand_range(wp.tid(), strand, strand_offset, strand_stride, batch.order.shape[0])
        prev = int(MISS)
        occluder = no_occluders()
        for k in range(rng[0], rng[1]):
            i = batch.order[k]
            dir, weight = batch.dir[i], batch.w[i]
            h = trace_at_depth(bvh, wide, sw, batch.org[i], dir, depth, prev)
            prev = h.slot
            lit = Lit()
            lit.occluder = occluder
            color = wp.cw_mul(weight, shading.background)
            adds = int(1)
            if h.slot >= 0:
                s = surface_at(bvh, mats, h.slot, h.u, h.v, dir)
                adds = 0
                if s.local > 0.0:
                    lit = wp.static(light)(bvh, wide, leaf_range, lights, sw, shading, s, dir, depth, 0, PacketPass(),
                                           occluder, lit.shad)
                    occluder = lit.occluder
                    color = wp.cw_mul(weight, lit.color) * s.local
                    adds = 1
                if depth + 1 <= shading.max_depth:
                    emit_children(kids, i, bounce(s, dir, weight, shading.eps), bvh.prim_id[h.slot])
            rays_out.color[i] = color
            rays_out.adds[i] = adds
            rays_out.work[i] = work_of(count(Counters(), h.nodes, h.leaves, h.tests))
            rays_out.shadow[i] = work_of(lit.shad)
            rays_out.occ[i] = lit.occ_hits
            rays_out.prim[i] = hit_triangle(bvh, h.slot)
            rays_out.t[i] = h.t

    kernel.__name__ = kernel.__qualname__ = f"bounce_{occ_cache}"
    return wp.kernel(kernel, enable_backward=False, module="unique")


@wp.kernel(enable_backward=False)
def compact_kernel(
    # In: a batch's children (2 slots per parent), their live flags' exclusive prefix sum, the next batch's first id
    kids: Children,
    index: wp.array(dtype=wp.int32),
    base: int,
    # Out: the next batch (live children in slot order), each parent's two child ids (-1: none)
    next_out: Batch,
    parent_out: wp.array(dtype=wp.int32),
    links_out: wp.array(dtype=wp.vec2i),
):
    """Pack the live children into the next batch and link each parent to their global ids."""
    i = wp.tid()
    first = int(-1)
    second = int(-1)
    for c in range(2):
        j = 2 * i + c
        if kids.live[j] != 0:
            dst = index[j]
            next_out.org[dst] = kids.org[j]
            next_out.dir[dst] = kids.dir[j]
            next_out.w[dst] = kids.w[j]
            parent_out[dst] = kids.parent[j]
            if c == 0:
                first = base + dst
            else:
                second = base + dst
    links_out[i] = wp.vec2i(first, second)


@wp.kernel(enable_backward=False)
def gather_kernel(
    # In: each pixel's primary children, each secondary ray's children (global ids, -1: none), what each ray adds
    roots: wp.array(dtype=wp.vec2i),
    links: wp.array(dtype=wp.vec2i),
    rays: RayOut,
    # In/out: the primary kernel's pixel outputs, completed with the secondary rays'
    out: PixelOut,
):
    """Each pixel's colour summed over its ray tree depth first, as the render kernel sums it, and its work."""
    px = wp.tid()
    color = out.image[px]
    shadow = out.shadow[px]
    occ = out.occ[px]
    secondary = wp.vec4i(0)
    stack = IntStack()
    sp = int(0)
    l = roots[px]
    while True:
        if l[1] >= 0:  # pushed first, popped second
            stack[sp] = l[1]
            sp += 1
        if l[0] >= 0:
            stack[sp] = l[0]
            sp += 1
        if sp == 0:
            break
        sp -= 1
        g = stack[sp]
        if rays.adds[g] != 0:
            color += rays.color[g]
        secondary += rays.work[g]
        shadow += rays.shadow[g]
        occ += rays.occ[g]
        l = links[g]
    out.image[px] = color
    out.secondary[px] = secondary
    out.shadow[px] = shadow
    out.occ[px] = occ
