"""``Frame``: the ordered primary rays of one image, set up once for every pass that traces them."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..accel.bvh import Bvh
from ..geometry.camera import Camera
from ..accel.device import scene_bvh
from ..geometry.orders import check_image_size, order_index, pixel_order
from ..scene import Scene, as_scene

__all__ = ["Frame", "view"]


def view(scene, width: int, height: int, order: str = "hilbert", *, camera: Camera | None = None,
         tile: int = 8) -> tuple[Scene, Camera, np.ndarray]:
    """The scene, camera and (N, 2) int32 traversal order of a frame, checked, without its rays.

    A streamed frame (``coherence_map``) makes its rays a chunk at a time
    with ``Camera.rays_at``; :class:`Frame` makes them all at once.
    """
    scene = as_scene(scene)
    width = check_image_size("width", width)
    height = check_image_size("height", height)
    cam = scene.camera if camera is None else camera
    if not isinstance(cam, Camera):
        raise TypeError(f"camera must be a wtrace.Camera, got {type(cam).__name__}")
    return scene, cam, pixel_order(order, width, height, tile=tile)


@dataclass(frozen=True, repr=False)
class Frame:
    """A scene seen by a camera at one image size, its pixels in one traversal order.

    Attributes
    ----------
    scene : Scene
    camera : Camera
    width, height : int
    order : str
        Name of the traversal order (:data:`wtrace.ORDERS`).
    order_xy : (N, 2) int32
        (x, y) of each position in the order.
    flat : (N,) int32
        Row-major pixel index of each position in the order.
    origins, directions : (N, 3) float32
        Primary rays, row-major (``camera.rays(width, height)``).
    """

    scene: Scene
    camera: Camera
    width: int
    height: int
    order: str
    order_xy: np.ndarray
    flat: np.ndarray
    origins: np.ndarray
    directions: np.ndarray

    @classmethod
    def of(cls, scene, width: int, height: int, order: str = "hilbert", *, camera: Camera | None = None,
           tile: int = 8) -> "Frame":
        """Set up the frame of ``scene`` (a Scene or a name :func:`wtrace.load_scene` accepts)."""
        scene, cam, xy = view(scene, width, height, order, camera=camera, tile=tile)
        origins, directions = cam.rays(width, height)
        return cls(scene, cam, width, height, order, xy, order_index(xy, width), origins, directions)

    @property
    def pixels(self) -> int:
        return self.width * self.height

    @property
    def bvh(self) -> Bvh:
        """The scene's BVH (built on first use, kept on the scene)."""
        return scene_bvh(self.scene)

    @cached_property
    def ordered_origins(self) -> np.ndarray:
        """(N, 3) float32 origins in traversal order."""
        return np.ascontiguousarray(self.origins[self.flat])

    @cached_property
    def ordered_directions(self) -> np.ndarray:
        """(N, 3) float32 directions in traversal order."""
        return np.ascontiguousarray(self.directions[self.flat])

    def to_image(self, values: np.ndarray) -> np.ndarray:
        """(H, W, ...) image of per-position ``values`` given in traversal order."""
        img = np.empty((self.pixels,) + values.shape[1:], values.dtype)
        img[self.flat] = values
        return img.reshape((self.height, self.width) + values.shape[1:])

    def __repr__(self) -> str:
        return f"Frame({self.scene.name!r}, {self.width}x{self.height}, order={self.order!r})"
