"""Constants and limits shared by the Python side and the Warp kernels (no Warp import here).

The kernels bake these in with ``wp.constant``; Python checks inputs against
the same numbers, so a limit is written once.
"""

#: Entries of a traversal stack; every BVH must be shallower than this.
STACK_SIZE: int = 64
#: Children per node of the wide BVH that single rays walk (collapsed from the binary tree).
WIDE_WIDTH: int = 8
#: Widths the wide walk is compiled for (tests run every one).
WIDE_WIDTHS: tuple[int, ...] = (4, 8)
#: Entries of the wide walk's stack: a node with k children hit pushes up to k and pops one, so a
#: path needs its ancestors' (children - 1) plus the last node's children (checked when collapsing).
WIDE_STACK_SIZE: int = 96
#: A smaller stack the batch kernel of ``trace()`` is also compiled with, for the trees that fit it
#: (a local stack is zeroed per ray: 64 entries cost a few % less than 96).
WIDE_STACK_SMALL: int = 64
#: Child reference of an empty slot of a wide node (a wide node is >= 0).
NO_CHILD: int = -1
#: A leaf child reference is ``-2 - (first << LEAF_COUNT_BITS | count - 1)``: first slot and count in one int32.
LEAF_COUNT_BITS: int = 6
#: "No hit" distance of the kernels (largest float32 well below infinity).
T_FAR: float = 3.0e38
#: Triangle id / leaf slot of a miss.
MISS: int = -1
#: Point lights a render can use.
MAX_LIGHTS: int = 8
#: Reflection / refraction bounces a render can follow.
MAX_DEPTH: int = 8
#: Material kinds, in the order of their kernel codes (0, 1, 2).
MATERIAL_KINDS: tuple[str, ...] = ("diffuse", "mirror", "glass")

# ------------------------------------------------------------------ rays
#: Shadow rays stop this fraction of the distance short of the light (kernels'
#: ``SHADOW_SHORTEN``; the packet tracer's ``SHADOW_TMAX`` is 1 minus it).
SHADOW_SHORTEN: float = 1.0e-4
#: Secondary and shadow rays start this fraction of the scene's diagonal off the
#: surface (the diagonal counted as at least :data:`MIN_EXTENT`).
SURFACE_OFFSET: float = 1e-4
#: Side of the octahedral grid the light-space Hilbert key of shadow rays is
#: taken on (2^15: the key of a 2^15 x 2^15 grid fits an int32).
LIGHT_GRID: int = 1 << 15

# ------------------------------------------------------------------ scenes
#: Largest scene descriptor (.toml) read; a descriptor is a page of text.
MAX_DESCRIPTOR_BYTES: int = 1 << 20
#: Largest mesh file read (the bundled conference room is 6 MB).
MAX_MESH_BYTES: int = 2 << 30
#: Largest |coordinate| of a scene's vertices, camera and lights. Measured with
#: ``wtrace.trace`` on the bunny scaled about the origin (framing camera, 64x64
#: rays): every hit is kept up to coordinates of ~7e12 and all are lost at ~7e14
#: (the slab and culling slack stop resolving t), so 1e12 leaves a factor 7.
MAX_COORDINATE: float = 1e12
#: Smallest extent (largest side of the bounding box) of a scene. The tracer
#: itself keeps every bunny hit down to an extent of 1.5e-13 (none at 1.5e-15:
#: the triangle test's 1e-30 determinant cut), but the renderer's surface offset
#: is ``1e-4 * max(diagonal, 1e-6)``, which stops scaling below 1e-6.
MIN_EXTENT: float = 1e-6
#: Smallest extent / largest |coordinate|. The bunny moved away from the origin
#: keeps its hits at 1.5e-4 of its offset (1.4% of ids change to a neighbour) and
#: starts losing hits at 1.5e-5 (float32 resolves ~6e-8 of the offset).
MIN_EXTENT_RATIO: float = 1e-4


def traceable(extent: float, biggest: float) -> bool:
    """Whether the float32 tracer keeps every hit for a mesh of this extent seen at this largest |coordinate|.

    The one statement of the rule above: |coordinates| up to ``MAX_COORDINATE``
    and an extent of at least ``MIN_EXTENT_RATIO`` times the largest
    |coordinate| (an extent of 0 passes: such triangles are never hit).
    """
    return biggest <= MAX_COORDINATE and (extent == 0.0 or extent >= MIN_EXTENT_RATIO * biggest)
