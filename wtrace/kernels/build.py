"""Binned-SAH BVH builder as one sequential Warp kernel, plus the per-slice kernels that feed it.

Warp runs a CPU launch on one thread; a one-thread launch gives compiled
speed to an inherently sequential top-down build without C++ of our own.
Nodes are emitted depth-first, straight into the layout the traversal
kernels read: popping the left child right after its parent makes it node
``parent + 1``; the right child's id is written back into its parent's
``node_link`` when it is popped, and a split writes both children's boxes,
padded one float outward, into the parent's ``child_box``.  The kernel can stop
after one node's split, so that the top levels are split one node at a time
with their bins gathered over several threads (``bin_slice_kernel``), and the
subtrees below build concurrently from Python threads (Warp releases the
GIL); ``wtrace.accel.builder`` stitches them into the same depth-first order.
Triangle boxes are partitioned in place together with their ids, so every
pass over a node's triangles reads memory sequentially.
"""

import warp as wp

from ..base.limits import STACK_SIZE, T_FAR
from .types import BinBox, ChildBoxes


#: Empty-box sentinel (boxes are finite: inputs are validated).
BIG = wp.constant(T_FAR)
#: Deepest node the builder creates; deeper nodes become leaves, so every tree fits the traversal stack.
MAX_BUILD_DEPTH = wp.constant(STACK_SIZE - 4)


@wp.func
def at(i: int) -> int:
    """``i`` itself for every index the builder makes (all are >= 0), in a form the compiler can see is >= 0.

    Warp's array access wraps negative indices; with the sign bit masked off
    that branch-free wrap is dropped (the binning loop runs about 12 % faster).
    """
    return i & 0x7FFFFFFF


@wp.func
def vmin(a: wp.vec3, b: wp.vec3) -> wp.vec3:
    # Plain selects: boxes are finite (inputs are validated), so no NaN rules are needed.
    return wp.vec3(wp.where(a[0] < b[0], a[0], b[0]), wp.where(a[1] < b[1], a[1], b[1]), wp.where(a[2] < b[2], a[2], b[2]))


@wp.func
def vmax(a: wp.vec3, b: wp.vec3) -> wp.vec3:
    return wp.vec3(wp.where(a[0] > b[0], a[0], b[0]), wp.where(a[1] > b[1], a[1], b[1]), wp.where(a[2] > b[2], a[2], b[2]))


#: A padded box face moves by 0.625 of its coordinate's ulp (5 * 2^-26 relative; at least 0.625 of the
#: smallest subnormal), computed in float64: rounding back to float32 then lands on the neighbouring float.
PAD_REL = wp.constant(wp.float64(5.0 * 2.0**-26))
PAD_MIN = wp.constant(wp.float64(5.0 * 2.0**-152))


@wp.func
def pad_step(x: float) -> wp.float64:
    d = wp.abs(wp.float64(x)) * PAD_REL
    return wp.where(d > PAD_MIN, d, PAD_MIN)


@wp.func
def pad_down(x: float) -> float:
    """numpy's ``nextafter(x, -inf)`` for finite float32 ``x``: the largest float below it."""
    return wp.float32(wp.float64(x) - pad_step(x))


@wp.func
def pad_up(x: float) -> float:
    """numpy's ``nextafter(x, inf)`` for finite float32 ``x``: the smallest float above it."""
    return wp.float32(wp.float64(x) + pad_step(x))


@wp.func
def padded_lo(v: wp.vec3) -> wp.vec3:
    return wp.vec3(pad_down(v[0]), pad_down(v[1]), pad_down(v[2]))


@wp.func
def padded_hi(v: wp.vec3) -> wp.vec3:
    return wp.vec3(pad_up(v[0]), pad_up(v[1]), pad_up(v[2]))


@wp.func
def has_area(a: wp.vec3, b: wp.vec3, c: wp.vec3) -> bool:
    """Nonzero area, tested in double precision: float32 cross products of tiny triangles underflow."""
    ad = wp.vec3d(wp.float64(a[0]), wp.float64(a[1]), wp.float64(a[2]))
    e1 = wp.vec3d(wp.float64(b[0]), wp.float64(b[1]), wp.float64(b[2])) - ad
    e2 = wp.vec3d(wp.float64(c[0]), wp.float64(c[1]), wp.float64(c[2])) - ad
    n = wp.cross(e1, e2)
    return wp.dot(n, n) > wp.float64(0.0)


@wp.kernel
def gather_boxes_kernel(
    vertices: wp.array(dtype=wp.vec3),
    faces: wp.array(dtype=wp.vec3i),
    first: int,
    last: int,
    # Out: id, box of every indexed triangle of faces[first:last], in id order from row ``first`` on
    # (zero-area triangles leave gaps at the slice's end); the slice's bounds.
    order_out: wp.array(dtype=wp.int32),
    lo_out: wp.array(dtype=wp.vec3),
    hi_out: wp.array(dtype=wp.vec3),
    bounds_out: wp.array2d(dtype=wp.vec3),  # row slot: box lo, hi, (doubled) centroid lo, hi
    count_out: wp.array(dtype=wp.int32),  # [slot]: indexed triangles written
    slot: int,
):
    blo = wp.vec3(BIG)
    bhi = wp.vec3(-BIG)
    clo = wp.vec3(BIG)
    chi = wp.vec3(-BIG)
    k = first
    for i in range(first, last):
        f = faces[i]
        a = vertices[f[0]]
        b = vertices[f[1]]
        c = vertices[f[2]]
        if has_area(a, b, c):
            lo = vmin(vmin(a, b), c)
            hi = vmax(vmax(a, b), c)
            order_out[k] = i
            lo_out[k] = lo
            hi_out[k] = hi
            blo = vmin(blo, lo)
            bhi = vmax(bhi, hi)
            clo = vmin(clo, lo + hi)
            chi = vmax(chi, lo + hi)
            k += 1
    bounds_out[slot, 0] = blo
    bounds_out[slot, 1] = bhi
    bounds_out[slot, 2] = clo
    bounds_out[slot, 3] = chi
    count_out[slot] = k - first


@wp.func
def half_area(lo: wp.vec3, hi: wp.vec3) -> float:
    d = hi - lo
    x = wp.where(d[0] > 0.0, d[0], 0.0)
    y = wp.where(d[1] > 0.0, d[1], 0.0)
    z = wp.where(d[2] > 0.0, d[2], 0.0)
    return x * y + y * z + z * x


@wp.func
def bin_index(c: float, cmin: float, scale: float, bins: int) -> int:
    return wp.clamp(int((c - cmin) * scale), 0, bins - 1)


@wp.func
def bin_scale(nb: int, clo: wp.vec3, chi: wp.vec3) -> wp.vec3:
    """Bins per unit of (doubled) centroid on each axis; 0 on an axis where all centroids coincide."""
    scale = wp.vec3(0.0)
    for axis in range(3):
        ext = chi[axis] - clo[axis]
        if ext > 0.0:
            scale[axis] = float(nb) / ext
    return scale


@wp.func
def push(
    stack: wp.array2d(dtype=wp.int32),
    bounds: wp.array2d(dtype=wp.vec3),
    sp: int,
    start: int,
    count: int,
    parent: int,
    depth: int,
    lo: wp.vec3,
    hi: wp.vec3,
    clo: wp.vec3,
    chi: wp.vec3,
):
    """Queue a node: its triangle range, parent (-1 for a left child), depth, box and centroid box."""
    s = at(sp)
    stack[s, 0] = start
    stack[s, 1] = count
    stack[s, 2] = parent
    stack[s, 3] = depth
    bounds[s, 0] = lo
    bounds[s, 1] = hi
    bounds[s, 2] = clo
    bounds[s, 3] = chi


@wp.func
def min8(a: BinBox, b: BinBox) -> BinBox:
    """Lane-wise min by plain selects (one 8-wide min instruction): grows a box stored as lo and -hi."""
    return BinBox(
        wp.where(a[0] < b[0], a[0], b[0]), wp.where(a[1] < b[1], a[1], b[1]),
        wp.where(a[2] < b[2], a[2], b[2]), wp.where(a[3] < b[3], a[3], b[3]),
        wp.where(a[4] < b[4], a[4], b[4]), wp.where(a[5] < b[5], a[5], b[5]),
        wp.where(a[6] < b[6], a[6], b[6]), wp.where(a[7] < b[7], a[7], b[7]),
    )


@wp.func
def box_area(b: BinBox) -> float:
    """``half_area`` of the box, bit for bit (negation is exact)."""
    return half_area(wp.vec3(b[0], b[1], b[2]), wp.vec3(-b[4], -b[5], -b[6]))


@wp.func
def bin_centroids(
    start: int, end: int, nb: int, clo: wp.vec3, scale: wp.vec3,
    tri_lo: wp.array(dtype=wp.vec3), tri_hi: wp.array(dtype=wp.vec3),
    bin_box: wp.array(dtype=BinBox), box_in: wp.array(dtype=BinBox), bin_count: wp.array(dtype=wp.int32),
):
    """Bin every triangle's centroid on all three axes in one pass, into ``nb`` clear bins per axis.

    ``box_in`` is ``bin_box`` again, a second handle that the boxes are read
    through: with one handle clang turns the min and store into a masked
    store (``vmaskmovps``: lanes stored only where the triangle's box is
    lower), which AMD's Zen 3 runs slowly and cannot forward to the next
    load of the same bin; the whole build took 1.7x as long there.
    """
    for i0 in range(start, end):
        i = at(i0)
        blo = tri_lo[i]
        bhi = tri_hi[i]
        cen = blo + bhi
        box = BinBox(blo[0], blo[1], blo[2], 0.0, -bhi[0], -bhi[1], -bhi[2], 0.0)
        for axis in range(3):
            b = at(axis * nb + bin_index(cen[axis], clo[axis], scale[axis], nb))
            bin_box[b] = min8(box_in[b], box)
            bin_count[b] = bin_count[b] + 1


@wp.func
def clear_bin(b: int, bin_box: wp.array(dtype=BinBox), bin_count: wp.array(dtype=wp.int32)):
    bin_box[at(b)] = BinBox(BIG)
    bin_count[at(b)] = 0


@wp.struct
class Split:
    cost: float  # sum over both sides of half area x triangles
    axis: int  # -1: no usable split (all centroids in one bin)
    bin: int  # first bin of the right side


@wp.func
def no_split() -> Split:
    s = Split()
    s.cost = BIG
    s.axis = -1
    s.bin = 0
    return s


@wp.func
def cheaper(best: Split, cost: float, axis: int, k: int) -> Split:
    """``best``, or the split at bin ``k`` of ``axis`` if it costs strictly less (ties keep the earlier one)."""
    if cost < best.cost:
        s = Split()
        s.cost = cost
        s.axis = axis
        s.bin = k
        return s
    return best


@wp.func
def right_sweep(
    nb: int, bin_box: wp.array(dtype=BinBox), bin_count: wp.array(dtype=wp.int32), right_area: wp.array(dtype=float),
):
    """``right_area[axis * nb + k]``: half area x triangles of bins k.. of each axis (the three axes interleaved)."""
    bx = BinBox(BIG)
    by = BinBox(BIG)
    bz = BinBox(BIG)
    nx = int(0)
    ny = int(0)
    nz = int(0)
    for k in range(nb - 1, 0, -1):
        x = at(k)
        y = at(nb + k)
        z = at(2 * nb + k)
        bx = min8(bx, bin_box[x])
        by = min8(by, bin_box[y])
        bz = min8(bz, bin_box[z])
        nx += bin_count[x]
        ny += bin_count[y]
        nz += bin_count[z]
        right_area[x] = box_area(bx) * float(nx)
        right_area[y] = box_area(by) * float(ny)
        right_area[z] = box_area(bz) * float(nz)


@wp.func
def best_split(
    count: int, nb: int, scale: wp.vec3,
    bin_box: wp.array(dtype=BinBox), bin_count: wp.array(dtype=wp.int32), right_area: wp.array(dtype=float),
) -> Split:
    """The cheapest SAH split: sweep the bins right to left, then left to right (the three axes interleaved).

    Each axis keeps its own best and the axes are compared last, in order, so
    ties go to the lower axis, then the lower bin, as in one axis after another.
    """
    right_sweep(nb, bin_box, bin_count, right_area)
    sx = no_split()
    sy = no_split()
    sz = no_split()
    bx = BinBox(BIG)
    by = BinBox(BIG)
    bz = BinBox(BIG)
    nx = int(0)
    ny = int(0)
    nz = int(0)
    for k in range(1, nb):
        x = at(k - 1)
        y = at(nb + k - 1)
        z = at(2 * nb + k - 1)
        bx = min8(bx, bin_box[x])
        by = min8(by, bin_box[y])
        bz = min8(bz, bin_box[z])
        nx += bin_count[x]
        ny += bin_count[y]
        nz += bin_count[z]
        for b in range(3):  # read for the last time: cleared for the next node
            clear_bin(b * nb + k - 1, bin_box, bin_count)
        if nx > 0 and nx < count:
            sx = cheaper(sx, box_area(bx) * float(nx) + right_area[x + 1], 0, k)
        if ny > 0 and ny < count:
            sy = cheaper(sy, box_area(by) * float(ny) + right_area[y + 1], 1, k)
        if nz > 0 and nz < count:
            sz = cheaper(sz, box_area(bz) * float(nz) + right_area[z + 1], 2, k)
    for axis in range(3):
        clear_bin(axis * nb + nb - 1, bin_box, bin_count)
    best = no_split()
    if scale[0] > 0.0:  # an axis whose centroids all coincide has no split
        best = cheaper(best, sx.cost, sx.axis, sx.bin)
    if scale[1] > 0.0:
        best = cheaper(best, sy.cost, sy.axis, sy.bin)
    if scale[2] > 0.0:
        best = cheaper(best, sz.cost, sz.axis, sz.bin)
    return best


@wp.struct
class Children:
    """Where a partition put the split and both children's boxes and (doubled) centroid boxes."""

    mid: int
    l_lo: wp.vec3
    l_hi: wp.vec3
    l_clo: wp.vec3
    l_chi: wp.vec3
    r_lo: wp.vec3
    r_hi: wp.vec3
    r_clo: wp.vec3
    r_chi: wp.vec3


@wp.func
def partition(
    start: int, end: int, split: Split, nb: int, clo: wp.vec3, scale: wp.vec3,
    order: wp.array(dtype=wp.int32), tri_lo: wp.array(dtype=wp.vec3), tri_hi: wp.array(dtype=wp.vec3),
) -> Children:
    """Partition in place (ids and boxes together), gathering both children's boxes.

    Without a usable split (all centroids in one bin) cut at the median.  The
    triangle at ``i`` is held in registers: a right one is swapped with the one
    at ``j``, which is classified next straight from registers and stored back
    at ``i`` only if it stays left (the order of a swap-at-every-step partition,
    with fewer loads and stores).
    """
    ch = Children()
    ch.l_lo = wp.vec3(BIG)
    ch.l_hi = wp.vec3(-BIG)
    ch.l_clo = wp.vec3(BIG)
    ch.l_chi = wp.vec3(-BIG)
    ch.r_lo = wp.vec3(BIG)
    ch.r_hi = wp.vec3(-BIG)
    ch.r_clo = wp.vec3(BIG)
    ch.r_chi = wp.vec3(-BIG)
    mid = start + (end - start) / 2
    i = int(start)
    j = int(end - 1)
    axis = split.axis
    tl = tri_lo[at(i)]
    th = tri_hi[at(i)]
    tid = int(0)  # the held triangle's id, once it has been read
    moved = int(0)  # 1: the held triangle came from j and is not stored at i yet
    while i <= j:
        cen = tl + th
        left = i < mid
        if axis >= 0:
            left = bin_index(cen[axis], clo[axis], scale[axis], nb) < split.bin
        if left:
            ch.l_lo = vmin(ch.l_lo, tl)
            ch.l_hi = vmax(ch.l_hi, th)
            ch.l_clo = vmin(ch.l_clo, cen)
            ch.l_chi = vmax(ch.l_chi, cen)
            if moved != 0:
                order[at(i)] = tid
                tri_lo[at(i)] = tl
                tri_hi[at(i)] = th
            i += 1
            if i <= j:
                tl = tri_lo[at(i)]
                th = tri_hi[at(i)]
            moved = 0
        else:
            ch.r_lo = vmin(ch.r_lo, tl)
            ch.r_hi = vmax(ch.r_hi, th)
            ch.r_clo = vmin(ch.r_clo, cen)
            ch.r_chi = vmax(ch.r_chi, cen)
            if moved == 0:
                tid = order[at(i)]
            nid = order[at(j)]
            nl = tri_lo[at(j)]
            nh = tri_hi[at(j)]
            order[at(j)] = tid
            tri_lo[at(j)] = tl
            tri_hi[at(j)] = th
            j -= 1
            tid = nid
            tl = nl
            th = nh
            moved = 1
    ch.mid = i
    return ch


@wp.kernel
def build_kernel(
    # In:
    bins: int,
    leaf_size: int,
    traversal_cost: float,
    intersection_cost: float,
    # In/out, permuted together so leaves end up contiguous:
    order: wp.array(dtype=wp.int32),
    tri_lo: wp.array(dtype=wp.vec3),
    tri_hi: wp.array(dtype=wp.vec3),
    # Scratch (3 * bins entries: one row of bins per axis; boxes as lo and negated hi; clear on entry, left clear):
    bin_box: wp.array(dtype=BinBox),
    box_in: wp.array(dtype=BinBox),  # bin_box again: the binning reads it through this handle (``bin_centroids``)
    bin_count: wp.array(dtype=wp.int32),
    right_area: wp.array(dtype=float),
    stack: wp.array2d(dtype=wp.int32),
    bounds: wp.array2d(dtype=wp.vec3),
    # Out, in the traversal kernels' layout (``BvhArrays``):
    node_link: wp.array(dtype=wp.vec2i),  # (right child, 0) for interior nodes, (first slot, count) for leaves
    child_box: wp.array(dtype=ChildBoxes),  # padded children's boxes of interior nodes, zeros for leaves
    total_out: wp.array(dtype=wp.int32),  # nodes written, stack entries left, deepest node's depth
    # In: stop after this many nodes (1: split the root only, for parallel subtrees).
    max_nodes: int,
    # In: 1 when the caller has binned the first node already (over several threads, bin_slice_kernel).
    prebinned: int,
):
    # The job starts as stack[0] / bounds[0], filled in by the caller.
    sp = int(1)
    nodes = int(0)
    deepest = int(0)
    while sp > 0 and nodes < max_nodes:
        sp -= 1
        top = at(sp)
        start = stack[top, 0]
        count = stack[top, 1]
        parent = stack[top, 2]
        depth = stack[top, 3]
        lo = bounds[top, 0]
        hi = bounds[top, 1]
        clo = bounds[top, 2]
        chi = bounds[top, 3]
        node = at(nodes)
        nodes += 1
        deepest = wp.where(depth > deepest, depth, deepest)
        if parent >= 0:
            node_link[at(parent)] = wp.vec2i(node, 0)  # this is parent's right child
        node_link[node] = wp.vec2i(start, count)
        if count <= 1 or depth >= MAX_BUILD_DEPTH:
            child_box[node] = ChildBoxes()  # a leaf's row is zeros
            continue

        # A node of n triangles has n / 2 bins (2 to ``bins``): sweeping more would cost more than its
        # triangles, and a split per bin of two triangles makes trees as good (SAH within 0.2 %, or better).
        nb = wp.clamp(count // 2, 2, bins)
        scale = bin_scale(nb, clo, chi)
        if prebinned == 0 or node > 0:
            bin_centroids(start, start + count, nb, clo, scale, tri_lo, tri_hi, bin_box, box_in, bin_count)
        split = best_split(count, nb, scale, bin_box, bin_count, right_area)

        # SAH leaf-cost termination up to leaf_size; larger nodes always split.
        split_cost = traversal_cost + intersection_cost * split.cost / wp.max(half_area(lo, hi), 1.0e-30)
        leaf_cost = intersection_cost * float(count)
        if count <= leaf_size and (split.axis < 0 or leaf_cost <= split_cost):
            child_box[node] = ChildBoxes()
            continue

        ch = partition(start, start + count, split, nb, clo, scale, order, tri_lo, tri_hi)
        node_link[node] = wp.vec2i(start, 0)  # the right child's id is written when it is popped
        child_box[node] = wp.matrix_from_rows(
            padded_lo(ch.l_lo), padded_hi(ch.l_hi), padded_lo(ch.r_lo), padded_hi(ch.r_hi)
        )
        # Push right first so the left child is popped next (node + 1).
        push(stack, bounds, sp, ch.mid, start + count - ch.mid, node, depth + 1, ch.r_lo, ch.r_hi, ch.r_clo, ch.r_chi)
        push(stack, bounds, sp + 1, start, ch.mid - start, -1, depth + 1, ch.l_lo, ch.l_hi, ch.l_clo, ch.l_chi)
        sp += 2
    total_out[0] = nodes
    total_out[1] = sp
    total_out[2] = deepest


@wp.kernel
def bin_slice_kernel(
    start: int,
    end: int,
    nb: int,
    clo: wp.vec3,
    chi: wp.vec3,
    tri_lo: wp.array(dtype=wp.vec3),
    tri_hi: wp.array(dtype=wp.vec3),
    box_in: wp.array(dtype=BinBox),  # bin_box again (``bin_centroids``)
    # Out: this slice's bins (merged by the caller: min and sum are exact in any order).
    bin_box: wp.array(dtype=BinBox),
    bin_count: wp.array(dtype=wp.int32),
):
    for b in range(3 * nb):
        clear_bin(b, bin_box, bin_count)
    bin_centroids(start, end, nb, clo, bin_scale(nb, clo, chi), tri_lo, tri_hi, bin_box, box_in, bin_count)


@wp.kernel
def slot_triangles_kernel(
    vertices: wp.array(dtype=wp.vec3),
    faces: wp.array(dtype=wp.vec3i),
    prim_idx: wp.array(dtype=wp.int32),
    # Out: the corners of every leaf slot's triangle, the traversal kernels' tri_a, tri_b, tri_c.
    a_out: wp.array(dtype=wp.vec3),
    b_out: wp.array(dtype=wp.vec3),
    c_out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    f = faces[prim_idx[i]]
    a_out[i] = vertices[f[0]]
    b_out[i] = vertices[f[1]]
    c_out[i] = vertices[f[2]]
