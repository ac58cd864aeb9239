"""Upload of a ``Bvh`` to a Warp device, cached per device.

On the CPU nothing is copied twice: Warp arrays wrap the host arrays they
are made from (``wrap``), and the traversal arrays are made once per tree.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..base.checks import as_numbers
from ..base.limits import MATERIAL_KINDS, MIN_EXTENT, SURFACE_OFFSET, WIDE_WIDTH
from ..kernels import render as rk
from ..kernels.types import BvhArrays, ChildBoxes, Switches
from ..kernels.wide import wide_arrays_type
from .bvh import Bvh, padded_boxes


def wrap(host: np.ndarray, dtype, device: str) -> wp.array:
    """``host`` as a Warp array: the same memory on the CPU (no copy), an upload elsewhere.

    Kernels only read the tree, so a read-only host array can back it.
    """
    return wp.array(np.ascontiguousarray(host), dtype=dtype, device=device, copy=False)


def bvh_arrays(bvh: Bvh, device: str = "cpu") -> BvhArrays:
    """Return the Warp struct of ``bvh``'s arrays on ``device`` (made once).

    On the CPU it shares the tree's memory: the nodes are stored in this
    layout; only the per-slot vertices are new.
    """
    cached = bvh._device_cache.get(device)
    if cached is not None:
        return cached
    root_lo, root_hi = np.nextafter(bvh.root_box, np.array([[-np.inf], [np.inf]], np.float32))  # padded as child_box is
    s = BvhArrays()
    s.root_lo = wp.vec3(*root_lo.tolist())
    s.root_hi = wp.vec3(*root_hi.tolist())
    s.node_link = wrap(bvh.node_link, wp.vec2i, device)
    s.child_box = wrap(bvh.child_box, ChildBoxes, device)
    s.tri_a, s.tri_b, s.tri_c = (wrap(corner, wp.vec3, device) for corner in slot_triangles(bvh))
    s.prim_id = wrap(bvh.prim_idx, wp.int32, device)
    bvh._device_cache[device] = s
    return s


def slot_triangles(bvh: Bvh) -> list[np.ndarray]:
    """(P, 3) float32 corners a, b, c of every leaf slot's triangle, gathered by a kernel (no index temporaries)."""
    from ..kernels.build import slot_triangles_kernel

    corners = [np.empty((len(bvh.prim_idx), 3), np.float32) for _ in range(3)]
    if len(bvh.prim_idx):
        mesh = [wrap(a, t, "cpu") for a, t in ((bvh.vertices, wp.vec3), (bvh.faces, wp.vec3i), (bvh.prim_idx, wp.int32))]
        out = [wrap(c, wp.vec3, "cpu") for c in corners]
        wp.launch(slot_triangles_kernel, dim=len(bvh.prim_idx), inputs=mesh, outputs=out, device="cpu")
    for c in corners:
        c.flags.writeable = False
    return corners


def face_indices(bvh: Bvh, device: str = "cpu") -> wp.array:
    """(F,) ``vec3i`` vertex indices of every original triangle (the multi-hit kernel compares them), uploaded once."""
    key = (device, "faces")
    cached = bvh._device_cache.get(key)
    if cached is None:
        cached = bvh._device_cache[key] = wrap(bvh.faces, wp.vec3i, device)
    return cached


def slot_of_triangle(bvh: Bvh) -> np.ndarray:
    """(F,) int32 leaf slot of every original triangle id, -1 where not indexed."""
    slots = np.full(bvh.triangle_count, -1, np.int32)
    slots[bvh.prim_idx] = np.arange(len(bvh.prim_idx), dtype=np.int32)
    return slots


def triangle_ids(bvh: Bvh, slot: np.ndarray) -> np.ndarray:
    """(N,) int32 original triangle ids of leaf slots, -1 where ``slot`` is -1."""
    if len(bvh.prim_idx) == 0:
        return np.full(len(slot), -1, np.int32)
    return np.where(slot >= 0, bvh.prim_idx[np.maximum(slot, 0)], -1).astype(np.int32)


def scene_bvh(scene) -> Bvh:
    """The BVH of a ``Scene``, built on first use and kept on the scene."""
    from .bvh import build_bvh

    bvh = getattr(scene, "_bvh", None)
    if bvh is None:
        bvh = build_bvh(scene.vertices, scene.faces)
        object.__setattr__(scene, "_bvh", bvh)
    return bvh


def node_boxes(bvh: Bvh, device: str = "cpu") -> tuple[wp.array, wp.array]:
    """Every node's own box (packets re-test a popped node against it), uploaded once."""
    key = (device, "node_boxes")
    cached = bvh._device_cache.get(key)
    if cached is None:
        lo, hi = padded_boxes(bvh)
        cached = (wrap(lo, wp.vec3, device), wrap(hi, wp.vec3, device))
        bvh._device_cache[key] = cached
    return cached


def wide_arrays(bvh: Bvh, device: str = "cpu", width: int = WIDE_WIDTH):
    """The ``width``-wide tree collapsed from ``bvh``, on ``device`` (built and uploaded once)."""
    key = (device, "wide", width)
    cached = bvh._device_cache.get(key)
    if cached is None:
        from .wide import collapse

        w = collapse(bvh, width)
        cached = wide_arrays_type(width)()
        cached.root = int(w.root)
        cached.stack_need = int(w.stack_need)
        cached.boxes = wrap(w.boxes.reshape(-1, width), wp.types.vector(length=width, dtype=wp.float32), device)
        cached.child = wrap(w.child, wp.types.vector(length=width, dtype=wp.int32), device)
        cached.child_ref = wrap(w.child.reshape(-1), wp.int32, device)
        cached.order = wrap(w.order.reshape(-1), wp.int32, device)
        bvh._device_cache[key] = cached
    return cached


_NO_WIDE: dict = {}


def no_wide(device: str = "cpu", width: int = WIDE_WIDTH):
    """An empty wide tree: the argument of kernels compiled without the wide traversal."""
    key = (device, width)
    if key not in _NO_WIDE:
        w = wide_arrays_type(width)()
        w.root = -1
        w.stack_need = 0
        w.boxes = wp.empty(0, dtype=wp.types.vector(length=width, dtype=wp.float32), device=device)
        w.child = wp.empty(0, dtype=wp.types.vector(length=width, dtype=wp.int32), device=device)
        w.child_ref = wp.empty(0, dtype=wp.int32, device=device)
        w.order = wp.empty(0, dtype=wp.int32, device=device)
        _NO_WIDE[key] = w
    return _NO_WIDE[key]


def switches(opts) -> Switches:
    """The kernels' struct of an ``Optimizations`` (``packet`` is the renderer's choice of pass, not a kernel switch)."""
    sw = Switches()
    sw.pet = int(opts.pet)
    sw.seed = int(opts.seed)
    sw.occ = int(opts.occ)
    sw.set = int(opts.set)
    sw.wide = int(opts.wide)
    return sw


def leaf_ranges(bvh: Bvh, device: str | None = "cpu"):
    """(P,) ``vec2i`` (first slot, count) of the leaf that holds each leaf slot, uploaded once.

    The leaf-granular occluder cache (``occ_cache="leaf"``) re-tests this
    contiguous slot range.  With ``device=None`` the (P, 2) int32 numpy
    array is returned instead (built once as well).
    """
    key = "leaf_ranges"
    host = bvh._device_cache.get(key)
    if host is None:
        leaves = np.flatnonzero(bvh.leaf_mask)
        first = bvh.node_first[leaves].astype(np.int64)
        count = bvh.node_count[leaves].astype(np.int64)
        host = np.zeros((len(bvh.prim_idx), 2), np.int32)
        slot = np.repeat(first, count) + (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count))
        host[slot] = np.stack([np.repeat(first, count), np.repeat(count, count)], axis=1)
        host.flags.writeable = False
        bvh._device_cache[key] = host
    if device is None:
        return host
    cached = bvh._device_cache.get((device, key))
    if cached is None:
        cached = wrap(host, wp.vec2i, device)
        bvh._device_cache[(device, key)] = cached
    return cached


# ------------------------------------------------ a scene's materials, lights and shading
def scene_structs(scene, bvh, device: str = "cpu"):
    """The kernels' ``Materials`` (per leaf slot) and ``Lights`` of a scene (uploaded once per scene and tree)."""
    key = (device, "render_structs")
    cached = bvh._device_cache.get(key)
    if cached is not None and cached[0] is scene:
        return cached[1], cached[2]
    mats, lights = _upload_scene_structs(scene, bvh, device)
    bvh._device_cache[key] = (scene, mats, lights)
    return mats, lights


def _upload_scene_structs(scene, bvh, device: str):
    mats = rk.Materials()
    mats.kind = wp.array(np.array([MATERIAL_KINDS.index(m.kind) for m in scene.materials], np.int32), dtype=wp.int32, device=device)
    mats.color = wp.array(np.array([m.color for m in scene.materials], np.float32), dtype=wp.vec3, device=device)
    mats.params = wp.array(
        np.array([[m.specular, m.shininess, m.reflectivity, m.ior] for m in scene.materials], np.float32),
        dtype=wp.vec4,
        device=device,
    )
    mats.slot_material = wp.array(np.asarray(scene.material_ids, np.int32)[bvh.prim_idx], dtype=wp.int32, device=device)
    lights = rk.Lights()
    pos = np.array([l.position for l in scene.lights], np.float32).reshape(-1, 3)
    inten = np.array([l.intensity for l in scene.lights], np.float32).reshape(-1, 3)
    lights.position = wp.array(pos, dtype=wp.vec3, device=device)
    lights.intensity = wp.array(inten, dtype=wp.vec3, device=device)
    return mats, lights


def scene_bounds(scene) -> tuple[np.ndarray, np.ndarray]:
    """``scene.bounds``, computed once per scene (a pass over every vertex: milliseconds on big meshes)."""
    cached = getattr(scene, "_bounds", None)
    if cached is None:
        cached = scene.bounds
        object.__setattr__(scene, "_bounds", cached)
    return cached


def shading_struct(scene, max_depth: int = 4, ambient: float = 0.08,
                   background: tuple[float, float, float] = (0.05, 0.06, 0.08)) -> "rk.Shading":
    """Shading parameters; the surface offset of secondary and shadow rays is 1e-4 of the scene's diagonal."""
    for name, value, shape in (("ambient", ambient, ()), ("background", background, (3,))):
        a = as_numbers(value, name)
        if a.shape != shape or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"{name} must be {'a number' if not shape else '3 numbers'}, finite and >= 0, got {value!r}")
    values = [float(ambient), *(float(c) for c in background)]
    lo, hi = scene_bounds(scene)
    shading = rk.Shading()
    shading.max_depth = int(max_depth)
    diagonal = float(np.linalg.norm(np.asarray(hi, np.float64) - lo))
    shading.eps = float(SURFACE_OFFSET * max(diagonal, MIN_EXTENT))
    shading.ambient = values[0]
    shading.background = wp.vec3(*values[1:])
    return shading
