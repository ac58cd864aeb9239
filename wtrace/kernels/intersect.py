"""Ray set-up, slab test and watertight ray/triangle test (Woop, Benthin, Wald 2013)."""

import warp as wp

from .types import T_FAR, Ray


#: Conservative slab exit scaling, 1 + 2 * gamma(3) (Ize 2013), so rounding never culls a box holding a hit.
SLAB_EPS = wp.constant(1.0000003576)


@wp.func
def safe_inverse(d: float) -> float:
    """1 / d for the slab test: +inf for an exactly zero d, +-1e30 for a tiny one (|d| < 1e-30).

    A zero component means the ray never leaves the plane it starts in, so
    the slab must say "inside forever" (+-inf) or "never": with a finite
    inverse, a ray lying in a box face's plane gets ``(face - o) * 1e30``,
    which is tiny (or 0) and ends the box at t ~ 0.  The boxes are stored one
    ulp out (``accel.bvh.padded_boxes``), so a ray inside the closed box has
    ``face - o != 0`` and gets +-inf exactly; ``0 * inf = NaN`` only when the
    origin lies outside the box by that ulp, where the slab functions'
    selects make it a miss or a (conservative) visit, never a lost hit.
    """
    if d == 0.0:
        return wp.inf
    if wp.abs(d) < 1.0e-30:
        if d < 0.0:
            return -1.0e30
        return 1.0e30
    return 1.0 / d


@wp.func
def make_ray(org: wp.vec3, dir: wp.vec3) -> Ray:
    r = Ray()
    r.org = org
    r.dir = dir
    ok = int(1)
    for k in range(3):
        # x - x == 0 exactly when x is finite (cheaper than a call to isfinite).
        if not (org[k] - org[k] == 0.0 and dir[k] - dir[k] == 0.0):
            ok = 0
    if ok == 1 and dir[0] == 0.0 and dir[1] == 0.0 and dir[2] == 0.0:
        ok = 0  # only an exactly zero direction: tiny ones (1e-30) are valid rays
    r.valid = ok
    if ok == 0:
        r.org = wp.vec3(0.0)
        r.dir = wp.vec3(0.0, 0.0, 1.0)
    d = r.dir
    r.inv_dir = wp.vec3(safe_inverse(d[0]), safe_inverse(d[1]), safe_inverse(d[2]))
    # Watertight set-up: kz is the dominant axis; swap kx, ky to keep winding.
    kz = int(0)
    if wp.abs(d[1]) > wp.abs(d[kz]):
        kz = 1
    if wp.abs(d[2]) > wp.abs(d[kz]):
        kz = 2
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    if d[kz] < 0.0:
        tmp = kx
        kx = ky
        ky = tmp
    r.kx = kx
    r.ky = ky
    r.kz = kz
    r.shear = wp.vec3(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz])
    return r


@wp.func
def fmin(a: float, b: float) -> float:
    # Plain select: slab operands are never NaN (finite rays, finite inverse).
    return wp.where(a < b, a, b)


@wp.func
def fmax(a: float, b: float) -> float:
    return wp.where(a > b, a, b)


@wp.func
def slab_entry(ray: Ray, lo: wp.vec3, hi: wp.vec3, t_min: float, t_max: float) -> float:
    """Entry distance of the ray into box [lo, hi] within [t_min, t_max], or T_FAR if it misses."""
    tx0 = (lo[0] - ray.org[0]) * ray.inv_dir[0]
    tx1 = (hi[0] - ray.org[0]) * ray.inv_dir[0]
    ty0 = (lo[1] - ray.org[1]) * ray.inv_dir[1]
    ty1 = (hi[1] - ray.org[1]) * ray.inv_dir[1]
    tz0 = (lo[2] - ray.org[2]) * ray.inv_dir[2]
    tz1 = (hi[2] - ray.org[2]) * ray.inv_dir[2]
    t_near = fmax(fmax(fmin(tx0, tx1), fmin(ty0, ty1)), fmax(fmin(tz0, tz1), t_min))
    t_far = fmin(fmin(fmax(tx0, tx1), fmax(ty0, ty1)), fmax(tz0, tz1))
    # Widen the exit away from the origin whatever its sign (a negative tmin reaches boxes behind).
    t_far = wp.where(t_far > 0.0, t_far * SLAB_EPS, t_far / SLAB_EPS)
    t_far = fmin(t_far, t_max)
    if t_near <= t_far:
        return t_near
    return T_FAR


@wp.func
def pick(v: wp.vec3, k: int) -> float:
    # Component k by selects: dynamic indexing would spill v to memory.
    return wp.where(k == 0, v[0], wp.where(k == 1, v[1], v[2]))


@wp.func
def permute(v: wp.vec3, kx: int, ky: int, kz: int) -> wp.vec3:
    return wp.vec3(pick(v, kx), pick(v, ky), pick(v, kz))


@wp.func
def sheared(ray: Ray, p: wp.vec3) -> wp.vec3:
    """Vertex ``p`` in the ray's watertight frame: (x, y) sheared onto the ray, z scaled by Sz."""
    return shear_vertex(permute(p - ray.org, ray.kx, ray.ky, ray.kz), ray.shear)


@wp.func
def shear_vertex(q: wp.vec3, sh: wp.vec3) -> wp.vec3:
    """A vertex relative to the origin, on the ray's axes, in the watertight frame (x, y sheared, z scaled)."""
    return wp.vec3(q[0] - sh[0] * q[2], q[1] - sh[1] * q[2], sh[2] * q[2])


@wp.func
def edge_functions(A: wp.vec3, B: wp.vec3, C: wp.vec3) -> wp.vec3:
    """(U, V, W) of sheared vertices: a shared edge gives neighbours the same value, negated."""
    U = C[0] * B[1] - C[1] * B[0]
    V = A[0] * C[1] - A[1] * C[0]
    W = B[0] * A[1] - B[1] * A[0]
    if U == 0.0 or V == 0.0 or W == 0.0:
        return edge_functions64(A, B, C)  # on an edge: double precision, so shared edges are watertight
    return wp.vec3(U, V, W)


@wp.func(inline=False)
def edge_functions64(A: wp.vec3, B: wp.vec3, C: wp.vec3) -> wp.vec3:
    """:func:`edge_functions` in double precision (rare), out of line to keep the leaf loops' float32 path short."""
    U = float(wp.float64(C[0]) * wp.float64(B[1]) - wp.float64(C[1]) * wp.float64(B[0]))
    V = float(wp.float64(A[0]) * wp.float64(C[1]) - wp.float64(A[1]) * wp.float64(C[0]))
    W = float(wp.float64(B[0]) * wp.float64(A[1]) - wp.float64(B[1]) * wp.float64(A[0]))
    return wp.vec3(U, V, W)


def _gamma(n: int, u: float = 2.0**-24) -> float:
    """pbrt's gamma(n) = n u / (1 - n u): the bound on n roundings' relative error (u: float32's, or double's)."""
    return n * u / (1.0 - n * u)


#: Rounding bounds of the triangle test, float32 and double (pbrt-v4 ``IntersectTriangle``'s error analysis).
GAMMA2 = wp.constant(_gamma(2))
D_GAMMA2 = wp.constant(wp.float64(_gamma(2, 2.0**-53)))
D_GAMMA3 = wp.constant(wp.float64(_gamma(3, 2.0**-53)))
D_GAMMA5 = wp.constant(wp.float64(_gamma(5, 2.0**-53)))
#: float32's unit roundoff.
UNIT32 = wp.constant(2.0**-24)
#: The float32 t is refined in double precision when its first-order error may exceed this
#: fraction of t: below the walks' culling slack (CULL_REL = 1e-5), so a box never culls a
#: triangle whose reported t lies before the box (sponza's camera: 5 % of the hits refined).
T_REFINE_REL = wp.constant(2.0**-17)


@wp.func
def edge_nearest(px: wp.float64, py: wp.float64, qx: wp.float64, qy: wp.float64) -> wp.vec2d:
    """(s, squared distance) of the point p + s (q - p), s in [0, 1], nearest the 2-D origin."""
    ex = qx - px
    ey = qy - py
    ll = ex * ex + ey * ey
    s = wp.float64(0.0)
    if ll > wp.float64(0.0):
        s = wp.min(wp.max(-(px * ex + py * ey) / ll, wp.float64(0.0)), wp.float64(1.0))
    x = px + s * ex
    y = py + s * ey
    return wp.vec2d(s, x * x + y * y)


@wp.func
def refined_hit(a: wp.vec3, b: wp.vec3, c: wp.vec3, po: wp.vec3, pd: wp.vec3, k: wp.vec3i, t32: float,
                u32: float, v32: float) -> wp.vec4:
    """(t, u, v, error bound of t) of a hit the float32 test found, recomputed in double precision (:func:`refine`).

    The ray's frame (axes ``k``) with its shear in double from the direction
    on those axes ``pd`` (the float32 shear's rounding tilts the ray, which
    moves t a lot on a triangle met at a grazing angle); the vertices
    relative to the origin on the axes ``po`` exact.  The point is kept on
    the triangle: the float32 test decided it is a hit, so where double says
    the ray passes a rounding-level distance outside, the hit is the point of
    the triangle's edges nearest the ray (the plane's t would leave the
    triangle's box for a ray met at a grazing angle).  Left as float32
    (bound 0) when the double determinant vanishes.
    """
    dz = wp.float64(pd[2])
    Sx = wp.float64(pd[0]) / dz
    Sy = wp.float64(pd[1]) / dz
    Sz = wp.float64(1.0) / dz
    ox = wp.float64(po[0])
    oy = wp.float64(po[1])
    oz = wp.float64(po[2])
    pa = permute(a, k[0], k[1], k[2])
    pb = permute(b, k[0], k[1], k[2])
    pc = permute(c, k[0], k[1], k[2])
    qaz = wp.float64(pa[2]) - oz
    qbz = wp.float64(pb[2]) - oz
    qcz = wp.float64(pc[2]) - oz
    ax = wp.float64(pa[0]) - ox - Sx * qaz
    ay = wp.float64(pa[1]) - oy - Sy * qaz
    bx = wp.float64(pb[0]) - ox - Sx * qbz
    by = wp.float64(pb[1]) - oy - Sy * qbz
    cx = wp.float64(pc[0]) - ox - Sx * qcz
    cy = wp.float64(pc[1]) - oy - Sy * qcz
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    U = cx * by - cy * bx
    V = ax * cy - ay * cx
    W = bx * ay - by * ax
    det = U + V + W
    if det == zero:
        return wp.vec4(t32, u32, v32, 0.0)
    if U * det < zero or V * det < zero or W * det < zero:
        # Outside by rounding: the triangle's point nearest the ray, on one of its edges.
        e = edge_nearest(bx, by, cx, cy)  # b -> c
        best = e[1]
        u = one - e[0]
        v = e[0]
        e = edge_nearest(cx, cy, ax, ay)  # c -> a
        if e[1] < best:
            best = e[1]
            u = zero
            v = one - e[0]
        e = edge_nearest(ax, ay, bx, by)  # a -> b
        if e[1] < best:
            u = e[0]
            v = zero
        U = (one - u - v) * det
        V = u * det
        W = v * det
    T = (U * qaz + V * qbz + W * qcz) * Sz
    # pbrt-v4's deltaT with double's rounding (x2 for the final float32 rounding of t).
    max_x = wp.max(wp.max(wp.abs(ax), wp.abs(bx)), wp.abs(cx))
    max_y = wp.max(wp.max(wp.abs(ay), wp.abs(by)), wp.abs(cy))
    max_qz = wp.max(wp.max(wp.abs(qaz), wp.abs(qbz)), wp.abs(qcz))
    max_z = max_qz * wp.abs(Sz)
    dx = D_GAMMA5 * (max_x + max_qz)
    dy = D_GAMMA5 * (max_y + max_qz)
    de = D_GAMMA2 * max_x * max_y + dy * max_x + dx * max_y
    delta_t = wp.float64(12.0) * (D_GAMMA3 * max_z + de * max_z / wp.abs(det))
    return wp.vec4(float(T / det), float(V / det), float(W / det), float(delta_t))


#: ``watertight``'s last component: a miss, a hit, or a hit whose t ``refine`` must recompute.
MISSED = wp.constant(0.0)
HIT = wp.constant(1.0)
REFINE = wp.constant(2.0)


@wp.func
def in_interval(t: float, t_min: float, t_max: float) -> bool:
    """The one interval rule: ``t_min < t <= t_max``, and t = 0 (a ray starting on the face) when ``t_min`` is 0."""
    return (t > t_min or (t == 0.0 and t_min == 0.0)) and t <= t_max


@wp.func
def watertight(qa: wp.vec3, qb: wp.vec3, qc: wp.vec3, sh: wp.vec3, t_min: float, t_max: float) -> wp.vec4:
    """The one ray/triangle test of every kernel: (t, u, v, HIT) of a hit in the interval (:func:`in_interval`),
    (T_FAR, 0, 0, MISSED) otherwise, or (t, u, v, REFINE): a hit whose t the caller passes through
    :func:`refine` (rare), then checks against the interval.

    ``qa``, ``qb``, ``qc``: the vertices relative to the origin on the ray's
    axes (float32, as the kernels share them: ``permute(a - o)``); ``sh`` the
    shear.  u, v weight vertices b and c.  A zero-area or edge-on triangle
    has det = 0 and is never hit.

    The hit/miss decision is the watertight float32 one (Woop, Benthin, Wald
    2013; double-precision edge functions on an exact zero).  Nothing rejects
    a hit on an intermediate that disagrees with the t finally reported: a
    triangle whose depth range (which holds every t it can report, refined or
    not, within rounding) lies beyond the interval by more than a margin is
    missed; otherwise, where t's rounding error (to first order: the
    vertices' rounding in the ray's frame times the depth's slope over the
    triangle, plus the edge functions' and the depths' own) may exceed
    ``T_REFINE_REL`` of t (a sliver whose det is rounding noise, a grazing
    hit, t near 0) the hit is
    flagged REFINE: :func:`refine` recomputes t in double precision and
    reports a t within its error bound of 0 as exactly 0 (a ray starting on
    the face hits it at t = 0 whatever the rounding: Embree's answer).  An
    unflagged t is farther from 0 than its error, so it is never 0.  The two
    steps are split so that what only the refinement needs (world vertices,
    origin, direction) is gathered by the caller only when it is needed.
    """
    A = shear_vertex(qa, sh)
    B = shear_vertex(qb, sh)
    C = shear_vertex(qc, sh)
    e = edge_functions(A, B, C)
    U = e[0]
    V = e[1]
    W = e[2]
    miss = wp.vec4(T_FAR, 0.0, 0.0, MISSED)
    if (U < 0.0 or V < 0.0 or W < 0.0) and (U > 0.0 or V > 0.0 or W > 0.0):
        return miss
    det = U + V + W
    if det == 0.0:
        return miss
    # Every t this triangle can report lies in its depth range (a convex combination of the depths).
    z_hi = wp.max(wp.max(A[2], B[2]), C[2])
    z_lo = wp.min(wp.min(A[2], B[2]), C[2])
    z_mag = wp.max(z_hi, -z_lo)
    margin = T_REFINE_REL * z_mag
    if z_lo - margin > t_max or z_hi + margin < t_min:
        return miss
    T = U * A[2] + V * B[2] + W * C[2]
    inv_det = 1.0 / det
    t = T * inv_det + 0.0  # + 0: a t of -0 is reported as 0
    # First-order rounding error of t.  Each sheared vertex is off in x and y by at most delta (the
    # rounding of p - o, of the shear and of its product); moving a vertex by delta moves the depth
    # interpolated at the ray by at most |grad z| delta, |grad z| = |n_xy| / |det| for the normal n
    # of the sheared triangle (a sliver or a grazing hit: steep).  The edge functions' own rounding
    # (2 gamma2 max_x max_y each) and the depths' (and T's) add theirs.  Measured on every final
    # hit of the bundled scenes' cameras, this is at least 1.3x the float32 t's error.
    max_x = wp.max(wp.max(wp.abs(A[0]), wp.abs(B[0])), wp.abs(C[0]))
    max_y = wp.max(wp.max(wp.abs(A[1]), wp.abs(B[1])), wp.abs(C[1]))
    max_qz = wp.max(wp.max(wp.abs(qa[2]), wp.abs(qb[2])), wp.abs(qc[2]))
    E1 = B - A
    E2 = C - A
    n_xy = wp.abs(E1[1] * E2[2] - E1[2] * E2[1]) + wp.abs(E1[2] * E2[0] - E1[0] * E2[2])
    delta = UNIT32 * (2.0 * wp.max(max_x, max_y) + 6.0 * max_qz)
    abs_det = wp.abs(det)
    err = n_xy * delta + 6.0 * GAMMA2 * max_x * max_y * (z_hi - z_lo) + 8.0 * UNIT32 * z_mag * abs_det
    if err > T_REFINE_REL * wp.abs(t) * abs_det:
        return wp.vec4(t, V * inv_det, W * inv_det, REFINE)
    if not in_interval(t, t_min, t_max):
        return miss
    return wp.vec4(t, V * inv_det, W * inv_det, HIT)


@wp.func(inline=False)
def refine(r: wp.vec4, a: wp.vec3, b: wp.vec3, c: wp.vec3, po: wp.vec3, pd: wp.vec3, k: wp.vec3i) -> wp.vec4:
    """A :func:`watertight` hit ``r`` flagged REFINE, its t recomputed: world vertices, the ray's origin and
    direction on its axes ``k`` (``permute(o, k)``, ``permute(d, k)``).

    Returns (t, u, v, HIT); a t within its double-precision error bound of 0 is 0.  Out of line
    (``inline=False``, as :func:`edge_functions64`): the rare double-precision code is then one call
    instead of some 300 instructions in every leaf loop.
    """
    p = refined_hit(a, b, c, po, pd, k, r[0], r[1], r[2])
    t = p[0]
    if wp.abs(t) <= p[3]:
        t = 0.0  # within rounding of 0: the ray starts on the face
    return wp.vec4(t + 0.0, p[1], p[2], HIT)


@wp.func
def triangle_hit(ray: Ray, a: wp.vec3, b: wp.vec3, c: wp.vec3, t_min: float, t_max: float) -> wp.vec3:
    """:func:`watertight` (and :func:`refine`) on one ray, in the interval: (t, u, v) of a hit
    (:func:`in_interval`), else t = T_FAR."""
    r = watertight(permute(a - ray.org, ray.kx, ray.ky, ray.kz), permute(b - ray.org, ray.kx, ray.ky, ray.kz),
                   permute(c - ray.org, ray.kx, ray.ky, ray.kz), ray.shear, t_min, t_max)
    if r[3] == REFINE:
        r = refine(r, a, b, c, permute(ray.org, ray.kx, ray.ky, ray.kz), permute(ray.dir, ray.kx, ray.ky, ray.kz),
                   wp.vec3i(ray.kx, ray.ky, ray.kz))
        if not in_interval(r[0], t_min, t_max):
            return wp.vec3(T_FAR, 0.0, 0.0)
    return wp.vec3(r[0], r[1], r[2])  # a miss is (T_FAR, 0, 0)
