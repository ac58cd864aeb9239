"""Collapse of the binary tree into a wide one, as Warp kernels (``wtrace.accel.wide`` drives them).

:func:`plan_kernel` is one sequential pass, top-down in creation order: each
wide node takes its binary node's two children and keeps opening its
largest-area interior child until it holds ``width`` (or only leaves are
left), and writes its children's references.  With a stack ``cap`` it opens
a child only while the walk's stack provably stays within the cap below it
(the rebuild of a tree too deep for the plain collapse).  :func:`fill_kernel`
then writes, one thread per wide node, the children's boxes as six rows of
``width`` floats and the per-octant child order the walk pushes in.
"""

import functools

import warp as wp

from ..base import limits
from .types import ChildBoxes

NO_CHILD = wp.constant(limits.NO_CHILD)
LEAF_COUNT_BITS = wp.constant(limits.LEAF_COUNT_BITS)


@wp.func
def half_area(m: ChildBoxes, row: int) -> wp.float64:
    """Half surface area of the box in rows ``row`` (lo), ``row + 1`` (hi) of ``m``, in float64."""
    dx = wp.float64(m[row + 1, 0]) - wp.float64(m[row, 0])
    dy = wp.float64(m[row + 1, 1]) - wp.float64(m[row, 1])
    dz = wp.float64(m[row + 1, 2]) - wp.float64(m[row, 2])
    return dx * dy + dy * dz + dz * dx


@wp.func
def leaf_ref(first: int, count: int) -> int:
    """The child reference of a leaf: first slot and count packed below -1."""
    return -2 - ((first << LEAF_COUNT_BITS) | (count - 1))


@wp.kernel(enable_backward=False)
def height_kernel(link: wp.array(dtype=wp.vec2i), height: wp.array(dtype=wp.int32)):
    """Binary height of every node (leaf 0), one thread bottom-up (children follow their parent)."""
    n = link.shape[0]
    for k in range(n):
        b = n - 1 - k
        h = int(0)
        if link[b][1] == 0:
            h = 1 + wp.max(height[b + 1], height[link[b][0]])
        height[b] = h


@functools.lru_cache(maxsize=None)
def opening(width: int):
    """(``largest_interior``, ``fits_below``) of a wide node's ``width`` children, for the plan kernel."""
    VecI = wp.types.vector(length=width, dtype=wp.int32)
    VecD = wp.types.vector(length=width, dtype=wp.float64)

    def largest_interior(link: wp.array(dtype=wp.vec2i), kid: VecI, area: VecD, n: int) -> int:
        """The first of the largest-area interior children, -1 when all ``n`` are leaves."""
        best = int(-1)
        best_area = wp.float64(-1.0)
        for j in range(n):
            if link[kid[j]][1] == 0 and area[j] > best_area:
                best = j
                best_area = area[j]
        return best

    def fits_below(link: wp.array(dtype=wp.vec2i), height: wp.array(dtype=wp.int32), kid: VecI, n: int, best: int,
                   occ: int, cap: int) -> bool:
        """Whether opening child ``best`` keeps every path below within ``cap`` stack entries: occupancy +
        children + the deepest binary height left (each level below may leave one entry behind)."""
        c = kid[best]
        deepest = wp.max(height[c + 1], height[link[c][0]])
        for j in range(n):
            if j != best:
                deepest = wp.max(deepest, height[kid[j]])
        return occ + n + 1 + deepest <= cap

    for f in (largest_interior, fits_below):
        f.__name__ = f.__qualname__ = f"{f.__name__}_{width}"
    return wp.func(largest_interior), wp.func(fits_below)


@functools.lru_cache(maxsize=None)
def plan_kernel(width: int):
    """The sequential collapse for ``width`` children per node.

    Writes per wide node ``k`` its children's references ``ref[k]`` (wide node,
    leaf, or NO_CHILD) and where their boxes are stored ``src[k]`` (binary
    parent * 2 + side); ``out`` gets (wide nodes, stack the walk needs).
    """
    VecI = wp.types.vector(length=width, dtype=wp.int32)
    VecD = wp.types.vector(length=width, dtype=wp.float64)
    largest_interior, fits_below = opening(width)

    def kernel(link: wp.array(dtype=wp.vec2i), child_box: wp.array(dtype=ChildBoxes),
               height: wp.array(dtype=wp.int32), cap: int,
               ref: wp.array2d(dtype=wp.int32), src: wp.array2d(dtype=wp.int32),
               queue: wp.array(dtype=wp.int32), occ: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.int32)):
        queue[0] = 0
        occ[0] = 0
        m = int(1)
        need = int(0)
        k = int(0)
        while k < m:
            b = queue[k]
            kid = VecI()  # binary node of each child
            where = VecI()  # parent * 2 + side: the row pair of child_box holding its box
            area = VecD()
            boxes = child_box[b]
            kid[0] = b + 1
            kid[1] = link[b][0]
            where[0] = 2 * b
            where[1] = 2 * b + 1
            area[0] = half_area(boxes, 0)
            area[1] = half_area(boxes, 2)
            n = int(2)
            while n < wp.static(width):
                best = wp.static(largest_interior)(link, kid, area, n)
                if best < 0:
                    break
                if cap > 0 and not wp.static(fits_below)(link, height, kid, n, best, occ[k], cap):
                    break
                c = kid[best]
                cb = child_box[c]
                for j in range(n - 1, best, -1):
                    kid[j + 1] = kid[j]
                    where[j + 1] = where[j]
                    area[j + 1] = area[j]
                kid[best] = c + 1
                kid[best + 1] = link[c][0]
                where[best] = 2 * c
                where[best + 1] = 2 * c + 1
                area[best] = half_area(cb, 0)
                area[best + 1] = half_area(cb, 2)
                n += 1
            need = wp.max(need, occ[k] + n)
            for j in range(wp.static(width)):
                r = NO_CHILD
                s = int(-1)
                if j < n:
                    c = kid[j]
                    s = where[j]
                    if link[c][1] > 0:
                        r = leaf_ref(link[c][0], link[c][1])
                    else:
                        r = m
                        queue[m] = c
                        occ[m] = occ[k] + n - 1
                        m += 1
                ref[k, j] = r
                src[k, j] = s
            k += 1
        out[0] = m
        out[1] = need

    kernel.__name__ = kernel.__qualname__ = f"collapse_plan_{width}"
    return wp.kernel(kernel, enable_backward=False, module="unique")


@functools.lru_cache(maxsize=None)
def fill_kernel(width: int):
    """Boxes (six rows of ``width`` floats per node) and octant orders of the planned wide nodes.

    The order of octant ``o`` (bit a set: the ray's direction is negative on
    axis a) lists the children nearest first by their centres projected on
    the octant's diagonal, empty slots last, ``log2(width)`` bits per position.
    """
    VecF = wp.types.vector(length=width, dtype=wp.float32)
    VecI = wp.types.vector(length=width, dtype=wp.int32)
    bits = width.bit_length() - 1

    def kernel(child_box: wp.array(dtype=ChildBoxes), ref: wp.array2d(dtype=wp.int32), src: wp.array2d(dtype=wp.int32),
               boxes: wp.array(dtype=VecF), order: wp.array2d(dtype=wp.int32)):
        k = wp.tid()
        rows = VecF()
        cx = VecF()
        cy = VecF()
        cz = VecF()
        for r in range(6):
            rows = VecF()
            for j in range(wp.static(width)):
                s = src[k, j]
                if s >= 0:
                    m = child_box[s >> 1]
                    side = 2 * (s & 1)
                    rows[j] = m[side + r // 3, r % 3]
            boxes[6 * k + r] = rows
        for j in range(wp.static(width)):
            s = src[k, j]
            if s >= 0:
                m = child_box[s >> 1]
                side = 2 * (s & 1)
                cx[j] = m[side, 0] + m[side + 1, 0]
                cy[j] = m[side, 1] + m[side + 1, 1]
                cz[j] = m[side, 2] + m[side + 1, 2]
        for octant in range(8):
            sx = wp.where((octant & 1) != 0, -1.0, 1.0)
            sy = wp.where((octant & 2) != 0, -1.0, 1.0)
            sz = wp.where((octant & 4) != 0, -1.0, 1.0)
            lane = VecI()
            key = VecF()
            for j in range(wp.static(width)):
                lane[j] = j
                key[j] = wp.where(ref[k, j] == NO_CHILD, 3.4e38, sx * cx[j] + sy * cy[j] + sz * cz[j])
            for a in range(1, wp.static(width)):  # stable insertion sort of the lanes by key
                kk = key[a]
                ll = lane[a]
                b = a - 1
                while b >= 0 and key[b] > kk:
                    key[b + 1] = key[b]
                    lane[b + 1] = lane[b]
                    b -= 1
                key[b + 1] = kk
                lane[b + 1] = ll
            code = int(0)
            for j in range(wp.static(width)):
                code = code | (lane[j] << (wp.static(bits) * j))
            order[k, octant] = code

    kernel.__name__ = kernel.__qualname__ = f"collapse_fill_{width}"
    return wp.kernel(kernel, enable_backward=False, module="unique")
