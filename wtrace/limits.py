"""Constants and limits shared by the Python side and the Warp kernels (no Warp import here).

The kernels bake these in with ``wp.constant``; Python checks inputs against
the same numbers, so a limit is written once.
"""

#: Entries of a traversal stack; every BVH must be shallower than this.
STACK_SIZE: int = 64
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
