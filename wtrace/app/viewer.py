"""Interactive pyvista viewer: the scene in 3D next to a 2D map, with pixel picking.

``wtrace view SCENE`` opens a window of two viewports:

* **left** -- the scene mesh (coloured by material), the camera frustum
  (yellow), the point lights (yellow dots) and, after a pick, the picked
  pixel's primary ray (magenta) with its hit triangle highlighted (red);
* **right** -- one 2D panel of the current traversal order / optimization
  switches: the rendered ``image``, the ``coherence`` map (blue = the ray hit
  the same triangle as the previous pixel in the order) or the ``heatmap`` of
  per-pixel traversal steps (all ray kinds, on a colour scale shared by every
  switch set and order traced so far, so a toggle's effect shows).  The panel
  is pixel exact, as in :mod:`wtrace.output.viz`.

Keys (:data:`KEYS`; none collides with a VTK or pyvista default binding,
:data:`RESERVED_KEYS`): ``n`` next panel, ``o`` next traversal order,
``F1``-``F6`` toggle ``pet``/``seed``/``occ``/``set``/``packet``/``wide``,
``h`` puts the 3-D pane and the panel back at the scene camera, ``k`` starts
and stops recording the panel's cameras (``--record FILE`` saves them as a
camera path, :mod:`wtrace.geometry.path`); a left click on the 2D panel picks a
pixel.

The panel follows the 3-D pane's camera: orbiting, zooming or panning there
asks :class:`LiveRenderer` for a frame from that viewpoint, rendered on a
worker thread (throttled, the latest request wins, so the window never waits
for a frame) and shown when it is done; the panel's title gives the frame's
time and switches.

Two classes: :class:`ViewerState` holds the order, switches, panel, pick and
the cached render, with no pyvista in it -- one render per state change, the
coherence map derived from the render's triangle ids -- and
:class:`ViewerWindow` draws a state into a two-viewport pyvista plotter and
turns keys and clicks into state changes.  On a headless machine ``wtrace view
SCENE --screenshot FILE`` renders the window off-screen (EGL, see
:mod:`wtrace.output.gl`) and writes a PNG.

pyvista (and so VTK) is imported lazily, so importing this module -- as the
CLI does for every command -- stays cheap and never touches OpenGL.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wtrace.output import gl
from wtrace.geometry.orders import ORDERS

__all__ = [
    "KEYS",
    "LIVE_INTERVAL",
    "LiveFrame",
    "LivePanel",
    "LiveRenderer",
    "NO_DISPLAY_MESSAGE",
    "PANELS",
    "PixelInfo",
    "RESERVED_KEYS",
    "TOGGLE_KEYS",
    "Viewer",
    "ViewerState",
    "ViewerWindow",
    "derive_coherence",
    "add_arguments",
    "camera_of_view",
    "display_to_world",
    "parse_camera",
    "pixel_to_world",
    "run",
    "world_to_pixel",
]

#: The 2D panels, in ``m`` cycling order.
PANELS: tuple[str, ...] = ("image", "coherence", "heatmap")
#: Keys that toggle an optimization switch (VTK key symbols).
TOGGLE_KEYS: dict[str, str] = {"F1": "pet", "F2": "seed", "F3": "occ", "F4": "set", "F5": "packet", "F6": "wide"}
#: Every wtrace key and what it does.
KEYS: dict[str, str] = {
    "n": "next 2D panel (image, coherence, heatmap)",
    "o": "next traversal order",
    **{k: f"toggle {v}" for k, v in TOGGLE_KEYS.items()},
    "h": "3-D pane and panel back to the scene camera",
    "k": "start / stop recording the panel's cameras as a camera path (--record FILE saves it)",
}
#: Keys VTK's vtkInteractorStyle (e/q exit, f fly-to, p pick, r reset, s/w surface/wireframe,
#: u user, 3 stereo, j/t joystick/trackball, c/a camera/actor, m animation) and pyvista
#: (q, b, v, C, Up, Down, plus, minus) already bind; wtrace uses none of them.
RESERVED_KEYS: frozenset[str] = frozenset(
    [*"eEqQfFpPrRsSwWuU3jJtTcCaAmM", "b", "v", "Up", "Down", "plus", "minus"]
)
#: Printed by :func:`run` on a headless machine without ``--screenshot``.
NO_DISPLAY_MESSAGE = "no display found; use --screenshot FILE to render the viewer off-screen"
#: Seconds at least between the starts of two live frames (the throttle of :class:`LiveRenderer`).
LIVE_INTERVAL = 0.05
_POLL_MS = 30  # how often the window looks for a finished live frame

_PANEL_TARGET = 384  # maps smaller than this get an integer up-scale in the panel
_FONT = 8
_RAY_RGB = "magenta"
_HIT_RGB = "red"
_FRUSTUM_RGB = "yellow"


# --------------------------------------------------------------------------- #
# Coordinates of the 2D panel (see wtrace.output.viz.image_data)
# --------------------------------------------------------------------------- #
def pixel_to_world(x: int, y: int, height: int) -> tuple[float, float]:
    """World (x, y) of the centre of image pixel ``(x, y)`` in the 2D panel.

    Pixel ``(x, y)`` covers world ``[x, x+1] x [H-1-y, H-y]`` (rows flipped:
    image row 0 is at the top, world y points up).
    """
    return float(x) + 0.5, float(height - y) - 0.5


def world_to_pixel(point: Any, width: int, height: int) -> tuple[int, int] | None:
    """Image pixel ``(x, y)`` under a world point of the 2D panel, or None outside the map.

    Parameters
    ----------
    point : sequence of 2 or 3 float
        World coordinates (z is ignored).
    width, height : int
        Map size.
    """
    wx, wy = float(point[0]), float(point[1])
    if not (math.isfinite(wx) and math.isfinite(wy)):
        return None
    if not (0.0 <= wx < width and 0.0 <= wy < height):
        return None
    x = int(math.floor(wx))
    y = height - 1 - int(math.floor(wy))
    return x, y


def display_to_world(renderer: Any, dx: float, dy: float) -> tuple[float, float, float]:
    """World point under window display coordinates ``(dx, dy)`` (VTK: origin bottom-left).

    For the panel's parallel camera looking down ``-z`` the world x and y do
    not depend on depth.
    """
    renderer.SetDisplayPoint(float(dx), float(dy), 0.0)
    renderer.DisplayToWorld()
    wx, wy, wz, ww = renderer.GetWorldPoint()
    ww = ww or 1.0
    return wx / ww, wy / ww, wz / ww


# --------------------------------------------------------------------------- #
# Picked pixel
# --------------------------------------------------------------------------- #
@dataclass
class PixelInfo:
    """What :meth:`Viewer.pick` found at one pixel.

    Attributes
    ----------
    x, y : int
        Pixel (``y = 0`` is the top row).
    origin, direction : ndarray, shape (3,), float32
        The pixel's primary ray, ``camera.pixel_ray(x, y, W, H)`` of the state's camera.
    triangle : int
        Hit triangle id from :func:`wtrace.trace`, -1 on a miss.
    t : float
        Hit distance (the direction is unit length); ``inf`` on a miss.
    point : ndarray, shape (3,), float64, or None
        Hit point ``origin + t * direction``; None on a miss.
    steps, nodes, leaves, tests : int
        The primary ray's traversal counters in the current render (its
        switches); ``steps`` is their sum.
    coherent : bool
        The coherence map's ``same[y, x]``.
    previous : (int, int) or None
        The pixel before this one in the traversal order (None for the first).
    order : str
        The traversal order the flags refer to.
    """

    x: int
    y: int
    origin: np.ndarray
    direction: np.ndarray
    triangle: int
    t: float
    point: np.ndarray | None
    steps: int
    nodes: int
    leaves: int
    tests: int
    coherent: bool
    previous: tuple[int, int] | None
    order: str = ""

    @property
    def hit(self) -> bool:
        return self.triangle >= 0

    def describe(self) -> str:
        """Multi-line text shown in the viewer."""
        o = ", ".join(f"{v:.3g}" for v in self.origin)
        d = ", ".join(f"{v:.3f}" for v in self.direction)
        lines = [f"pixel ({self.x}, {self.y})   ray o=({o})  d=({d})"]
        if self.hit and self.point is not None:
            p = ", ".join(f"{v:.3g}" for v in self.point)
            lines.append(f"triangle {self.triangle}   t={self.t:.4g}   hit ({p})")
        else:
            lines.append("miss (triangle -1)")
        lines.append(f"steps {self.steps} (nodes {self.nodes}, leaves {self.leaves}, tests {self.tests})")
        prev = "first pixel" if self.previous is None else f"previous pixel {self.previous}"
        lines.append(f"coherent: {'yes' if self.coherent else 'no'}   ({prev} in {self.order} order)")
        return "\n".join(lines)


# --------------------------------------------------------------------------- #
# Viewer state (no pyvista)
# --------------------------------------------------------------------------- #
def derive_coherence(result: Any, order_xy: np.ndarray) -> Any:
    """The coherence map of a render: pixel ``k`` of the order is coherent when its
    primary triangle equals pixel ``k - 1``'s (a miss is -1; the first pixel never is).

    This is ``coherence_map`` with one strand over the image, computed from
    the render's triangle ids instead of a second trace.

    Parameters
    ----------
    result : RenderResult
        Needs ``triangle`` (H, W) and ``primary`` (H, W, 3) counters.
    order_xy : (N, 2) int
        The traversal order the render used.

    Returns
    -------
    CoherenceResult
        Counters are the render's primary-ray counters; ``seconds`` is 0.
    """
    from wtrace.study.coherence import CoherenceResult

    h, w = result.triangle.shape
    flat = order_xy[:, 1].astype(np.int64) * w + order_xy[:, 0]
    tri = result.triangle.reshape(-1)[flat]
    same_ordered = np.zeros(len(flat), dtype=bool)
    same_ordered[1:] = tri[1:] == tri[:-1]
    same = np.empty(w * h, dtype=bool)
    same[flat] = same_ordered
    prim = np.asarray(result.primary)
    return CoherenceResult(
        scene=result.scene, order=result.order, width=w, height=h, strand=w * h,
        same=same.reshape(h, w), triangle=result.triangle,
        nodes=prim[..., 0], leaves=prim[..., 1], tests=prim[..., 2],
        order_xy=order_xy, seconds=0.0, t=result.t, switches=result.optimizations,
    )  # fmt: skip


@dataclass(frozen=True)
class FrameRequest:
    """What one panel frame is rendered with: a camera, a traversal order and the switches."""

    camera: Any
    order: str
    opts: Any


@dataclass(frozen=True)
class LiveFrame:
    """One rendered panel frame: its request, the render, the coherence derived from it and its time.

    Attributes
    ----------
    request : FrameRequest
    result : RenderResult
    coherence : CoherenceResult
        :func:`derive_coherence` of ``result``.
    rank : (W * H,) int64
        Position of each row-major pixel in the order.
    seconds : float
        Wall time of the render and the derivation.
    """

    request: FrameRequest
    result: Any
    coherence: Any
    rank: np.ndarray
    seconds: float


class LiveRenderer:
    """Renders panel frames on one worker thread: throttled, and the latest request wins.

    :meth:`request` only stores the request (a newer one replaces one not yet
    started) and returns at once, so the window's event thread never waits
    for a frame; the worker starts frames at least ``interval`` seconds apart
    and leaves each finished one for :meth:`take` (the window polls it from a
    timer and shows it there, on the event thread).

    Parameters
    ----------
    render : callable
        ``render(request) -> LiveFrame``, run on the worker thread
        (:meth:`ViewerState.render_frame`).
    interval : float
        Seconds at least between the starts of two frames (:data:`LIVE_INTERVAL`).

    Attributes
    ----------
    rendered : int
        Frames finished so far.
    error : str or None
        The last frame's error message (that frame is dropped), None after a good frame.
    """

    def __init__(self, render: Callable[[FrameRequest], LiveFrame], interval: float = LIVE_INTERVAL) -> None:
        if not callable(render):
            raise TypeError(f"render must be callable, got {type(render).__name__}")
        if isinstance(interval, bool) or not isinstance(interval, (int, float)) or not 0.0 <= interval < 10.0:
            raise ValueError(f"interval must be seconds in [0, 10), got {interval!r}")
        self._render = render
        self.interval = float(interval)
        self.rendered = 0
        self.error: str | None = None
        self._cond = threading.Condition()
        self._pending: FrameRequest | None = None
        self._done: LiveFrame | None = None
        self._busy = False
        self._closed = False
        self._last_start = -math.inf
        self._thread = threading.Thread(target=self._run, name="wtrace-live-panel", daemon=True)
        self._thread.start()

    def request(self, request: FrameRequest) -> None:
        """Ask for a frame; replaces a request that has not started yet."""
        with self._cond:
            self._pending = request
            self._cond.notify_all()

    def take(self) -> LiveFrame | None:
        """The newest finished frame not taken yet, or None."""
        with self._cond:
            frame, self._done = self._done, None
            return frame

    @property
    def busy(self) -> bool:
        """True while a frame renders or a request waits."""
        with self._cond:
            return self._busy or self._pending is not None

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Wait until no frame renders and none is asked for; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._busy and self._pending is None, timeout)

    def close(self) -> None:
        """Stop the worker after the frame in progress (a waiting request is dropped)."""
        with self._cond:
            self._closed = True
            self._pending = None
            self._cond.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=60.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._closed)
                if self._closed:
                    return
                self._busy = True  # the request waits in the slot through the throttle: a newer one replaces it
                delay = self._last_start + self.interval - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            with self._cond:
                req, self._pending = self._pending, None
                if req is None or self._closed:
                    self._busy = False
                    self._cond.notify_all()
                    continue
            self._last_start = time.perf_counter()
            frame, error = None, None
            try:
                frame = self._render(req)
            except Exception as exc:  # a bad frame must not kill the worker; the status shows it
                error = f"{type(exc).__name__}: {exc}"
            with self._cond:
                if frame is not None:
                    self._done = frame
                self.error = error
                self.rendered += 1
                self._busy = False
                self._cond.notify_all()


def camera_of_view(position: Any, focal_point: Any, view_up: Any, view_angle: float) -> Any:
    """The :class:`wtrace.Camera` of a VTK camera's pose (``view_angle`` is its vertical field of view), or None
    when the pose makes no camera (eye on the focal point, up along the view)."""
    from wtrace.geometry.camera import Camera

    try:
        return Camera(_vec3(position), _vec3(focal_point), _vec3(view_up), float(view_angle))
    except (TypeError, ValueError):
        return None


def _vec3(v: Any) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def parse_camera(text: str, fov: float = 45.0) -> Any:
    """``--camera``'s value: 9 comma-separated numbers ``ex,ey,ez,tx,ty,tz,ux,uy,uz`` (eye, target, up) or 6
    (up ``0,1,0``), as a :class:`wtrace.Camera` of field of view ``fov``; ``ValueError`` saying what is wrong."""
    from wtrace.geometry.camera import Camera

    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--camera takes numbers eye,target,up (9, or 6 with up 0,1,0), got {text!r}") from None
    if len(values) not in (6, 9):
        raise ValueError(f"--camera takes 9 numbers eye,target,up (or 6: up 0,1,0), got {len(values)}")
    up = _vec3(values[6:9]) if len(values) == 9 else (0.0, 1.0, 0.0)
    try:
        return Camera(_vec3(values[0:3]), _vec3(values[3:6]), up, fov)
    except ValueError as exc:
        raise ValueError(f"--camera: {exc}") from None


class ViewerState:
    """What the viewer shows, with no pyvista: order, switches, panel, pick and the cached render.

    Every state change that needs new rays (:meth:`set_order`,
    :meth:`toggle`) renders once; the coherence map is derived from that
    render's triangle ids (:func:`derive_coherence`); changing the panel or
    picking traces nothing new (a pick traces its one ray for the hit
    distance).

    Parameters
    ----------
    scene : Scene or str
        A loaded scene or anything :func:`wtrace.load_scene` accepts.
    width, height : int
        Image size (``height`` defaults to ``width``).
    order : str
        Traversal order, one of :data:`wtrace.geometry.orders.ORDERS`.
    optimizations : str, iterable or Optimizations
        Anything :meth:`wtrace.Optimizations.parse` accepts.
    panel : str
        Initial 2D panel, one of :data:`PANELS`.
    max_depth, threads : int
        Passed to :func:`wtrace.rendering.renderer.render`.
    camera : Camera, optional
        The panel's camera (default the scene's).

    Attributes
    ----------
    camera : Camera
        The camera of the current render (:meth:`set_camera`, :meth:`apply`).
    frame_seconds : float
        Wall time of the current render.
    show_time : bool
        Whether the panel's title gives the frame time (default True; off for reproducible figures).
    result : RenderResult
        Of the current order and switches.
    coherence : CoherenceResult
        Derived from ``result``.
    picked : PixelInfo or None
        The last pick (refreshed by every re-trace).
    renders : int
        How many renders this state has run.
    heat_max : float
        Largest total steps per pixel over every render so far: the shared
        upper colour limit of the heatmap panel.
    """

    def __init__(
        self,
        scene: Any,
        width: int = 128,
        height: int | None = None,
        order: str = "hilbert",
        optimizations: Any = "all",
        *,
        panel: str = "image",
        max_depth: int = 4,
        threads: int | None = 1,
        camera: Any = None,
    ) -> None:
        from wtrace.base.optimizations import Optimizations
        from wtrace.geometry.camera import Camera
        from wtrace.scene import as_scene

        self.scene = as_scene(scene)
        if camera is not None and not isinstance(camera, Camera):
            raise TypeError(f"camera must be a wtrace.Camera, got {type(camera).__name__}")
        self.camera = self.scene.camera if camera is None else camera
        self.width = int(width)
        self.height = int(width if height is None else height)
        if order not in ORDERS:
            raise ValueError(f"unknown order {order!r}; valid orders: {', '.join(ORDERS)}")
        if panel not in PANELS:
            raise ValueError(f"unknown panel {panel!r}; valid panels: {', '.join(PANELS)}")
        self.order = order
        self.opts = Optimizations.parse(optimizations)
        self.panel = panel
        self.max_depth = int(max_depth)
        self.threads = threads
        self.picked: PixelInfo | None = None
        self.result: Any = None
        self.coherence: Any = None
        self.renders = 0
        self.recording: list | None = None  # the cameras of the frames shown while recording (key k)
        self.record_to: Path | None = None  # where stop_recording writes the path (--record FILE)
        self.frame_seconds = 0.0
        self.show_time = True  # the frame time in the panel's title (off for reproducible figures)
        self.heat_max = 1.0
        self._rank = np.empty(0, dtype=np.int64)  # pixel -> position in the order; set by retrace()
        self.retrace()

    # ----------------------------------------------------------- properties
    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``."""
        return self.width, self.height

    @property
    def optimizations(self) -> frozenset[str]:
        """Names of the switches that are on."""
        return self.opts.names

    @property
    def opt_name(self) -> str:
        """Canonical name of the current switches ("all", "none", "pet+occ", ...)."""
        return str(self.opts)

    def status(self) -> str:
        """One-line summary: scene, size, order, switches, coherence count."""
        c = self.coherence
        pct = 100.0 * c.count / c.pixels if c.pixels else 0.0
        rec = "" if self.recording is None else f" · recording {len(self.recording)} frames"
        return (
            f"{self.scene.name} {self.width}x{self.height} · {self.order} · opt {self.opt_name} · "
            f"coherent {c.count}/{c.pixels} ({pct:.1f}%){rec}"
        )

    # -------------------------------------------------------------- tracing
    def retrace(self) -> None:
        """Render the current camera, order and switches once and derive the coherence map from it."""
        self.apply(self.render_frame(self.request()))

    def request(self, camera: Any = None) -> "FrameRequest":
        """What a frame of the current order and switches from ``camera`` (default the current one) needs."""
        return FrameRequest(self.camera if camera is None else camera, self.order, self.opts)

    def render_frame(self, request: "FrameRequest") -> "LiveFrame":
        """Render one frame of ``request`` without changing the state (safe on a worker thread)."""
        from wtrace.geometry.orders import pixel_order
        from wtrace.rendering.renderer import render

        w, h = self.size
        start = time.perf_counter()
        result = render(self.scene, w, h, request.order, request.opts, max_depth=self.max_depth, threads=self.threads,
                        stats=True, camera=request.camera)
        xy = pixel_order(request.order, w, h)
        coherence = derive_coherence(result, xy)
        rank = np.empty(w * h, dtype=np.int64)
        rank[xy[:, 1].astype(np.int64) * w + xy[:, 0]] = np.arange(len(xy))
        return LiveFrame(request, result, coherence, rank, time.perf_counter() - start)

    def apply(self, frame: "LiveFrame") -> bool:
        """Show ``frame`` (its camera becomes the state's); False, and nothing changes, when its order or
        switches are no longer the state's (a live frame overtaken by a key)."""
        if frame.request.order != self.order or frame.request.opts != self.opts:
            return False
        self.camera = frame.request.camera
        if self.recording is not None and (not self.recording or self.recording[-1] != self.camera):
            self.recording.append(self.camera)
        self.result, self.coherence, self._rank = frame.result, frame.coherence, frame.rank
        self.frame_seconds = frame.seconds
        self.renders += 1
        self.heat_max = max(self.heat_max, float(self.result.total_steps.max()))
        if self.picked is not None:
            self.picked = self.pick(self.picked.x, self.picked.y)
        return True

    def start_recording(self) -> None:
        """Record the camera of every frame shown from now on (the current one first)."""
        self.recording = [self.camera]

    def stop_recording(self) -> Any:
        """Stop recording: the recorded :class:`wtrace.CameraPath` (None if not recording), written to
        :attr:`record_to` when set (:func:`wtrace.output.io.write_camera_path`)."""
        from wtrace.geometry.path import CameraPath
        from wtrace.output.io import write_camera_path

        path, self.recording = (None if self.recording is None else CameraPath(tuple(self.recording))), None
        if path is not None and self.record_to is not None:
            write_camera_path(self.record_to, path)
        return path

    def set_camera(self, camera: Any) -> None:
        """Render from ``camera`` (a :class:`wtrace.Camera`), here and now."""
        from wtrace.geometry.camera import Camera

        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a wtrace.Camera, got {type(camera).__name__}")
        self.apply(self.render_frame(self.request(camera)))

    def previous_pixel(self, x: int, y: int) -> tuple[int, int] | None:
        """The pixel traced just before ``(x, y)`` in the current order (None for the first)."""
        k = int(self._rank[int(y) * self.width + int(x)])
        if k == 0:
            return None
        px, py = self.coherence.order_xy[k - 1]
        return int(px), int(py)

    def pick(self, x: int, y: int) -> PixelInfo:
        """Collect pixel ``(x, y)``'s entries and trace its one primary ray for the hit distance; sets :attr:`picked`.

        Raises
        ------
        ValueError
            If ``(x, y)`` lies outside the image.
        """
        from wtrace.accel.device import scene_bvh
        from wtrace.tracing.closest import trace

        w, h = self.size
        origin, direction = self.camera.pixel_ray(x, y, w, h)
        x, y = int(x), int(y)
        hits = trace(scene_bvh(self.scene), origin[None, :], direction[None, :])
        tri = int(hits.triangle[0])
        t = float(hits.t[0])
        point = origin.astype(np.float64) + t * direction.astype(np.float64) if tri >= 0 else None
        c = self.coherence
        info = PixelInfo(
            x=x, y=y, origin=origin, direction=direction, triangle=tri, t=t, point=point,
            steps=int(c.steps[y, x]), nodes=int(c.nodes[y, x]), leaves=int(c.leaves[y, x]), tests=int(c.tests[y, x]),
            coherent=bool(c.same[y, x]), previous=self.previous_pixel(x, y), order=self.order,
        )  # fmt: skip
        self.picked = info
        return info

    def set_order(self, kind: str) -> None:
        """Switch the traversal order and re-render."""
        if kind not in ORDERS:
            raise ValueError(f"unknown order {kind!r}; valid orders: {', '.join(ORDERS)}")
        self.order = kind
        self.retrace()

    def cycle_order(self) -> str:
        """Next order of :data:`ORDERS` (re-rendered); returns its name."""
        self.set_order(ORDERS[(ORDERS.index(self.order) + 1) % len(ORDERS)])
        return self.order

    def toggle(self, opt: str) -> bool:
        """Flip one switch of :data:`wtrace.OPTIMIZATIONS` and re-render; returns its new state."""
        from wtrace.base.optimizations import OPTIMIZATIONS

        if opt not in OPTIMIZATIONS:
            raise ValueError(f"unknown optimization {opt!r}; valid: {', '.join(OPTIMIZATIONS)}")
        self.opts = self.opts.replace(**{opt: not getattr(self.opts, opt)})
        self.retrace()
        return opt in self.opts

    def cycle_panel(self) -> str:
        """Next panel of :data:`PANELS`; returns its name (nothing is traced)."""
        self.panel = PANELS[(PANELS.index(self.panel) + 1) % len(PANELS)]
        return self.panel

    def on_key(self, key: str) -> bool:
        """The state change of a key of :data:`KEYS` (``h`` is the window's); True if the state changed."""
        if key == "n":
            self.cycle_panel()
        elif key == "o":
            self.cycle_order()
        elif key in TOGGLE_KEYS:
            self.toggle(TOGGLE_KEYS[key])
        elif key == "k":
            self.start_recording() if self.recording is None else self.stop_recording()
        else:
            return False
        return True

    # ----------------------------------------------------------- 2D panel
    def heat_clim(self) -> tuple[float, float]:
        """Colour limits of the heatmap panel: ``(0, heat_max)``, shared by every render so far."""
        return 0.0, self.heat_max

    def panel_values(self) -> tuple[np.ndarray, bool]:
        """The current panel's map and whether it is RGB.

        Returns
        -------
        values : ndarray
            ``(H, W, 3)`` uint8 for ``image`` / ``coherence``, ``(H, W)``
            float64 total traversal steps for ``heatmap``.
        rgb : bool
        """
        from wtrace.output.png import to_rgb_uint8

        if self.panel == "image":
            return to_rgb_uint8(self.result.image), True
        if self.panel == "coherence":
            rgb = np.zeros(self.coherence.same.shape + (3,), np.uint8)
            rgb[self.coherence.same] = (0, 0, 255)  # viz.COHERENT_RGB
            return rgb, True
        return np.asarray(self.result.total_steps, np.float64), False

    def panel_title(self) -> str:
        """The panel's title: what it shows, the switches and the frame's time."""
        frame = f"opt {self.opt_name}" + (f" · {1000.0 * self.frame_seconds:.0f} ms" if self.show_time else "")
        if self.camera != self.scene.camera:
            frame += " · view camera"
        if self.panel == "image":
            return f"image · {self.order} · {frame}"
        if self.panel == "coherence":
            c = self.coherence
            return f"coherence · {self.order} · {c.count}/{c.pixels} ({100.0 * c.fraction:.1f}%) · {frame}"
        total = int(np.asarray(self.result.total_steps).sum())
        return f"steps (all rays) · {total:,} · {frame}"

    def panel_scale(self) -> int:
        """Screen pixels per image pixel in the panel (integer, pixel exact)."""
        return max(1, _PANEL_TARGET // max(self.width, self.height))


# --------------------------------------------------------------------------- #
# Window
# --------------------------------------------------------------------------- #
class LivePanel:
    """The live part of :class:`ViewerWindow`: the 2D panel follows the 3-D pane's camera.

    Every move of the 3-D camera (orbit, zoom, pan: VTK's camera ``ModifiedEvent``)
    that changes its pose becomes a :class:`LiveRenderer` request; a timer on the
    event thread (:meth:`poll`) shows each finished frame.
    """

    state: ViewerState
    _plotter: Any

    def __init__(self) -> None:
        self.live: LiveRenderer | None = None
        self._last_pose: tuple | None = None  # the 3-D pane's pose last turned into a request
        self._quiet = False  # True while the window itself moves the 3-D camera

    def refresh(self) -> None:  # pragma: no cover - ViewerWindow's
        raise NotImplementedError

    def _draw_status(self) -> None:  # pragma: no cover - ViewerWindow's
        raise NotImplementedError

    def _attach_live(self, p: Any, off_screen: bool) -> None:
        """Start the worker, watch the 3-D camera and, on screen, poll for frames from a timer (tests poll themselves)."""
        if self.live is None:
            self.live = LiveRenderer(lambda request: self.state.render_frame(request))
        self._last_pose = self._view_pose()
        p.renderers[0].camera.AddObserver("ModifiedEvent", lambda *_: self._on_view_changed())
        if p.iren is not None and not off_screen:
            p.iren.add_observer("TimerEvent", lambda *_: self.poll())
            p.iren.create_timer(_POLL_MS)

    def _view_pose(self) -> tuple | None:
        """The 3-D pane's camera pose (position, focal point, view up, view angle), or None without a plotter."""
        if self._plotter is None:
            return None
        c = self._plotter.renderers[0].camera
        return (tuple(c.GetPosition()), tuple(c.GetFocalPoint()), tuple(c.GetViewUp()), float(c.GetViewAngle()))

    def _on_view_changed(self) -> None:
        """The 3-D camera moved (orbit, zoom, pan): ask for the panel's frame from its new pose."""
        pose = self._view_pose()
        if self._quiet or pose is None or pose == self._last_pose or self.live is None:
            return  # a clipping-range update, say: the pose is the same
        self._last_pose = pose
        cam = camera_of_view(*pose)
        if cam is not None:
            self.live.request(self.state.request(cam))

    def poll(self) -> bool:
        """Show the newest finished live frame, if any (on the event thread); True when the panel changed."""
        frame = self.live.take() if self.live is not None else None
        if frame is None:
            if self.live is not None and self.live.error and self._plotter is not None:
                self._draw_status()
            return False
        if not self.state.apply(frame):
            return False
        self.refresh()
        return True

    def close(self) -> None:
        """Stop the live worker, save a recording in progress (:meth:`ViewerState.stop_recording`), close the plotter."""
        if self.state.recording is not None and self.state.record_to is not None:
            self.state.stop_recording()
        if self.live is not None:
            self.live.close()
            self.live = None
        if self._plotter is not None:
            self._plotter.close()
            self._plotter = None


class ViewerWindow(LivePanel):
    """Draws a :class:`ViewerState` into a two-viewport pyvista plotter; keys and clicks change the state.

    Parameters
    ----------
    state : ViewerState
    """

    def __init__(self, state: ViewerState) -> None:
        if not isinstance(state, ViewerState):
            raise TypeError(f"state must be a ViewerState, got {type(state).__name__}")
        super().__init__()
        self.state = state
        self._plotter = None
        self._bar = False

    # -------------------------------------------------------------- layout
    def panel_layout(self) -> tuple[tuple[int, int], tuple[int, int, int, int]]:
        """Viewport size of each of the two columns and the panel's (top, right, bottom, left) margins."""
        from wtrace.output import viz
        st, s = self.state, self.state.panel_scale()
        margins = (viz.TITLE_PX, viz.BAR_PX, 0, 0)
        return (st.width * s + margins[1], st.height * s + margins[0]), margins

    def window_size(self) -> tuple[int, int]:
        """The viewer window's (width, height) in screen pixels: two equal columns."""
        (vw, vh), _ = self.panel_layout()
        return 2 * vw, vh

    # -------------------------------------------------------------- plotter
    def plotter(self, off_screen: bool = False, window_size: tuple[int, int] | None = None) -> Any:
        """Build the two-viewport :class:`pyvista.Plotter` (never calls ``show``).

        Interactive bindings (:data:`KEYS`, click picking) are installed when
        the plotter has an interactor; they call :meth:`on_key` / :meth:`on_click`.

        Raises
        ------
        wtrace.output.gl.RenderingUnavailable
            If off-screen/on-screen OpenGL rendering does not work here.
        """
        gl.configure_headless()
        gl.probe_rendering()
        import pyvista as pv

        size = window_size or self.window_size()
        p = pv.Plotter(shape=(1, 2), off_screen=bool(off_screen), window_size=[int(size[0]), int(size[1])], border=False)
        p.set_background("black", all_renderers=True)  # type: ignore[arg-type]  # pyvista's decorator hides the signature
        self._plotter = p
        self._bar = False
        p.subplot(0, 0)
        self._draw_scene(p)
        p.subplot(0, 1)
        self._draw_panel()
        self._draw_pick()
        self._draw_status()
        self._attach_live(p, bool(off_screen))
        if p.iren is not None:  # off-screen plotters have one too (tests drive it)
            for key in KEYS:
                p.add_key_event(key, lambda key=key: self.on_key(key))  # type: ignore[arg-type]  # as above
            p.track_click_position(self._click_callback, side="left", viewport=True)  # type: ignore[arg-type]
            # keep the 2D panel's camera fixed (a drag there would rotate it)
            p.iren.add_observer("InteractionEvent", lambda *_: self._fit_panel())
        return p

    def on_key(self, key: str) -> None:
        """What a key of :data:`KEYS` does; then redraw."""
        if key == "h":
            self.home()
        elif self.state.on_key(key):
            self.refresh()

    def home(self) -> None:
        """Put the 3-D pane's camera at the scene camera (eye, target, up, field of view) and ask for the
        panel's frame from there."""
        p = self._plotter
        if p is None:
            return
        cam = self.state.scene.camera
        ren = p.renderers[0]
        self._quiet = True
        try:
            ren.camera_position = [tuple(map(float, cam.eye)), tuple(map(float, cam.target)), tuple(map(float, cam.up))]
            ren.camera.view_angle = float(cam.fov)
            ren.reset_camera_clipping_range()
        finally:
            self._quiet = False
        self._last_pose = self._view_pose()
        if self.live is not None:
            self.live.request(self.state.request(cam))
        self._render()

    def on_click(self, display_xy: tuple[float, float]) -> PixelInfo | None:
        """Pick the pixel under window display coordinates (VTK, origin bottom-left).

        Clicks outside the 2D panel's map are ignored (returns None).
        """
        p = self._plotter
        if p is None:
            return None
        st = self.state
        ren = p.renderers[1]
        win_w, win_h = p.window_size
        vx0, vy0, vx1, vy1 = ren.GetViewport()
        dx, dy = float(display_xy[0]), float(display_xy[1])
        if not (vx0 * win_w <= dx < vx1 * win_w and vy0 * win_h <= dy < vy1 * win_h):
            return None
        xy = world_to_pixel(display_to_world(ren, dx, dy), st.width, st.height)
        if xy is None:
            return None
        info = st.pick(*xy)
        self._draw_pick()
        self._render()
        return info

    def _click_callback(self, position: Any) -> None:
        self.on_click(position)

    def refresh(self) -> None:
        """Redraw the 2D panel, the frustum, the pick and the status text after a state change."""
        if self._plotter is None:
            return
        self._draw_frustum()
        self._draw_panel()
        self._draw_pick()
        self._draw_status()
        self._render()

    def _render(self) -> None:
        p = self._plotter
        if p is not None and p.ren_win is not None:
            p.render()

    # ------------------------------------------------------------ drawing
    def _scene_polydata(self) -> Any:
        import pyvista as pv

        s = self.state.scene
        faces = np.hstack([np.full((len(s.faces), 1), 3, np.int64), s.faces.astype(np.int64)]).ravel()
        mesh = pv.PolyData(s.vertices.astype(np.float64), faces)
        colors = np.array([m.color for m in s.materials], np.float64).reshape(-1, 3)
        rgb = np.clip(colors[np.asarray(s.material_ids, np.int64)] * 255.0, 0, 255).astype(np.uint8)
        mesh.cell_data["material"] = rgb
        return mesh

    def _diag(self) -> float:
        lo, hi = self.state.scene.bounds
        return float(np.linalg.norm(np.asarray(hi, np.float64) - lo)) or 1.0

    def frustum(self, distance: float | None = None) -> Any:
        """Camera frustum lines: eye to the four image corners at ``distance`` (default: eye-target) and the far rectangle."""
        import pyvista as pv

        st = self.state
        cam = st.camera
        right, up, forward = cam.basis()
        eye = np.asarray(cam.eye, np.float64)
        dist = float(distance) if distance else float(np.linalg.norm(np.subtract(cam.target, cam.eye)))
        th = math.tan(math.radians(cam.fov) * 0.5)
        tw = th * st.width / st.height
        corners = [eye + dist * (forward + sx * tw * right + sy * th * up) for sx, sy in ((-1, 1), (1, 1), (1, -1), (-1, -1))]
        pts = np.vstack([eye] + corners)
        lines = [2, 0, 1, 2, 0, 2, 2, 0, 3, 2, 0, 4, 5, 1, 2, 3, 4, 1]
        return pv.PolyData(pts, lines=np.array(lines, np.int64))

    def _draw_scene(self, p: Any) -> None:
        scene = self.state.scene
        p.add_mesh(self._scene_polydata(), scalars="material", rgb=True, show_scalar_bar=False, name="scene")
        self._draw_frustum()
        lights = np.array([l.position for l in scene.lights], np.float64).reshape(-1, 3)
        if len(lights):
            p.add_points(lights, color=_FRUSTUM_RGB, point_size=14, render_points_as_spheres=True, name="lights")
        _text(
            p, "keys: n panel · o order · F1-F6 pet/seed/occ/set/packet/wide · h scene camera · k record · click the map",
            position="lower_left", font_size=_FONT - 1, color="gray", name="help",
        )  # fmt: skip
        # Look at the render camera from behind, above and to the side, so the
        # frustum and picked rays are in view.
        cam = scene.camera
        right, up, forward = cam.basis()
        eye = np.asarray(cam.eye, np.float64)
        target = np.asarray(cam.target, np.float64)
        d = float(np.linalg.norm(target - eye))
        pos = eye - 0.55 * d * forward + 0.4 * d * up + 0.5 * d * right
        pos = self._unoccluded(eye, pos)  # interiors (sponza, sibenik): stay inside the room
        p.camera_position = [tuple(pos), tuple(eye + 0.65 * d * forward), tuple(up)]
        p.camera.view_angle = 50.0
        p.reset_camera_clipping_range()

    def _draw_frustum(self) -> None:
        """The panel camera's frustum in the 3-D pane."""
        p = self._plotter
        self._quiet = True  # adding an actor may touch the 3-D camera's clipping range
        try:
            p.subplot(0, 0)
            p.add_mesh(self.frustum(), color=_FRUSTUM_RGB, line_width=2, lighting=False, name="frustum", reset_camera=False)
        finally:
            self._quiet = False

    def _unoccluded(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """``end``, or the point 80% of the way to the first surface between ``start`` and ``end``."""
        from wtrace.accel.device import scene_bvh
        from wtrace.tracing.closest import trace

        offset = end - start
        dist = float(np.linalg.norm(offset))
        if dist == 0.0:
            return end
        hits = trace(scene_bvh(self.state.scene), start[None, :], (offset / dist)[None, :], tmax=dist)
        if hits.triangle[0] >= 0:
            return start + 0.8 * float(hits.t[0]) * offset / dist
        return end

    def _fit_panel(self) -> None:
        from wtrace.output import viz
        p = self._plotter
        if p is None:
            return
        _, margins = self.panel_layout()
        ren = p.renderers[1]
        win_w, win_h = p.window_size
        x0, y0, x1, y1 = ren.GetViewport()
        viz.fit_camera(ren, self.state.width, self.state.height, ((x1 - x0) * win_w, (y1 - y0) * win_h), margins)

    def _draw_panel(self) -> None:
        from wtrace.output import viz
        p, st = self._plotter, self.state
        p.subplot(0, 1)
        values, rgb = st.panel_values()
        grid = viz.image_data(values, "rgb" if rgb else "steps")
        if self._bar:
            p.remove_scalar_bar("steps", render=False)
            self._bar = False
        (vw, vh), margins = self.panel_layout()
        if rgb:
            p.add_mesh(grid, scalars="rgb", rgb=True, lighting=False, show_scalar_bar=False, name="panel")
        else:
            clim = st.heat_clim()
            actor = p.add_mesh(
                grid, scalars="steps", cmap=viz.lookup_table("viridis", clim), clim=clim,
                lighting=False, show_scalar_bar=False, name="panel",
            )  # fmt: skip
            p.add_scalar_bar(mapper=actor.mapper, **viz.scalar_bar_args(vw, vh, margins[1], margins[0], "steps"))
            self._bar = True
        p.remove_actor("panel_title", render=False)
        lines = viz.title_lines(st.panel_title(), vw - margins[1])
        viz.add_label(p, "\n".join(lines), (vw - margins[1]) / 2, vh - 4, viz.TITLE_FONT, align="center", valign="top",
                      name="panel_title")
        self._fit_panel()

    def _draw_status(self) -> None:
        p = self._plotter
        p.subplot(0, 0)
        text = self.state.status()
        if self.live is not None and self.live.error:
            text += f"\nlive frame failed: {self.live.error}"
        _text(p, text, position="upper_left", font_size=_FONT + 2, color="white", name="status")
        p.subplot(0, 1)

    def _draw_pick(self) -> None:
        import pyvista as pv

        p, st = self._plotter, self.state
        for name in ("ray", "hit_triangle", "hit_point", "pick_text"):
            p.renderers[0].remove_actor(name, render=False)
        for name in ("pick_box", "prev_box"):
            p.renderers[1].remove_actor(name, render=False)
        info = st.picked
        if info is None:
            return
        p.subplot(0, 0)
        o = info.origin.astype(np.float64)
        end = info.point if info.hit and info.point is not None else o + 1.5 * self._diag() * info.direction.astype(np.float64)
        p.add_mesh(pv.Line(o, end), color=_RAY_RGB, line_width=3, lighting=False, name="ray")
        if info.hit and info.point is not None:
            tri = st.scene.vertices[st.scene.faces[info.triangle]].astype(np.float64)
            tri = tri - 1e-3 * self._diag() * info.direction.astype(np.float64)  # in front of the mesh
            p.add_mesh(pv.PolyData(tri, faces=[3, 0, 1, 2]), color=_HIT_RGB, lighting=False, name="hit_triangle")
            p.add_points(info.point[None, :], color=_HIT_RGB, point_size=10, render_points_as_spheres=True, name="hit_point")
        _text(p, info.describe(), position=(6, 22), font_size=_FONT - 1, color="white", name="pick_text")
        p.subplot(0, 1)
        p.add_mesh(self._pixel_box(info.x, info.y), color=_HIT_RGB, line_width=2, lighting=False, name="pick_box")
        if info.previous is not None:
            p.add_mesh(self._pixel_box(*info.previous, ticks=False), color="orange", line_width=2, lighting=False, name="prev_box")

    def _pixel_box(self, x: int, y: int, ticks: bool = True) -> Any:
        """Outline of pixel ``(x, y)`` in the 2D panel, with crosshair ticks 8 screen pixels long."""
        import pyvista as pv

        cx, cy = pixel_to_world(x, y, self.state.height)
        r, tick = 0.5, (0.5 + 8.0 / self.state.panel_scale()) if ticks else 0.5
        pts = [(cx - r, cy - r), (cx + r, cy - r), (cx + r, cy + r), (cx - r, cy + r)]
        pts += [(cx - r, cy), (cx - tick, cy), (cx + r, cy), (cx + tick, cy)]
        pts += [(cx, cy - r), (cx, cy - tick), (cx, cy + r), (cx, cy + tick)]
        pts3 = np.hstack([np.array(pts, np.float64), np.full((len(pts), 1), 0.5)])
        lines = [5, 0, 1, 2, 3, 0] + [v for i in range(4, 12, 2) for v in (2, i, i + 1)]
        return pv.PolyData(pts3, lines=np.array(lines, np.int64))


class Viewer(ViewerWindow):
    """A :class:`ViewerWindow` on a new :class:`ViewerState` (arguments as :class:`ViewerState`)."""

    def __init__(self, scene: Any, *args: Any, **kwargs: Any) -> None:
        super().__init__(ViewerState(scene, *args, **kwargs))


def _text(p: Any, text: str, **kwargs: Any) -> Any:
    """``p.add_text`` on a translucent black background (readable over bright geometry)."""
    actor = p.add_text(text, **kwargs)
    prop = actor.GetTextProperty() if hasattr(actor, "GetTextProperty") else None
    if prop is not None:
        prop.SetBackgroundColor(0.0, 0.0, 0.0)
        prop.SetBackgroundOpacity(0.6)
    return actor


# --------------------------------------------------------------------------- #
# Command line
# --------------------------------------------------------------------------- #
def keys_help() -> str:
    """The viewer's keys as an indented list (``wtrace view --help``)."""
    rows = {**KEYS, "click": "pick the pixel under the mouse in the 2D panel"}
    width = max(len(k) for k in rows)
    return "keys:\n" + "\n".join(f"  {k:<{width}}  {v}" for k, v in rows.items())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wtrace view`` (its help lists the keys)."""
    parser.description = "Interactive viewer: the scene in 3-D beside a 2-D panel (image, coherence map, step heatmap)."
    parser.epilog = keys_help()
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument(
        "scene", metavar="SCENE",
        help="bundled scene name (bunny, conference, office, sibenik, sponza), a .toml descriptor or a mesh file",
    )  # fmt: skip
    parser.add_argument(
        "--size", type=int, nargs="+", default=[128], metavar="N",
        help="image size: one number for a square W=H image, or two for W H (default 128)",
    )  # fmt: skip
    parser.add_argument("--order", default="hilbert", choices=ORDERS, help="traversal order (default hilbert)")
    parser.add_argument("--opt", default="all", help='optimizations: "all" (default), "none", "thesis" or e.g. pet,seed,occ,set')
    parser.add_argument(
        "--panel", default="image", choices=PANELS, help="initial 2D panel (default image; key n cycles)"
    )
    parser.add_argument("--screenshot", type=Path, default=None, metavar="FILE",
                        help="render the viewer window off-screen to this PNG and exit (works headless)")
    parser.add_argument("--pick", type=int, nargs=2, default=None, metavar=("X", "Y"),
                        help="pre-pick pixel X Y (y = 0 is the top row); handy with --screenshot")
    parser.add_argument("--threads", type=int, default=None, help="CPU threads for tracing (default: all cores)")
    parser.add_argument("--record", type=Path, default=None, metavar="FILE",
                        help="record the panel's cameras from the start (key k stops and starts) and save them as a "
                             "camera path, .toml or .json (docs/formats.md), when recording stops or the window closes")
    parser.add_argument("--camera", default=None, metavar="EYE,TARGET,UP",
                        help="the panel's camera: 9 numbers ex,ey,ez,tx,ty,tz,ux,uy,uz (or 6, up 0,1,0), the scene's "
                             "field of view; write --camera=... when it starts with a minus (default the scene camera)")


def run(args: argparse.Namespace) -> int:
    """``wtrace view``: open the viewer, or with ``--screenshot`` write it to a PNG. Returns the exit status."""
    screenshot = getattr(args, "screenshot", None)
    if screenshot is None and not gl.has_display():
        print(f"wtrace view: {NO_DISPLAY_MESSAGE}", file=sys.stderr)
        return 2
    size = list(args.size) if isinstance(args.size, (list, tuple)) else [int(args.size)]
    if len(size) not in (1, 2):
        print(f"wtrace view: --size takes W or W H, got {len(size)} numbers", file=sys.stderr)
        return 2
    width, height = int(size[0]), int(size[-1])
    try:
        gl.probe_rendering()
    except gl.RenderingUnavailable as exc:
        print(f"wtrace view: {_one_line(exc)}", file=sys.stderr)
        return 2
    camera = None
    if getattr(args, "camera", None) is not None:
        from wtrace.scene import SceneError, as_scene

        try:
            scene = as_scene(args.scene)
            camera = parse_camera(args.camera, scene.camera.fov)
        except (SceneError, ValueError) as exc:
            print(f"wtrace view: {_one_line(exc)}", file=sys.stderr)
            return 2
        args.scene = scene
    viewer = Viewer(
        args.scene, width, height, args.order, args.opt,
        panel=getattr(args, "panel", "image"), threads=getattr(args, "threads", None), camera=camera,
    )  # fmt: skip
    if args.pick is not None:
        viewer.state.pick(int(args.pick[0]), int(args.pick[1]))
    if getattr(args, "record", None) is not None:
        from wtrace.output.io import CAMERA_PATH_FORMATS, OutputError, check_out_file

        try:
            viewer.state.record_to = check_out_file(args.record, CAMERA_PATH_FORMATS)
        except OutputError as exc:
            print(f"wtrace view: {_one_line(exc)}", file=sys.stderr)
            return 2
        viewer.state.start_recording()
    try:
        p = viewer.plotter(off_screen=screenshot is not None)
    except gl.RenderingUnavailable as exc:  # pragma: no cover - probe already passed
        print(f"wtrace view: {_one_line(exc)}", file=sys.stderr)
        return 2
    if screenshot is not None:
        from wtrace.output.png import write_png

        path = Path(screenshot)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_png(path, np.ascontiguousarray(p.screenshot(None, return_img=True)[..., :3]))
        viewer.close()
        print(path)
        return 0
    print(viewer.state.status())
    try:
        p.show(title=f"wtrace view {viewer.state.scene.name}")
    finally:
        viewer.close()
    return 0


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
