"""Primary rays generated inside a kernel, bit for bit as ``Camera.rays`` computes them in numpy.

The numpy camera works in float64 and rounds the unit direction to float32 at
the end; this function repeats those operations in the same order (from the
per-column and per-row screen coordinates numpy computes), so a packet
thread can make its own rays instead of loading them.
"""

import warp as wp


@wp.struct
class PinholeCamera:
    """A ``Camera`` and an image size, as the kernels need them."""

    eye: wp.vec3  # float32 origin of every ray
    right: wp.vec3d
    up: wp.vec3d
    forward: wp.vec3d
    u: wp.array(dtype=wp.float64)  # screen coordinate of each column, as numpy computes it
    v: wp.array(dtype=wp.float64)  # ... and of each row
    width: int
    height: int


@wp.func
def camera_direction(cam: PinholeCamera, x: int, y: int) -> wp.vec3:
    """Unit float32 direction through the centre of pixel (x, y) (y = 0 is the top row)."""
    u = cam.u[x]
    v = cam.v[y]
    dx = cam.forward[0] + u * cam.right[0] + v * cam.up[0]
    dy = cam.forward[1] + u * cam.right[1] + v * cam.up[1]
    dz = cam.forward[2] + u * cam.right[2] + v * cam.up[2]
    n = wp.sqrt(dx * dx + dy * dy + dz * dz)
    return wp.vec3(wp.float32(dx / n), wp.float32(dy / n), wp.float32(dz / n))
