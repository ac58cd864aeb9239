"""``render``: Whitted ray tracing of a scene with the PET / seed / OCC / SET switches."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from ..geometry.camera import Camera
from ..accel.device import (
    bvh_arrays,
    scene_bounds,
    leaf_ranges,
    no_wide,
    scene_bvh,
    scene_structs,
    shading_struct,
    switches,
    wide_arrays,
)
from ..kernels import render as rk
from . import wavefront as wf
from ..base.checks import check_int
from ..base.limits import MAX_DEPTH
from ..base.memory import RENDER_BYTES_PER_PIXEL, check_fits
from ..geometry.orders import check_image_size, order_index, pixel_order
from ..tracing.packets import camera_packets, check_flag, check_tile, pinhole, shadow_packets
from ..base.parallel import check_strand, launch_strands, resolve_threads
from ..base.optimizations import DEFAULT_SORT_KEY, Optimizations, OptimizationsLike, check_sort_key
from ..scene import as_scene
from ..tracing.closest import check_device, trace
from ..tracing.shadows import check_occ_cache

#: Default number of strands: enough to balance two cores (128 per thread measured
#: 1.95x on two, 8 only 1.83x), fixed so that counters do not depend on the thread
#: count; the seed and occluder state restarts once per strand, never more often
#: than every MIN_STRAND pixels.
STRANDS = 256
MIN_STRAND = 256


@dataclass(repr=False)
class RenderResult:
    """A rendered image and the work each ray kind took, per pixel.

    Attributes
    ----------
    scene, order, optimizations : the scene's name, the pixel order and the switches (as text) it was rendered with.
    width, height : image size in pixels.
    image : (H, W, 3) float32 linear radiance.
    triangle : (H, W) int32 primary hit triangle, -1 on a miss.
    primary, shadow, secondary : (H, W, 3) int32 nodes, leaves, triangle tests per ray kind;
        ``primary`` and ``shadow`` are None when the render did not count them
        (``counted``), never zeros that would read as "no work".
    shadow_rays, secondary_rays : (H, W) int32 rays of that kind per pixel.
    occ_hits : (H, W) int32 shadow rays answered by the occlusion cache.
    seconds : wall time of every pass (packets, strands), compile time excluded.
    threads, strand : CPU threads used; pixels per strand.
    t : (H, W) float32 primary hit distance, ``inf`` on a miss.
    stats : totals per ray kind (:func:`render` fills it); ``None`` for the
        primary and shadow counters when they were not counted.
    packets : True when the packet passes ran (the ``packet`` switch, on a frame
        where they pay: see :func:`packets_pay`).
    counted : bool (read-only)
        False when packet-traced rays ran without counters
        (``render(..., stats=False)`` on a frame where packets ran): ``primary``
        and ``shadow`` are then None, and their step maps raise a ValueError
        saying ``render(..., stats=True)`` counts them.  Secondary rays are
        always counted.
    wavefront : with ``sort``, the wavefront pass's record: ``rays`` per
        bounce, ``sort_seconds`` and ``trace_seconds`` (wall); else empty.
    """

    scene: str
    order: str
    optimizations: str
    width: int
    height: int
    image: np.ndarray
    triangle: np.ndarray
    primary: np.ndarray | None
    shadow: np.ndarray | None
    secondary: np.ndarray
    shadow_rays: np.ndarray
    secondary_rays: np.ndarray
    occ_hits: np.ndarray
    seconds: float
    threads: int = 1
    strand: int = 0
    t: np.ndarray | None = None
    stats: dict = field(default_factory=dict)
    packets: bool = False
    wavefront: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return (f"RenderResult({self.scene!r}, {self.width}x{self.height}, order={self.order!r}, "
                f"optimizations={self.optimizations!r}, rays={self.stats.get('rays', '?')}, seconds={self.seconds:.3f})")

    @property
    def counted(self) -> bool:
        """Whether the primary and shadow counters were counted (else they are None; the secondary ones always are)."""
        return self.primary is not None and self.shadow is not None

    def _counters(self, kind: str) -> np.ndarray:
        counters = getattr(self, kind)
        if counters is None:
            raise ValueError(f"this render did not count its {kind} rays (packets traced them uncounted, "
                             f"RenderResult.counted is False): render(..., stats=True) counts them; "
                             f"secondary steps are always counted")
        return counters

    @property
    def primary_steps(self) -> np.ndarray:
        """(H, W) int32 nodes + leaves + tests of the primary ray."""
        return self._counters("primary").sum(axis=2)

    @property
    def shadow_steps(self) -> np.ndarray:
        return self._counters("shadow").sum(axis=2)

    @property
    def secondary_steps(self) -> np.ndarray:
        return self.secondary.sum(axis=2)

    @property
    def total_steps(self) -> np.ndarray:
        return self.primary_steps + self.shadow_steps + self.secondary_steps

    def step_map(self, kind: str = "primary") -> np.ndarray:
        """(H, W) int32 steps of one ray kind: "primary", "shadow", "secondary" or "total"."""
        maps = {"primary": "primary_steps", "shadow": "shadow_steps", "secondary": "secondary_steps",
                "total": "total_steps"}
        if kind not in maps:
            raise ValueError(f"unknown steps kind {kind!r}; valid: primary, shadow, secondary, total")
        return getattr(self, maps[kind])


def _stats(r: RenderResult) -> dict:
    pixels = r.width * r.height
    rays = {"primary": pixels, "shadow": int(r.shadow_rays.sum()), "secondary": int(r.secondary_rays.sum())}
    out: dict = {"seconds": r.seconds, "threads": r.threads}
    for kind, counters in (("primary", r.primary), ("shadow", r.shadow), ("secondary", r.secondary)):
        out[f"{kind}_rays"] = rays[kind]
        totals = counters.reshape(-1, 3).sum(axis=0) if counters is not None else (None, None, None)
        for name, value in zip(("nodes", "leaves", "tests"), totals):
            out[f"{kind}_{name}"] = None if value is None else int(value)
        out[f"{kind}_steps"] = None if counters is None else int(counters.sum())
    out["rays"] = sum(rays.values())
    out["occ_hits"] = int(r.occ_hits.sum())
    out["occ_hit_rate"] = out["occ_hits"] / rays["shadow"] if rays["shadow"] else 0.0
    out["mrays_per_s"] = out["rays"] / r.seconds / 1e6 if r.seconds > 0 else float("nan")
    return out


def render(
    scene,
    width: int = 256,
    height: int = 256,
    order: str = "hilbert",
    optimizations: OptimizationsLike = "all",
    max_depth: int = 4,
    strand: int | None = None,
    threads: int | None = 1,
    *,
    camera: Camera | None = None,
    tile: int = 8,
    packet_tile: int = 8,
    background: tuple[float, float, float] = (0.05, 0.06, 0.08),
    ambient: float = 0.08,
    occ_cache: str = "triangle",
    stats: bool = False,
    sort_key: str | None = DEFAULT_SORT_KEY,
    device: str = "cpu",
) -> RenderResult:
    """Render ``scene`` with Whitted ray tracing.

    Parameters
    ----------
    scene : Scene or str
    width, height : int
        Image size, 1..16384.
    order : str
        Pixel traversal order (:data:`wtrace.ORDERS`); strands follow it.
    optimizations : str or Optimizations
        "all" (every switch that pays), "every" (``sort`` too), "none",
        "thesis" (pet, seed, occ, set) or a combination such as "pet,occ".
        No combination changes a pixel, only the counters and time.  With
        ``packet`` the primary rays and their shadow rays are traced as
        ``packet_tile`` packets before the strands shade, on frames where
        they pay (:func:`packets_pay`; ``RenderResult.packets``); ``wide``
        sends secondary rays and the shadow rays outside packets through
        the 8-wide BVH; ``sort`` traces secondary rays as a batch per bounce (``rendering/wavefront.py``) in ``sort_key``
        order (see ``RenderResult.wavefront``).
    max_depth : int
        Bounces of reflection/refraction, 0..8.
    strand : int, optional
        Pixels per Warp thread; default ``STRANDS`` strands of at least
        ``MIN_STRAND`` pixels, whatever the thread count (so the counters
        never depend on it).  Seed and occluder state run along each strand.
    threads : int or None
        CPU threads (default 1, as every wtrace function; None: all cores).
    camera : Camera, optional
        Overrides the scene's camera.
    tile, packet_tile : int
        Tile side of the ``tiled`` order; packet side, one of 4, 8, 16.
    background, ambient :
        Colour of rays that miss, and the ambient term.
    occ_cache : {"triangle", "leaf"}
        OCC re-tests the light's last occluder, or its whole BVH leaf (same image).
    stats : bool
        Count the work of packet-traced rays too (3-7 % slower); without it
        a render with ``packet`` carries no primary or shadow counters
        (``RenderResult.counted`` is False).  The image is the same.
    sort_key : {"direction", "morton", "parent"} or None
        The ``sort`` switch's key (:data:`wtrace.base.optimizations.SORT_KEYS`);
        None traces each batch in pixel order.
    device : str
        Warp device ("cpu", or "cuda" where one exists); the image does not depend on it.

    Returns
    -------
    RenderResult
    """
    scene = as_scene(scene)
    opts = Optimizations.parse(optimizations)
    frame = _frame(scene, width, height, order, max_depth, strand, threads, camera, tile, device)
    frame.update(order=order, max_depth=max_depth, packet_tile=check_tile(packet_tile, "packet_tile"),
                 stats=check_flag(stats, "stats"), occ_cache=check_occ_cache(occ_cache),
                 sort_key=check_sort_key(sort_key), device=device)
    return _render(scene, opts, frame, shading_struct(scene, max_depth, ambient, background))


def _render(scene, opts: Optimizations, frame: dict, shading) -> RenderResult:
    """Packet passes (``packet``), the render kernel, the wavefront pass (``sort``); timed, compile excluded."""
    n, cam, device, threads = frame["n"], frame["camera"], frame["device"], frame["threads"]
    bvh = scene_bvh(scene)
    mats, lights = scene_structs(scene, bvh, device)
    packets = opts.packet and packets_pay(bvh, cam, frame["width"], frame["height"])
    kernel = rk.render_kernel(packets, frame["occ_cache"], opts.sort)
    wp.load_module(kernel.module, device=device)
    wide = wide_arrays(bvh, device) if opts.wide else no_wide(device)  # collapsed once per BVH, not timed

    start = time.perf_counter()
    pin = pinhole(cam, frame["width"], frame["height"], device)
    counted = frame["stats"] or not packets
    passes = _packet_passes(scene, bvh, cam, pin, frame["width"], frame["height"], frame["packet_tile"], opts, mats,
                            shading, counted, threads, device) if packets else _no_packet_passes(device)
    out = _pixel_out(n, device)
    kids = wf.children(n, device) if opts.sort else wf.no_children(device)
    common = [bvh_arrays(bvh, device), wide, mats, lights, switches(opts), leaf_ranges(bvh, device)]
    inputs = common + [shading, pin, wp.array(frame["flat"], dtype=wp.int32, device=device), passes, out, kids,
                       frame["strand"]]
    launch_strands(kernel, -(-n // frame["strand"]), inputs, [], threads, device)
    wave = {}
    if opts.sort:
        wave = wf.secondary_passes(common, shading, kids, out, max_depth=frame["max_depth"],
                                   sort_key=frame["sort_key"], bounds=scene_bounds(scene), occ_cache=frame["occ_cache"],
                                   strands=STRANDS, min_strand=MIN_STRAND, threads=threads, device=device)
    wp.synchronize_device(device)
    seconds = time.perf_counter() - start
    result = _result(scene, frame["order"], opts, frame, out, seconds, counted, packets)
    _check_finite(scene, result.image)
    result.wavefront = wave
    result.stats = _stats(result)
    return result


def _check_finite(scene, image: np.ndarray) -> None:
    """``ValueError`` naming the fields when the shading overflowed float32 (inf or NaN pixels), never such an image.

    The sum ``intensity / d**2 * (colour + specular)`` over the lights and
    bounces overflows for intensities near the float32 limit (3e38 is
    accepted by ``Light``), how near depending on the scene's distances.
    """
    bad = ~np.isfinite(image).all(axis=-1)
    if bad.any():
        top = max((float(np.max(light.intensity)) for light in scene.lights), default=0.0)
        spec = max((float(m.specular) for m in scene.materials), default=0.0)
        raise ValueError(
            f"render of {scene.name!r}: the shading overflows float32 at {int(bad.sum()):,} pixels (inf or NaN "
            f"radiance): light intensity up to {top:.3g} (Light.intensity) with specular up to {spec:.3g} "
            f"(Material.specular) is too bright for this scene; scale the light intensity down")


def _frame(scene, width, height, order, max_depth, strand, threads, camera, tile, device) -> dict:
    """Check the frame's arguments; its size, pixel order (``flat``), strand length, threads and camera."""
    max_depth = check_int(max_depth, "max_depth", 0, MAX_DEPTH)  # (a Scene holds at most MAX_LIGHTS lights)
    threads = resolve_threads(threads)
    check_device(device)
    width = check_image_size("width", width)
    height = check_image_size("height", height)
    check_fits("render", width, height, RENDER_BYTES_PER_PIXEL)
    xy = pixel_order(order, width, height, tile=tile)
    n = width * height
    if strand is None:
        strand = max(MIN_STRAND, -(-n // STRANDS))
    strand = check_strand(strand, n)
    cam = camera if camera is not None else scene.camera
    if not isinstance(cam, Camera):
        raise TypeError(f"camera must be a wtrace.Camera, got {type(cam).__name__}")
    return dict(width=width, height=height, n=n, flat=order_index(xy, width), strand=strand, threads=threads,
                camera=cam)


def _pixel_out(n: int, device: str) -> "rk.PixelOut":
    """The render kernel's per-pixel outputs; each is written by the strand that traces the pixel (no zero-fill)."""
    out = rk.PixelOut()
    out.image = wp.empty(n, dtype=wp.vec3, device=device)
    out.prim = wp.empty(n, dtype=wp.int32, device=device)
    out.primary = wp.empty(n, dtype=wp.vec3i, device=device)
    out.shadow = wp.empty(n, dtype=wp.vec4i, device=device)
    out.secondary = wp.empty(n, dtype=wp.vec4i, device=device)
    out.occ = wp.empty(n, dtype=wp.int32, device=device)
    out.t = wp.empty(n, dtype=float, device=device)
    return out


def _result(scene, order, opts, frame, out, seconds, counted, packets) -> RenderResult:
    """The render's outputs read back as (H, W) images and maps."""
    shape = (frame["height"], frame["width"])
    tri, shadow, secondary = out.prim.numpy(), out.shadow.numpy(), out.secondary.numpy()
    # Uncounted packet rays left only the strands' share in these counters: kept as None, never as partial sums.
    primary_work = out.primary.numpy().reshape(*shape, 3) if counted else None
    shadow_work = shadow[:, :3].reshape(*shape, 3) if counted else None
    return RenderResult(
        scene=scene.name, order=order, optimizations=str(opts), width=frame["width"], height=frame["height"],
        image=out.image.numpy().reshape(*shape, 3),
        triangle=tri.reshape(shape),
        primary=primary_work,
        shadow=shadow_work,
        secondary=secondary[:, :3].reshape(*shape, 3),
        shadow_rays=shadow[:, 3].reshape(shape),
        secondary_rays=secondary[:, 3].reshape(shape),
        occ_hits=out.occ.numpy().reshape(shape),
        seconds=seconds, threads=frame["threads"], strand=frame["strand"],
        t=np.where(tri >= 0, out.t.numpy(), np.inf).astype(np.float32).reshape(shape),
        packets=packets,
    )


#: Frames smaller than this trace every ray one at a time, ``packet`` or not: the packet
#: passes' fixed cost (launches, per-light rows) is more than they save.
PACKET_MIN_PIXELS = 64 * 64
#: Pixel pairs the coherence probe traces, and the share of them (among pairs with a hit)
#: that must hit one triangle for packets to pay.
PROBE_PAIRS = 256
PROBE_COHERENT = 0.3


def packets_pay(bvh, camera: Camera, width: int, height: int) -> bool:
    """Will primary packets pay on this frame?  Large enough, and coherent enough on a probe.

    The probe traces ``PROBE_PAIRS`` horizontally adjacent pixel pairs on a
    fixed grid (single rays, deterministic): a frame whose hits rarely share
    a triangle with their neighbour (the bunny, a small dense mesh) gains
    nothing from packets, which then only add their passes' cost.  The
    choice changes work and time, never a pixel; it is kept with the tree
    per camera and size.
    """
    if width * height < PACKET_MIN_PIXELS or width < 2:
        return False
    key = ("packets_pay", camera, int(width), int(height))
    cached = bvh._device_cache.get(key)
    if cached is None:
        cached = bvh._device_cache[key] = _probe_coherent(bvh, camera, width, height)
    return cached


def _probe_coherent(bvh, camera: Camera, width: int, height: int) -> bool:
    side = int(np.ceil(np.sqrt(PROBE_PAIRS)))
    xs = np.linspace(0, width - 2, side).round().astype(np.int64)
    ys = np.linspace(0, height - 1, side).round().astype(np.int64)
    x, y = (a.reshape(-1) for a in np.meshgrid(xs, ys))
    x, y = np.concatenate([x, x + 1]), np.concatenate([y, y])
    d = camera._directions(x, y, width, height)
    o = np.broadcast_to(np.asarray(camera.eye, np.float32), d.shape)
    tri = trace(bvh, o, d).triangle.reshape(2, -1)
    hit = (tri >= 0).any(axis=0)
    if not hit.any():
        return True  # nothing to hit: empty tiles cost a packet one box test
    return bool((tri[0] == tri[1])[hit].mean() >= PROBE_COHERENT)


def _no_packet_passes(device: str) -> "rk.PacketPass":
    """Empty packet inputs for the strand-only kernel."""
    pk = rk.PacketPass()
    pk.slot = wp.empty(0, dtype=wp.int32, device=device)
    pk.t, pk.u, pk.v = (wp.empty(0, dtype=float, device=device) for _ in range(3))
    pk.work = wp.empty(0, dtype=wp.vec3i, device=device)
    pk.s_slot = wp.empty((0, 0), dtype=wp.int32, device=device)
    pk.s_cached = wp.empty((0, 0), dtype=wp.int32, device=device)
    pk.s_work = wp.empty((0, 0), dtype=wp.vec3i, device=device)
    return pk


def _packet_passes(scene, bvh, cam, pin, width, height, tile, opts, mats, shading, counters, threads,
                   device) -> "rk.PacketPass":
    """Primary rays, then each light's shadow rays from their hits, as tile packets (inputs of the render kernel).

    Everything stays in Warp arrays: the shadow kernel makes each pixel's
    shadow ray from its primary hit itself, and each light's answers land
    in its row of the (light, pixel) arrays the render kernel reads.
    """
    n = width * height
    prim = camera_packets(bvh, cam, width, height, tile, counters=counters, threads=threads, device=device)
    hits = rk.PrimaryHits()
    hits.cam, hits.slot, hits.u, hits.v, hits.mats, hits.shading = pin, prim["slot"], prim["u"], prim["v"], mats, shading
    n_lights = max(len(scene.lights), 1)
    s_slot = wp.empty((n_lights, n), dtype=wp.int32, device=device)
    s_cached = wp.empty((n_lights, n), dtype=wp.int32, device=device)
    s_work = wp.empty((n_lights, n if counters else 0), dtype=wp.vec3i, device=device)
    for l, light in enumerate(scene.lights):
        rows = {"slot": s_slot[l], "cached": s_cached[l], "work": s_work[l] if counters else None}
        shadow_packets(bvh, None, None, None, light.position, width, height, tile, occ=opts.occ, counters=counters,
                       threads=threads, device=device, out=rows, hits=hits)
    pk = rk.PacketPass()
    pk.slot, pk.t, pk.u, pk.v, pk.work = prim["slot"], prim["t"], prim["u"], prim["v"], prim["work"]
    pk.s_slot, pk.s_cached, pk.s_work = s_slot, s_cached, s_work
    return pk


def optics(d: np.ndarray, n: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernels' reflection and refraction for (M, 3) unit ``d``, ``n`` (n against d), (M,) ``eta``.

    Returns reflected (M, 3), refracted (M, 3) and a (M,) bool that is True
    on total internal reflection.  Used by tests against hand-computed optics.
    """
    d = np.ascontiguousarray(d, np.float32).reshape(-1, 3)
    n = np.ascontiguousarray(n, np.float32).reshape(-1, 3)
    eta = np.ascontiguousarray(eta, np.float32).reshape(-1)
    refl = wp.zeros(len(d), dtype=wp.vec3, device="cpu")
    refr = wp.zeros(len(d), dtype=wp.vec4, device="cpu")
    wp.launch(
        rk.optics_kernel,
        dim=len(d),
        inputs=[wp.array(d, dtype=wp.vec3), wp.array(n, dtype=wp.vec3), wp.array(eta, dtype=float)],
        outputs=[refl, refr],
        device="cpu",
    )
    r = refr.numpy()
    return refl.numpy(), r[:, :3], r[:, 3] == 0.0
