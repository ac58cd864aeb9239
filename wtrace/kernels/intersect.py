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
    q = permute(p - ray.org, ray.kx, ray.ky, ray.kz)
    return wp.vec3(q[0] - ray.shear[0] * q[2], q[1] - ray.shear[1] * q[2], ray.shear[2] * q[2])


@wp.func
def edge_functions(A: wp.vec3, B: wp.vec3, C: wp.vec3) -> wp.vec3:
    """(U, V, W) of sheared vertices: a shared edge gives neighbours the same value, negated."""
    U = C[0] * B[1] - C[1] * B[0]
    V = A[0] * C[1] - A[1] * C[0]
    W = B[0] * A[1] - B[1] * A[0]
    if U == 0.0 or V == 0.0 or W == 0.0:
        # Fall back to double precision on edges so shared edges are watertight.
        U = float(wp.float64(C[0]) * wp.float64(B[1]) - wp.float64(C[1]) * wp.float64(B[0]))
        V = float(wp.float64(A[0]) * wp.float64(C[1]) - wp.float64(A[1]) * wp.float64(C[0]))
        W = float(wp.float64(B[0]) * wp.float64(A[1]) - wp.float64(B[1]) * wp.float64(A[0]))
    return wp.vec3(U, V, W)


@wp.func
def triangle_hit(ray: Ray, a: wp.vec3, b: wp.vec3, c: wp.vec3, t_min: float, t_max: float) -> wp.vec3:
    """Watertight test: (t, u, v) of a hit with t_min < t <= t_max, else t = T_FAR.

    u, v weight vertices b and c (hit = (1 - u - v) a + u b + v c).  A
    zero-area or edge-on triangle has det = 0 and is never hit.
    """
    A = sheared(ray, a)
    B = sheared(ray, b)
    C = sheared(ray, c)
    e = edge_functions(A, B, C)
    U = e[0]
    V = e[1]
    W = e[2]
    miss = wp.vec3(T_FAR, 0.0, 0.0)
    if (U < 0.0 or V < 0.0 or W < 0.0) and (U > 0.0 or V > 0.0 or W > 0.0):
        return miss
    det = U + V + W
    if det == 0.0:
        return miss
    T = U * A[2] + V * B[2] + W * C[2]
    inv_det = 1.0 / det
    t = T * inv_det
    if not (t > t_min and t <= t_max):
        return miss
    return wp.vec3(t, V * inv_det, W * inv_det)
