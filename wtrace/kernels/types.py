"""Structs and constants shared by all wtrace kernels."""

import warp as wp

from ..base import limits


#: Entries of the per-ray traversal stack; BVH depth must stay below it.
STACK_SIZE = wp.constant(limits.STACK_SIZE)
#: "No hit" distance.
T_FAR = wp.constant(limits.T_FAR)
#: Triangle id of a miss.
MISS = wp.constant(limits.MISS)

#: Local traversal stacks (node index, entry distance), pushed and popped inline.
NodeStack = wp.types.vector(length=limits.STACK_SIZE, dtype=wp.int32)
DistStack = wp.types.vector(length=limits.STACK_SIZE, dtype=wp.float32)


@wp.struct
class Switches:
    """The kernels' view of ``wtrace.Optimizations`` (1 = on); ``packet`` picks passes in Python, so it is not here."""

    pet: int  # closest-hit early termination
    seed: int  # previous ray's triangle tested first
    occ: int  # occlusion cache
    set: int  # shadow early termination (any-hit shadow rays)
    wide: int  # single rays through the 8-wide BVH


#: Boxes of an interior node's two children, stored in the parent: rows are
#: left lo, left hi, right lo, right hi, so one load serves both slab tests.
ChildBoxes = wp.types.matrix(shape=(4, 3), dtype=wp.float32)

#: One builder bin: box lo (x, y, z, pad) and negated box hi (-x, -y, -z, pad), so growing it is one
#: 8-wide min (``-max(a, b) == min(-a, -b)`` exactly); the pads are ignored.
BinBox = wp.types.vector(length=8, dtype=wp.float32)


@wp.struct
class BvhArrays:
    """Device arrays of one BVH: nodes depth-first, triangles in leaf order."""

    root_lo: wp.vec3
    root_hi: wp.vec3
    node_link: wp.array(dtype=wp.vec2i)  # (right child, 0) for interior nodes, (first slot, count) for leaves
    child_box: wp.array(dtype=ChildBoxes)  # children's boxes of interior nodes (zeros for leaves)
    tri_a: wp.array(dtype=wp.vec3)  # vertices per leaf slot
    tri_b: wp.array(dtype=wp.vec3)
    tri_c: wp.array(dtype=wp.vec3)
    prim_id: wp.array(dtype=wp.int32)  # original triangle id per leaf slot


@wp.struct
class Ray:
    """A ray with what the slab and watertight tests precompute."""

    org: wp.vec3
    dir: wp.vec3
    inv_dir: wp.vec3
    shear: wp.vec3  # Sx, Sy, Sz of the watertight test
    kx: int
    ky: int
    kz: int
    valid: int  # 0 for non-finite or zero directions: such a ray misses


@wp.struct
class Hit:
    """Closest (or any) hit and the work it took."""

    t: float
    u: float
    v: float
    slot: int  # leaf slot of the hit triangle, -1 on miss
    nodes: int  # interior nodes visited
    leaves: int  # leaves visited
    tests: int  # ray/triangle tests
