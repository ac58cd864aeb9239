"""Secondary rays as batches: spawn the next bounce by the renderer's rule, and sort keys.

``spawn_kernel`` traces one ray per thread (closest hit) and makes the rays
its hit spawns with the render kernel's own ``surface_at`` and ``bounce``
(imported from ``render.py``, not copied), so a batch holds exactly the rays
the renderer traces at that depth.  Child ``2 i`` is the one the renderer
traces first (its ray stack pops the reflected ray of a glass hit before the
refracted one), child ``2 i + 1`` the other.

``sort_keys_kernel`` makes one int64 key per ray for a stable radix sort:
origin Morton code then direction octant, octahedral direction cell then
origin Morton code, or the parent ray's triangle.
"""

import warp as wp

from .intersect import make_ray
from .render import Materials, Shading, bounce, surface_at
from .traverse import traverse
from .types import MISS, T_FAR, BvhArrays


#: Kinds of a spawned ray (``kind_out``): none, reflected (mirror, glass, total internal reflection), refracted.
NO_RAY = wp.constant(-1)
REFLECTION = wp.constant(0)
REFRACTION = wp.constant(1)

SORT_MORTON = wp.constant(0)
SORT_DIRECTION = wp.constant(1)
SORT_PARENT = wp.constant(2)


@wp.kernel
def spawn_kernel(
    # In (one ray per thread):
    bvh: BvhArrays,
    mats: Materials,
    shading: Shading,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    # Out: the ray's triangle (-1 on a miss), and its children 2i, 2i+1 in the renderer's tracing order
    prim_out: wp.array(dtype=wp.int32),
    org_out: wp.array(dtype=wp.vec3),
    dir_out: wp.array(dtype=wp.vec3),
    kind_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    dir = directions[i]
    h = traverse(bvh, make_ray(origins[i], dir), 0.0, T_FAR, int(MISS), 1, 0)
    kind_out[2 * i] = NO_RAY
    kind_out[2 * i + 1] = NO_RAY
    prim_out[i] = MISS
    if h.slot < 0:
        return
    prim_out[i] = bvh.prim_id[h.slot]
    s = surface_at(bvh, mats, h.slot, h.u, h.v, dir)
    b = bounce(s, dir, wp.vec3(1.0), shading.eps)
    if b.count == 2:
        # The render kernel pushes ray 0 (refracted) then ray 1 (reflected) and pops ray 1 first.
        org_out[2 * i] = b.org1
        dir_out[2 * i] = b.dir1
        kind_out[2 * i] = REFLECTION
        org_out[2 * i + 1] = b.org0
        dir_out[2 * i + 1] = b.dir0
        kind_out[2 * i + 1] = REFRACTION
    elif b.count == 1:
        org_out[2 * i] = b.org0
        dir_out[2 * i] = b.dir0
        kind_out[2 * i] = REFLECTION  # a mirror, or glass under total internal reflection


@wp.func
def spread3(x: wp.int64, bits: int) -> wp.int64:
    """The low ``bits`` bits of ``x`` spread to every third bit."""
    out = wp.int64(0)
    one = wp.int64(1)
    for b in range(bits):
        out = out | (((x >> wp.int64(b)) & one) << wp.int64(3 * b))
    return out


@wp.func
def morton3(p: wp.vec3, lo: wp.vec3, inv_extent: wp.vec3, bits: int) -> wp.int64:
    """Morton code of ``p`` in the box from ``lo`` (``inv_extent``: 1 / its sides), ``bits`` bits per axis."""
    cells = float((1 << bits) - 1)
    code = wp.int64(0)
    for a in range(3):
        f = wp.clamp((p[a] - lo[a]) * inv_extent[a], 0.0, 1.0)
        q = wp.int64(int(f * cells))
        code = code | (spread3(q, bits) << wp.int64(2 - a))
    return code


@wp.func
def octahedral_cell(d: wp.vec3, bits: int) -> wp.int64:
    """Cell of unit ``d`` on a ``2**bits`` x ``2**bits`` octahedral map of the sphere."""
    s = wp.abs(d[0]) + wp.abs(d[1]) + wp.abs(d[2])
    x = d[0] / s
    y = d[1] / s
    if d[2] < 0.0:
        ox = (1.0 - wp.abs(y)) * wp.where(x >= 0.0, 1.0, -1.0)
        oy = (1.0 - wp.abs(x)) * wp.where(y >= 0.0, 1.0, -1.0)
        x = ox
        y = oy
    cells = float((1 << bits) - 1)
    qx = wp.int64(int(wp.clamp(0.5 * (x + 1.0), 0.0, 1.0) * cells))
    qy = wp.int64(int(wp.clamp(0.5 * (y + 1.0), 0.0, 1.0) * cells))
    return (qy << wp.int64(bits)) | qx


@wp.kernel
def sort_keys_kernel(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    parent: wp.array(dtype=wp.int32),
    lo: wp.vec3,
    inv_extent: wp.vec3,
    mode: int,
    # Out (the arrays are 2 R long, as radix_sort_pairs needs; the first R are set):
    keys: wp.array(dtype=wp.int64),
    values: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    o = origins[i]
    d = directions[i]
    key = wp.int64(0)
    if mode == SORT_MORTON:
        octant = wp.int64(wp.where(d[0] < 0.0, 4, 0) + wp.where(d[1] < 0.0, 2, 0) + wp.where(d[2] < 0.0, 1, 0))
        key = (morton3(o, lo, inv_extent, 20) << wp.int64(3)) | octant
    elif mode == SORT_DIRECTION:
        key = (octahedral_cell(d, 8) << wp.int64(45)) | morton3(o, lo, inv_extent, 15)
    else:
        key = wp.int64(parent[i])
    keys[i] = key
    values[i] = i
