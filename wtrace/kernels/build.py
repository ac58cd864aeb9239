"""Binned-SAH BVH builder as one sequential Warp kernel.

Warp runs a CPU launch on one thread; a one-thread launch gives compiled
speed to an inherently sequential top-down build without C++ of our own.
Nodes are emitted depth-first: popping the left child right after its
parent makes it node ``parent + 1``; the right child's id is written back
into its parent's ``node_first`` when it is popped.
"""

import warp as wp

wp.config.enable_backward = False

#: Deepest node the builder creates; deeper nodes become leaves (stack safety).
MAX_BUILD_DEPTH = wp.constant(60)
MAX_BINS = wp.constant(256)


@wp.func
def half_area(lo: wp.vec3, hi: wp.vec3) -> float:
    d = wp.max(hi - lo, wp.vec3(0.0))
    return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]


@wp.func
def bin_index(c: float, cmin: float, scale: float, bins: int) -> int:
    return wp.clamp(int((c - cmin) * scale), 0, bins - 1)


@wp.kernel
def build_kernel(
    # In:
    tri_lo: wp.array(dtype=wp.vec3),
    tri_hi: wp.array(dtype=wp.vec3),
    bins: int,
    leaf_size: int,
    traversal_cost: float,
    intersection_cost: float,
    # In/out: permutation of triangles, leaves end up contiguous.
    order: wp.array(dtype=wp.int32),
    # Scratch:
    bin_lo: wp.array(dtype=wp.vec3),
    bin_hi: wp.array(dtype=wp.vec3),
    bin_count: wp.array(dtype=wp.int32),
    right_area: wp.array(dtype=float),
    stack: wp.array2d(dtype=wp.int32),
    # Out:
    node_lo: wp.array(dtype=wp.vec3),
    node_hi: wp.array(dtype=wp.vec3),
    node_first: wp.array(dtype=wp.int32),
    node_count: wp.array(dtype=wp.int32),
    total_out: wp.array(dtype=wp.int32),
):
    big = 3.0e38
    sp = int(1)
    stack[0, 0] = 0
    stack[0, 1] = order.shape[0]
    stack[0, 2] = -1
    stack[0, 3] = 0
    nodes = int(0)
    while sp > 0:
        sp -= 1
        start = stack[sp, 0]
        count = stack[sp, 1]
        parent = stack[sp, 2]
        depth = stack[sp, 3]
        node = nodes
        nodes += 1
        if parent >= 0:
            node_first[parent] = node  # this is parent's right child

        # Node box and centroid box.
        lo = wp.vec3(big)
        hi = wp.vec3(-big)
        clo = wp.vec3(big)
        chi = wp.vec3(-big)
        for i in range(start, start + count):
            t = order[i]
            lo = wp.min(lo, tri_lo[t])
            hi = wp.max(hi, tri_hi[t])
            cen = 0.5 * (tri_lo[t] + tri_hi[t])
            clo = wp.min(clo, cen)
            chi = wp.max(chi, cen)
        node_lo[node] = lo
        node_hi[node] = hi
        node_first[node] = start
        node_count[node] = count
        if count <= 1 or depth >= MAX_BUILD_DEPTH:
            continue

        # Bin centroids on each axis, then sweep for the cheapest split.
        best_cost = float(big)
        best_axis = int(-1)
        best_split = int(0)
        for axis in range(3):
            ext = chi[axis] - clo[axis]
            if ext <= 0.0:
                continue
            scale = float(bins) / ext
            for b in range(bins):
                bin_lo[b] = wp.vec3(big)
                bin_hi[b] = wp.vec3(-big)
                bin_count[b] = 0
            for i in range(start, start + count):
                t = order[i]
                c = 0.5 * (tri_lo[t][axis] + tri_hi[t][axis])
                b = bin_index(c, clo[axis], scale, bins)
                bin_lo[b] = wp.min(bin_lo[b], tri_lo[t])
                bin_hi[b] = wp.max(bin_hi[b], tri_hi[t])
                bin_count[b] = bin_count[b] + 1
            # Right-to-left sweep: area x count of everything right of split k.
            rlo = wp.vec3(big)
            rhi = wp.vec3(-big)
            rcount = int(0)
            for k in range(bins - 1, 0, -1):
                rlo = wp.min(rlo, bin_lo[k])
                rhi = wp.max(rhi, bin_hi[k])
                rcount += bin_count[k]
                right_area[k] = half_area(rlo, rhi) * float(rcount)
            llo = wp.vec3(big)
            lhi = wp.vec3(-big)
            lcount = int(0)
            for k in range(1, bins):
                llo = wp.min(llo, bin_lo[k - 1])
                lhi = wp.max(lhi, bin_hi[k - 1])
                lcount += bin_count[k - 1]
                if lcount > 0 and lcount < count:
                    cost = half_area(llo, lhi) * float(lcount) + right_area[k]
                    if cost < best_cost:
                        best_cost = cost
                        best_axis = axis
                        best_split = k

        area = half_area(lo, hi)
        split_cost = traversal_cost + intersection_cost * best_cost / wp.max(area, 1.0e-30)
        leaf_cost = intersection_cost * float(count)
        if best_axis >= 0 and count <= leaf_size and leaf_cost <= split_cost:
            continue
        if best_axis < 0 and count <= leaf_size:
            continue

        mid = start + count / 2  # median fallback: centroids all in one bin
        if best_axis >= 0:
            ext = chi[best_axis] - clo[best_axis]
            scale = float(bins) / ext
            i = int(start)
            j = int(start + count - 1)
            while i <= j:
                t = order[i]
                c = 0.5 * (tri_lo[t][best_axis] + tri_hi[t][best_axis])
                if bin_index(c, clo[best_axis], scale, bins) < best_split:
                    i += 1
                else:
                    order[i] = order[j]
                    order[j] = t
                    j -= 1
            mid = i
        node_count[node] = 0
        # Push right first so the left child is popped next (node + 1).
        stack[sp, 0] = mid
        stack[sp, 1] = start + count - mid
        stack[sp, 2] = node
        stack[sp, 3] = depth + 1
        stack[sp + 1, 0] = start
        stack[sp + 1, 1] = mid - start
        stack[sp + 1, 2] = -1
        stack[sp + 1, 3] = depth + 1
        sp += 2
    total_out[0] = nodes
