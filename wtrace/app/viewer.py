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
``h`` puts the 3-D pane back at the scene camera; a left click on the 2D panel
picks a pixel.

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wtrace.output import gl
from wtrace.geometry.orders import ORDERS

__all__ = [
    "KEYS",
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
    "display_to_world",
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
    "h": "3-D pane back to the scene camera",
}
#: Keys VTK's vtkInteractorStyle (e/q exit, f fly-to, p pick, r reset, s/w surface/wireframe,
#: u user, 3 stereo, j/t joystick/trackball, c/a camera/actor, m animation) and pyvista
#: (q, b, v, C, Up, Down, plus, minus) already bind; wtrace uses none of them.
RESERVED_KEYS: frozenset[str] = frozenset(
    [*"eEqQfFpPrRsSwWuU3jJtTcCaAmM", "b", "v", "Up", "Down", "plus", "minus"]
)
#: Printed by :func:`run` on a headless machine without ``--screenshot``.
NO_DISPLAY_MESSAGE = "no display found; use --screenshot FILE to render the viewer off-screen"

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
        The pixel's primary ray, ``scene.camera.pixel_ray(x, y, W, H)``.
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

    Attributes
    ----------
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
    ) -> None:
        from wtrace.base.optimizations import Optimizations
        from wtrace.scene import as_scene

        self.scene = as_scene(scene)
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
        return (
            f"{self.scene.name} {self.width}x{self.height} · {self.order} · opt {self.opt_name} · "
            f"coherent {c.count}/{c.pixels} ({pct:.1f}%)"
        )

    # -------------------------------------------------------------- tracing
    def retrace(self) -> None:
        """Render the current order and switches once and derive the coherence map from it."""
        from wtrace.geometry.orders import pixel_order
        from wtrace.rendering.renderer import render

        w, h = self.size
        self.result = render(self.scene, w, h, self.order, self.opts, max_depth=self.max_depth, threads=self.threads, stats=True)
        self.renders += 1
        xy = pixel_order(self.order, w, h)
        self.coherence = derive_coherence(self.result, xy)
        rank = np.empty(w * h, dtype=np.int64)
        rank[xy[:, 1].astype(np.int64) * w + xy[:, 0]] = np.arange(len(xy))
        self._rank = rank
        self.heat_max = max(self.heat_max, float(self.result.total_steps.max()))
        if self.picked is not None:
            self.picked = self.pick(self.picked.x, self.picked.y)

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
        origin, direction = self.scene.camera.pixel_ray(x, y, w, h)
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
        if self.panel == "image":
            return f"image · {self.order} · opt {self.opt_name}"
        if self.panel == "coherence":
            c = self.coherence
            return f"coherence · {self.order} · {c.count}/{c.pixels} ({100.0 * c.fraction:.1f}%)"
        total = int(np.asarray(self.result.total_steps).sum())
        return f"steps (all rays) · opt {self.opt_name} · {total:,}"

    def panel_scale(self) -> int:
        """Screen pixels per image pixel in the panel (integer, pixel exact)."""
        return max(1, _PANEL_TARGET // max(self.width, self.height))


# --------------------------------------------------------------------------- #
# Window
# --------------------------------------------------------------------------- #
class ViewerWindow:
    """Draws a :class:`ViewerState` into a two-viewport pyvista plotter; keys and clicks change the state.

    Parameters
    ----------
    state : ViewerState
    """

    def __init__(self, state: ViewerState) -> None:
        if not isinstance(state, ViewerState):
            raise TypeError(f"state must be a ViewerState, got {type(state).__name__}")
        self.state = state
        self._plotter: Any = None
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
        """Put the 3-D pane's camera at the scene camera (eye, target, up, field of view)."""
        p = self._plotter
        if p is None:
            return
        cam = self.state.scene.camera
        ren = p.renderers[0]
        ren.camera_position = [tuple(map(float, cam.eye)), tuple(map(float, cam.target)), tuple(map(float, cam.up))]
        ren.camera.view_angle = float(cam.fov)
        ren.reset_camera_clipping_range()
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
        """Redraw the 2D panel, the pick and the status text after a state change."""
        if self._plotter is None:
            return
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
        cam = st.scene.camera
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
        p.add_mesh(self.frustum(), color=_FRUSTUM_RGB, line_width=2, lighting=False, name="frustum")
        lights = np.array([l.position for l in scene.lights], np.float64).reshape(-1, 3)
        if len(lights):
            p.add_points(lights, color=_FRUSTUM_RGB, point_size=14, render_points_as_spheres=True, name="lights")
        _text(
            p, "keys: n panel · o order · F1-F6 pet/seed/occ/set/packet/wide · h scene camera · click the map",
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
        _text(p, self.state.status(), position="upper_left", font_size=_FONT + 2, color="white", name="status")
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
    viewer = Viewer(
        args.scene, width, height, args.order, args.opt,
        panel=getattr(args, "panel", "image"), threads=getattr(args, "threads", None),
    )  # fmt: skip
    if args.pick is not None:
        viewer.state.pick(int(args.pick[0]), int(args.pick[1]))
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
        p.close()
        print(path)
        return 0
    print(viewer.state.status())
    p.show(title=f"wtrace view {viewer.state.scene.name}")
    return 0


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
