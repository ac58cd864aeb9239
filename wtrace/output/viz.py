"""pyvista visualisation of coherence maps, step heatmaps, images and orders.

Every public plotting function builds and returns a :class:`pyvista.Plotter`
and never calls ``show()``.  With ``screenshot=path`` the plotter renders
off-screen and writes a PNG there (atomically, see :mod:`wtrace.output.io`).

Maps are drawn pixel-exact: an ``(H, W)`` map becomes a flat
``pyvista.ImageData`` of ``W x H`` cells (one cell per map pixel, map row 0 at
the top of the picture), coloured with cell data and no lighting, viewed with a
parallel-projection camera looking down ``-z`` and fitted so one map pixel is
exactly ``scale x scale`` screen pixels (``scale = 1`` for maps of 256 pixels
or more).  Titles (one font size, :data:`TITLE_FONT`, wrapped onto two lines
when long), scalar bars and the coherence legend live in margins outside the
map.  All five plots are laid out by one helper, ``_figure``: a grid of map
cells, an optional scalar-bar column and an optional legend row.

Picture sizes are bounded (:data:`MAX_WINDOW_SIDE`, :data:`MAX_WINDOW_PIXELS`):
a larger request raises ``ValueError`` instead of aborting the process in VTK,
except at the default scale, where maps too large for a window (a 8192 x
8192 coherence map, Table 1's grid at 2600) are drawn at 1/k of their size,
each picture pixel the mean of a k x k block, with a :class:`PictureScaled`
warning: the traced data is never lost to the picture.

Importing this module changes no environment variable: headless set-up
(:func:`wtrace.output.gl.configure_headless`) runs when a plotter is made.

Colormaps ``viridis``, ``RdBu_r`` and ``coolwarm`` are embedded
(:mod:`wtrace.output.colormaps`); other names are resolved by pyvista (which then
needs matplotlib or colorcet).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

import pyvista as pv

from wtrace.output import gl
from wtrace.output.gl import PictureScaled
from wtrace.output.colormaps import colormap_rgb
from wtrace.geometry.orders import pixel_order
from wtrace.output.png import to_rgb_uint8

__all__ = [
    "BAR_PX",
    "COHERENT_RGB",
    "LEGEND_LINES",
    "LEGEND_PX",
    "MAX_WINDOW_PIXELS",
    "MAX_WINDOW_SIDE",
    "PictureScaled",
    "STEP_KINDS",
    "TITLE_FONT",
    "TITLE_PX",
    "coherence_grid",
    "coherence_plot",
    "coherence_rgb",
    "SHADOW_LEGEND",
    "OCC_LEGEND",
    "occ_rgb",
    "shadow_coherence_plot",
    "shadow_coherence_rgb",
    "SECONDARY_LEGEND",
    "secondary_coherence_plot",
    "secondary_coherence_rgb",
    "comparison_grid",
    "fit_camera",
    "image_data",
    "image_plot",
    "lookup_table",
    "order_plot",
    "read_png",
    "scalar_bar_args",
    "steps_array",
    "steps_heatmap",
    "title_lines",
    "add_label",
    "to_rgb_uint8",
    "GIF_WRITERS",
    "SPATIAL_RGB",
    "TEMPORAL_LEGEND",
    "TEMPORAL_RGB",
    "frame_coherence_frames",
    "frame_coherence_gif",
    "frame_coherence_plot",
    "temporal_chart",
]

COHERENT_RGB = (0, 0, 255)
"""Colour (RGB, 0-255) of a coherent pixel in coherence maps (pure blue); others are black."""
STEP_KINDS = ("primary", "shadow", "secondary", "total")
"""Heatmap kinds accepted by :func:`steps_array` and :func:`steps_heatmap`."""
LEGEND_LINES = ("same triangle as previous pixel", "different (a miss is triangle -1)")
"""The coherence legend, one line per colour (coherent, then not)."""

TITLE_PX = 32
"""Top margin in pixels of each map: room for two title lines."""
BAR_PX = 110
"""Width in pixels of the scalar-bar column."""
LEGEND_PX = 36
"""Height in pixels of the coherence legend row."""
TITLE_FONT = 12
"""Font size in pixels of every title (fixed; long titles wrap at " · " instead of shrinking)."""
_LEGEND_FONT = 10  # pixels
_AUTO_TARGET = 256  # maps smaller than this get an integer up-scale
_LEGEND_OUTLINE = (128, 128, 128)
MAX_WINDOW_SIDE = 16384
"""Largest window side in pixels (Mesa llvmpipe's maximum framebuffer size)."""
MAX_WINDOW_PIXELS = 1 << 26
"""Largest window area in pixels (256 MiB of RGBA)."""

PathLike = str | Path


# --------------------------------------------------------------------------- #
# Array helpers
# --------------------------------------------------------------------------- #
def coherence_rgb(same: np.ndarray) -> np.ndarray:
    """Coherence map colours: :data:`COHERENT_RGB` where True, black elsewhere.

    Parameters
    ----------
    same : ndarray of bool, shape (H, W)

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)
    """
    same = np.asarray(same, dtype=bool)
    if same.ndim != 2:
        raise ValueError(f"same must have shape (H, W), got {same.shape}")
    rgb = np.zeros(same.shape + (3,), dtype=np.uint8)
    rgb[same] = COHERENT_RGB
    return rgb


def image_data(values: np.ndarray, name: str = "values") -> pv.ImageData:
    """Wrap a map as flat ``ImageData`` with one cell per map pixel.

    This is the single place where maps become VTK data; every plot uses it.

    Parameters
    ----------
    values : ndarray, shape (H, W) or (H, W, C)
        Scalars or colours.  Row 0 is the *top* of the picture, so rows are
        flipped (VTK's y axis points up).
    name : str
        Cell-data array name.

    Returns
    -------
    pyvista.ImageData
        ``dimensions = (W + 1, H + 1, 1)``, spacing 1, origin 0; map pixel
        ``(x, y)`` covers world ``[x, x+1] x [H-1-y, H-y]``.
    """
    v = np.asarray(values)
    if v.ndim not in (2, 3):
        raise ValueError(f"values must have shape (H, W) or (H, W, C), got {v.shape}")
    h, w = v.shape[:2]
    grid = pv.ImageData(dimensions=(w + 1, h + 1, 1))
    flat = np.ascontiguousarray(v[::-1]).reshape((w * h,) + v.shape[2:])
    grid.cell_data[name] = flat
    return grid


def read_png(path: PathLike) -> np.ndarray:
    """Read a PNG as a top-row-first array.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ndarray of uint8, shape (H, W, C)
        ``C`` is 3 (RGB) or 4 (RGBA); row 0 is the top of the picture.
    """
    img = pv.read(str(path))
    w, h = img.dimensions[:2]
    arr = np.asarray(img.point_data.active_scalars)
    arr = arr.reshape(h, w, -1)[::-1]
    return np.ascontiguousarray(arr.astype(np.uint8))


def steps_array(result: Any, kind: str = "primary") -> np.ndarray:
    """Per-pixel step counts of a result.

    Parameters
    ----------
    result : CoherenceResult or RenderResult
    kind : {"primary", "shadow", "secondary", "total"}
        Through the result's own ``step_map(kind)``; a CoherenceResult has
        primary steps only (``total`` is the same).

    Returns
    -------
    ndarray of int64, shape (H, W)
    """
    if kind not in STEP_KINDS:
        raise ValueError(f"unknown steps kind {kind!r}; valid kinds: {', '.join(STEP_KINDS)}")
    if not callable(getattr(type(result), "step_map", None)):
        raise TypeError(f"result must be a CoherenceResult or RenderResult, got {type(result).__name__}")
    return np.asarray(result.step_map(kind), dtype=np.int64)


def lookup_table(cmap: str, clim: tuple[float, float], n_colors: int = 256) -> pv.LookupTable:
    """A pyvista lookup table for a colormap name.

    Parameters
    ----------
    cmap : str
        ``viridis``, ``RdBu_r``, ``coolwarm`` (embedded) or any name pyvista
        can resolve (needs matplotlib/colorcet).
    clim : (float, float)
        Scalar range mapped onto the table.
    n_colors : int
        Table size for non-embedded colormaps.

    Returns
    -------
    pyvista.LookupTable
    """
    rgb = colormap_rgb(cmap)
    if rgb is not None:
        rgba = np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], axis=1)
        lut = pv.LookupTable(values=rgba)
    else:
        lut = pv.LookupTable(cmap=cmap, n_values=n_colors)
    lut.scalar_range = (float(clim[0]), float(clim[1]))
    return lut


# --------------------------------------------------------------------------- #
# Argument checks
# --------------------------------------------------------------------------- #
def _require(result: Any, name: str, attrs: tuple[str, ...], what: str) -> None:
    """TypeError naming the argument unless ``result`` has one of ``attrs``.

    Looked up statically: a property is not run here (an uncounted kind's
    step map raises its own error only when that kind is drawn).
    """
    if result is None or not any(_has_static(result, a) for a in attrs):
        raise TypeError(f"{name} must be {what}, got {type(result).__name__}")


def _has_static(obj: Any, name: str) -> bool:
    from inspect import getattr_static

    try:
        getattr_static(obj, name)
    except AttributeError:
        return False
    return True


def _check_int(value: Any, name: str, lo: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < lo:
        raise ValueError(f"{name} must be >= {lo}, got {value}")
    return int(value)


def _fits(size: tuple[float, float]) -> bool:
    w, h = size
    return max(w, h) <= MAX_WINDOW_SIDE and w * h <= MAX_WINDOW_PIXELS


def _check_window(size: tuple[int, int], what: str) -> tuple[int, int]:
    """``size`` as ints, or ValueError when the picture would exceed the bounds."""
    w, h = size
    if not _fits((w, h)):
        raise ValueError(
            f"picture of {w} x {h} pixels ({what}) is too large: at most {MAX_WINDOW_SIDE} pixels a side "
            f"and {MAX_WINDOW_PIXELS:,} in all; use a smaller scale or window_size"
        )
    return int(w), int(h)


def _window_arg(window_size: Any) -> tuple[int, int] | None:
    if window_size is None:
        return None
    if isinstance(window_size, (str, bytes)) or not isinstance(window_size, Sequence) or len(window_size) != 2:
        raise TypeError(f"window_size must be a pair of ints (width, height), got {window_size!r}")
    return _check_int(window_size[0], "window_size[0]"), _check_int(window_size[1], "window_size[1]")


# --------------------------------------------------------------------------- #
# Titles
# --------------------------------------------------------------------------- #
def _text_property(font_px: int, color: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> Any:
    import vtk

    prop = vtk.vtkTextProperty()
    prop.SetFontFamilyToArial()
    prop.SetFontSize(int(font_px))
    prop.SetColor(*color)
    return prop


def _text_width(text: str, font_px: int) -> int:
    """Width in pixels of ``text`` in Arial of ``font_px`` pixels (VTK at 72 dpi)."""
    import vtk

    bbox = [0, 0, 0, 0]
    vtk.vtkTextRenderer().GetBoundingBox(_text_property(font_px), text, bbox, 72)
    return bbox[1] - bbox[0] + 1


def title_lines(text: str, width_px: float, font_px: int = TITLE_FONT) -> list[str]:
    """Split a title at its `` · `` separators into at most two lines that fit ``width_px``.

    The font size never changes; a title too long even for two lines is
    clipped by the window.

    Parameters
    ----------
    text : str
        The title; parts separated by `` · `` may go to different lines.
    width_px : float
        Width of the map the title sits over, in pixels.
    font_px : int
        Font size in pixels.

    Returns
    -------
    list of str
        No line for an empty title, one when it fits, else the two-line split whose longer line is shortest.
    """
    if not text:
        return []
    room = width_px - 6
    if _text_width(text, font_px) <= room:
        return [text]
    parts = text.split(" · ")
    best, best_w = [text], float("inf")
    for k in range(1, len(parts)):  # the split whose longer line is shortest
        lines = [" · ".join(parts[:k]), " · ".join(parts[k:])]
        widest = max(_text_width(s, font_px) for s in lines)
        if widest < best_w:
            best, best_w = lines, widest
    return best


def add_label(plotter: pv.Plotter, text: str, x: float, y: float, font_px: int, *,
              align: str = "left", valign: str = "bottom", color: tuple[float, float, float] = (1.0, 1.0, 1.0),
              name: str | None = None) -> Any:
    """A fixed-size text in the current viewport at pixel ``(x, y)`` (origin bottom-left).

    Unlike pyvista's edge/corner positions (``vtkCornerAnnotation``, whose
    font scales with the viewport), the font is exactly ``font_px`` pixels.

    Parameters
    ----------
    plotter : pyvista.Plotter
        The plotter; the text goes into its current subplot.
    text : str
        The text (a newline starts a second line).
    x, y : float
        Anchor position in viewport pixels, from the bottom-left corner.
    font_px : int
        Font size in pixels.
    align : {"left", "center", "right"}
        Horizontal justification about ``x``.
    valign : {"bottom", "center", "top"}
        Vertical justification about ``y``.
    color : (3,) float
        RGB in 0..1.
    name : str or None
        Actor name (a later label of the same name replaces it).

    Returns
    -------
    vtk.vtkTextActor
        The text actor added.
    """
    import vtk

    actor = vtk.vtkTextActor()
    actor.SetInput(text)
    prop = actor.GetTextProperty()
    prop.ShallowCopy(_text_property(font_px, color))
    {"left": prop.SetJustificationToLeft, "center": prop.SetJustificationToCentered,
     "right": prop.SetJustificationToRight}[align]()
    {"bottom": prop.SetVerticalJustificationToBottom, "center": prop.SetVerticalJustificationToCentered,
     "top": prop.SetVerticalJustificationToTop}[valign]()
    actor.SetPosition(float(x), float(y))
    plotter.add_actor(actor, name=name, reset_camera=False)
    return actor


def _add_title(plotter: pv.Plotter, title: str, width_px: float, height_px: float) -> None:
    lines = title_lines(title, width_px)
    if lines:
        add_label(plotter, "\n".join(lines), width_px / 2, height_px - 4, TITLE_FONT, align="center", valign="top")


def _resolve_title(title: str | bool | None, default: str) -> str:
    if title is None or title is True:
        return default
    if title is False:
        return ""
    return str(title)


def _coherence_title(result: Any) -> str:
    same = np.asarray(result.same, dtype=bool)
    pixels = int(same.size)
    count = int(getattr(result, "count", int(same.sum())))
    pct = 100.0 * count / pixels if pixels else 0.0
    return f"{getattr(result, 'scene', '?')} · {getattr(result, 'order', '?')} · {count}/{pixels} ({pct:.1f}%)"


def _label(result: Any) -> str:
    parts = [str(getattr(result, "scene", "?")), str(getattr(result, "order", "?"))]
    opt = getattr(result, "optimizations", None)
    if opt:
        parts.append(str(opt))
    return " · ".join(parts)


def _result_size(result: Any, array: np.ndarray) -> tuple[int, int]:
    h, w = array.shape[:2]
    rw: Any = getattr(result, "width", w)
    rh: Any = getattr(result, "height", h)
    if (int(rw), int(rh)) != (w, h):
        raise ValueError(f"result says {rw}x{rh} but its map is {w}x{h}")
    return w, h


# --------------------------------------------------------------------------- #
# The one layout helper
# --------------------------------------------------------------------------- #
@dataclass
class _Cell:
    """One map of a figure: a mesh in map world coordinates and its title."""

    mesh: Any
    scalars: str
    title: str = ""
    rgb: bool = False
    kwargs: dict = field(default_factory=dict)


@dataclass
class _Bar:
    """A scalar bar column: lookup table, colour limits and title."""

    lut: Any
    clim: tuple[float, float]
    title: str


def _auto_scale(w: int, h: int, target: int = _AUTO_TARGET) -> int:
    return max(1, target // max(w, h))


def _new_plotter(window_size: tuple[int, int], screenshot: PathLike | None, **kwargs: Any) -> pv.Plotter:
    gl.configure_headless()  # here, where a picture is made, not on import (VTK reads it at window creation)
    gl.probe_rendering()
    off_screen = screenshot is not None or bool(pv.OFF_SCREEN) or not gl.has_display()
    p = pv.Plotter(off_screen=off_screen, window_size=[int(window_size[0]), int(window_size[1])], border=False, **kwargs)
    p.disable_anti_aliasing()
    p.set_background("black", all_renderers=True)  # type: ignore[arg-type]  # pyvista's decorator hides the signature
    return p


def _figure(
    cells: list[list[_Cell]],
    w: int,
    h: int,
    *,
    scale: int | None,
    window_size: tuple[int, int] | None,
    screenshot: PathLike | None,
    bar: _Bar | None = None,
    legend: bool | Sequence[tuple[str, tuple[int, int, int]]] = False,
) -> pv.Plotter:
    """Draw a grid of ``w x h`` maps, with an optional scalar-bar column and legend row.

    Each cell is ``w * scale`` by ``h * scale + TITLE_PX`` pixels (no title
    margin when no cell has a title); the bar column is :data:`BAR_PX` wide
    and spans the rows; the legend row is :data:`LEGEND_PX` tall and spans
    the columns.  With ``window_size`` the cells share what the bar and
    legend leave, and each map is fitted (letterboxed) in its cell.  At the
    default ``scale`` a picture too large for a window takes the largest
    up-scale that fits, or the maps are drawn at 1/k of their size
    (:class:`PictureScaled` warning).
    """
    rows, cols = len(cells), len(cells[0])
    top = TITLE_PX if any(c.title for row in cells for c in row) else 0
    bar_w = BAR_PX if bar is not None else 0
    entries = None if isinstance(legend, bool) else list(legend)
    legend = bool(legend)
    legend_h = 0 if not legend else LEGEND_PX if entries is None else max(LEGEND_PX, 6 + 16 * len(entries))
    cell_w: float
    cell_h: float
    if window_size is None:
        cells, w, h, s = _fitted_scale(cells, w, h, scale, (cols, rows), top, (bar_w, legend_h))
        cell_w, cell_h = w * s, h * s + top
        size = _check_window((cols * cell_w + bar_w, rows * cell_h + legend_h), f"{cols} x {rows} maps of {w} x {h} at scale {s}")
    else:
        size = _check_window(window_size, "window_size")
        cell_w, cell_h = (size[0] - bar_w) / cols, (size[1] - legend_h) / rows
        if cell_w < 1 or cell_h <= top:
            raise ValueError(f"window_size {size} leaves no room for the maps")
    shape = (rows + bool(legend), cols + bool(bar))
    groups: list[tuple[Any, Any]] = []  # (rows, columns) index expressions of merged cells
    if bar is not None and rows > 1:
        groups.append((np.s_[:rows], cols))
    if legend and shape[1] > 1:
        groups.append((rows, np.s_[:]))
    extra: dict[str, Any] = {}
    if shape != (1, 1):
        extra = dict(shape=shape, row_weights=[cell_h] * rows + ([legend_h] if legend else []),
                     col_weights=[cell_w] * cols + ([bar_w] if bar else []))
        if groups:
            extra["groups"] = groups
    p = _new_plotter(size, screenshot, **extra)
    actor = None
    for i, row in enumerate(cells):
        for j, cell in enumerate(row):
            p.subplot(i, j)
            if cell.rgb:
                p.add_mesh(cell.mesh, scalars=cell.scalars, rgb=True, lighting=False, show_scalar_bar=False)
            else:
                actor = p.add_mesh(cell.mesh, scalars=cell.scalars, lighting=False, show_scalar_bar=False,
                                   cmap=bar.lut, clim=bar.clim, **cell.kwargs)  # type: ignore[union-attr]  # scalar maps come with a bar
            _add_title(p, cell.title, cell_w, cell_h)
            fit_camera(p.renderer, w, h, (cell_w, cell_h), (top, 0, 0, 0))
    if bar is not None and actor is not None:
        p.subplot(0, cols)
        p.add_scalar_bar(mapper=actor.mapper, **scalar_bar_args(bar_w, rows * cell_h, bar_w, top, bar.title))
    if legend:
        p.subplot(rows, 0)
        _draw_legend(p, size[0], legend_h, entries)
    return _finish(p, screenshot)


def _fitted_scale(cells: list[list[_Cell]], w: int, h: int, scale: int | None, grid: tuple[int, int], top: int,
                  margins: tuple[int, int]) -> tuple[list[list[_Cell]], int, int, int]:
    """The cells, map size and up-scale of a picture drawn at ``scale`` (None: the default, which never refuses).

    The default takes the largest up-scale that fits a window, or else draws the maps at 1/k of their size
    (:class:`PictureScaled` warning); an explicit ``scale`` is kept (and refused later if too large).
    """
    cols, rows = grid
    bar_w, legend_h = margins

    def picture(k: int, s: int) -> tuple[int, int]:  # the window of maps at 1/k of their size, at scale s
        return cols * -(-w // k) * s + bar_w, rows * (-(-h // k) * s + top) + legend_h

    s = _auto_scale(w, h) if scale is None else _check_int(scale, "scale")
    k = 1
    if scale is None:
        while s > 1 and not _fits(picture(1, s)):
            s -= 1
        while k < max(w, h) and not _fits(picture(k, 1)):
            k += 1
    if k > 1:
        cells = [[_shrunk(c, w, h, k) for c in row] for row in cells]
        maps = f"{cols} x {rows} maps of {w} x {h} pixels do" if rows * cols > 1 else f"a map of {w} x {h} pixels does"
        warnings.warn(PictureScaled(
            f"{maps} not fit in a picture (at most {MAX_WINDOW_SIDE} pixels a side and {MAX_WINDOW_PIXELS:,} "
            f"in all): drawn at 1/{k} of the size, each picture pixel the mean of {k} x {k} map pixels"),
            stacklevel=4)
        w, h = -(-w // k), -(-h // k)
    return cells, w, h, s


def _shrunk(cell: _Cell, w: int, h: int, k: int) -> _Cell:
    """``cell``'s ``w x h`` map at 1/k of its size: each k x k block (partial at the right and bottom) is its mean."""
    values = np.asarray(cell.mesh.cell_data[cell.scalars]).reshape(h, w, -1)[::-1]  # VTK's rows are bottom first
    small = _block_mean(values, k)
    small = np.round(small).astype(np.uint8) if cell.rgb else small
    return dataclasses.replace(cell, mesh=image_data(small if small.shape[2] > 1 else small[:, :, 0], cell.scalars))


def _block_mean(values: np.ndarray, k: int) -> np.ndarray:
    """The mean of each ``k x k`` block of an (H, W, C) array: (ceil(H/k), ceil(W/k), C) float64.

    Blocks at the right and bottom edges are partial (the mean of the pixels
    they hold).  Computed a block row at a time, so a 16384^2 map needs no
    second full-size array.
    """
    h, w, c = values.shape
    starts = np.arange(0, w, k)
    widths = np.diff(np.append(starts, w))
    out = np.empty((-(-h // k), len(starts), c), np.float64)
    for i in range(out.shape[0]):
        band = values[i * k:(i + 1) * k].sum(axis=0, dtype=np.float64)
        out[i] = np.add.reduceat(band, starts, axis=0) / (len(values[i * k:(i + 1) * k]) * widths)[:, None]
    return out


def _draw_legend(p: pv.Plotter, width: int, height: int,
                 entries: Sequence[tuple[str, tuple[int, int, int]]] | None = None) -> None:
    """A legend of (grey-outlined) colour squares, one line each; default the coherence legend (blue, black)."""
    if entries is None:
        entries = list(zip(LEGEND_LINES, (COHERENT_RGB, (0, 0, 0))))
    for k, (text, rgb) in enumerate(entries):
        cy = height - 10 - 16 * k  # line centres 16 px apart, from the top
        x0, x1, y0, y1 = 8.0, 18.0, cy - 5.0, cy + 5.0
        quad = pv.PolyData(np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float), faces=[4, 0, 1, 2, 3])
        p.add_mesh(quad, color=np.array(rgb) / 255.0, lighting=False)
        outline = pv.PolyData(np.array([[x0, y0, 0.1], [x1, y0, 0.1], [x1, y1, 0.1], [x0, y1, 0.1]], float),
                              lines=[5, 0, 1, 2, 3, 0])
        p.add_mesh(outline, color=np.array(_LEGEND_OUTLINE) / 255.0, lighting=False, line_width=1)
        add_label(p, text, 24, cy, _LEGEND_FONT, valign="center")
    fit_camera(p.renderer, width, height, (width, height))


def _finish(plotter: pv.Plotter, screenshot: PathLike | None) -> pv.Plotter:
    if screenshot is not None:
        from wtrace.output.png import write_png

        img = cast(np.ndarray, plotter.screenshot(None, return_img=True))
        write_png(Path(screenshot), np.ascontiguousarray(img[..., :3]))
    return plotter


# --------------------------------------------------------------------------- #
# Camera and scalar bar
# --------------------------------------------------------------------------- #
def fit_camera(
    renderer: Any,
    w: int,
    h: int,
    view_px: tuple[float, float],
    margins: tuple[float, float, float, float] = (0, 0, 0, 0),
) -> None:
    """Parallel camera looking down -z so the ``w x h`` world rectangle
    ``[0, w] x [0, h]`` exactly fills the viewport minus ``margins``
    (top, right, bottom, left; pixels), centred if aspect ratios differ.

    Parameters
    ----------
    renderer : pyvista.Renderer
        The viewport's renderer (``plotter.renderer``); its camera is set in place.
    w, h : int
        Size of the world rectangle (a map of ``w x h`` pixels has one world unit per pixel).
    view_px : (2,) float
        Viewport width and height in screen pixels.
    margins : (4,) float
        Top, right, bottom and left margins in screen pixels left free.
    """
    vw, vh = float(view_px[0]), float(view_px[1])
    top, right, bottom, left = (float(m) for m in margins)
    aw, ah = max(vw - left - right, 1.0), max(vh - top - bottom, 1.0)
    k = min(aw / w, ah / h)  # screen pixels per world unit
    cx = w / 2 - (left + aw / 2 - vw / 2) / k
    cy = h / 2 - (bottom + ah / 2 - vh / 2) / k
    dist = 10.0 * max(w, h, 1)
    renderer.camera_position = [(cx, cy, dist), (cx, cy, 0.0), (0.0, 1.0, 0.0)]
    cam = renderer.camera
    cam.parallel_projection = True
    cam.parallel_scale = vh / (2.0 * k)
    cam.clipping_range = (dist * 0.5, dist * 1.5)
    cam.is_set = True


def scalar_bar_args(view_w: float, view_h: float, margin_right: float, margin_top: float, title: str) -> dict:
    """Vertical scalar bar inside the right margin of a viewport (scalar-bar
    positions are relative to the renderer's viewport).

    Parameters
    ----------
    view_w, view_h : float
        Viewport width and height in pixels.
    margin_right, margin_top : float
        The right margin the bar sits in and the top margin it stays below, in pixels.
    title : str
        The bar's title.

    Returns
    -------
    dict
        Keyword arguments for pyvista's ``scalar_bar_args``.
    """
    return dict(
        title=title,
        vertical=True,
        position_x=(view_w - margin_right + 10) / view_w,
        position_y=10 / view_h,
        width=(margin_right - 20) / view_w,
        height=max(view_h - margin_top - 18, 10) / view_h,
        color="white",
        title_font_size=12,
        label_font_size=11,
        n_labels=5,
        fmt="%.0f",
    )


# --------------------------------------------------------------------------- #
# Public plots
# --------------------------------------------------------------------------- #
_COHERENCE = "a CoherenceResult (with a 'same' (H, W) bool map)"
_STEPS = "a CoherenceResult or RenderResult (with step counters)"


def _coherence_cell(result: Any, title: str) -> tuple[_Cell, int, int]:
    rgb = coherence_rgb(result.same)
    w, h = _result_size(result, rgb)
    return _Cell(image_data(rgb, "rgb"), "rgb", title, rgb=True), w, h


def coherence_plot(
    result: Any,
    *,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    legend: bool = True,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """Coherence map: pure blue (0, 0, 255) where coherent, black elsewhere.

    Parameters
    ----------
    result : CoherenceResult
        Needs ``same`` (H, W) bool; ``scene``, ``order``, ``count`` for the
        title.
    screenshot : str or Path, optional
        Render off-screen and write a PNG here.
    title : str or bool, optional
        Default ``"scene · order · count/pixels (pct%)"``; ``False`` or
        ``""`` for none (and no title margin).
    legend : bool
        A :data:`LEGEND_PX` row below the map: blue, same triangle as the
        previous pixel in the order; black, different (a miss is triangle -1).
    scale : int, optional
        Screen pixels per map pixel (integer, so the map stays pixel-exact).
        Default 1 for maps >= 256 pixels, else ``256 // max(W, H)``.
    window_size : (int, int), optional
        Overrides ``scale``; the map is fitted (letterboxed) inside.

    Returns
    -------
    pyvista.Plotter
        Window ``(W*scale, TITLE_PX + H*scale + LEGEND_PX)`` by default.

    Raises
    ------
    TypeError
        ``result`` has no ``same`` map, or ``scale``/``window_size`` are not ints.
    ValueError
        The picture would exceed :data:`MAX_WINDOW_SIDE` / :data:`MAX_WINDOW_PIXELS`.
    """
    _require(result, "result", ("same",), _COHERENCE)
    cell, w, h = _coherence_cell(result, _resolve_title(title, _coherence_title(result)))
    return _figure([[cell]], w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot,
                   legend=bool(legend))


def coherence_grid(
    results: Sequence[Sequence[Any]],
    *,
    titles: Sequence[Sequence[str]] | None = None,
    legend: bool = True,
    screenshot: PathLike | None = None,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """Coherence maps in rows and columns (Table 1's figure: one row per scene, scanline and Hilbert).

    Parameters
    ----------
    results : sequence of sequences of CoherenceResult
        ``results[i][j]`` is drawn in row ``i``, column ``j``; all maps of one size.
    titles : sequence of sequences of str, optional
        Same shape as ``results``; default each map's ``scene · order · count/pixels (pct%)``.
    legend, screenshot, scale, window_size
        As in :func:`coherence_plot`; one legend row for the whole grid.

    Returns
    -------
    pyvista.Plotter
    """
    grid = [list(row) for row in results]
    if not grid or not grid[0] or len({len(r) for r in grid}) != 1:
        raise ValueError("results must be a non-empty rectangle of results (rows of equal length)")
    if titles is not None and [len(r) for r in titles] != [len(r) for r in grid]:
        raise ValueError("titles must have the shape of results")
    cells: list[list[_Cell]] = []
    sizes = set()
    for i, row in enumerate(grid):
        cells.append([])
        for j, r in enumerate(row):
            _require(r, f"results[{i}][{j}]", ("same",), _COHERENCE)
            text = titles[i][j] if titles is not None else _coherence_title(r)
            cell, w, h = _coherence_cell(r, text)
            cells[-1].append(cell)
            sizes.add((w, h))
    if len(sizes) != 1:
        raise ValueError(f"results have different map sizes: {sorted(sizes)}")
    w, h = sizes.pop()
    return _figure(cells, w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot,
                   legend=bool(legend))


SHADOW_LEGEND: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("blocked by the same occluder as the previous shadow ray", COHERENT_RGB),
    ("unblocked, as the previous shadow ray", (255, 200, 0)),
    ("different (or first ray)", (0, 0, 0)),
    ("no shadow ray", (72, 72, 72)),
)
"""Shadow coherence map colours and legend: (text, RGB) per class, in drawing order."""
OCC_LEGEND: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("unblocked", (0, 0, 0)),
    ("blocked, answered by OCC", (0, 200, 0)),
    ("blocked, OCC missed: previous ray unblocked", (255, 140, 0)),
    ("blocked, OCC missed: occluder changed", (220, 0, 0)),
    ("no shadow ray", (72, 72, 72)),
)
"""OCC outcome map colours and legend, in the order of ``wtrace.study.shadow_coherence.OCC_CODES`` from 0 (-1 last)."""
_SHADOW = "a ShadowCoherenceResult (with 'same', 'sends', 'blocked' and 'occ' (H, W) maps)"


def shadow_coherence_rgb(same: np.ndarray, blocked: np.ndarray, sends: np.ndarray) -> np.ndarray:
    """The colours of :data:`SHADOW_LEGEND` for a shadow coherence map.

    Parameters
    ----------
    same : (H, W) bool
        The pixel's shadow ray has the previous shadow ray's answer (same occluder, or both unblocked).
    blocked : (H, W) bool
        The pixel's shadow ray is blocked.
    sends : (H, W) bool
        The pixel sends a shadow ray (False: grey, whatever the other maps say).

    Returns
    -------
    (H, W, 3) uint8
        One RGB colour per pixel.
    """
    same, blocked, sends = (np.asarray(a, dtype=bool) for a in (same, blocked, sends))
    if same.ndim != 2 or blocked.shape != same.shape or sends.shape != same.shape:
        raise ValueError(f"same, blocked and sends must be (H, W) maps of one shape, got {same.shape}, "
                         f"{blocked.shape}, {sends.shape}")
    rgb = np.zeros(same.shape + (3,), np.uint8)
    rgb[same & blocked] = SHADOW_LEGEND[0][1]
    rgb[same & ~blocked] = SHADOW_LEGEND[1][1]
    rgb[~sends] = SHADOW_LEGEND[3][1]
    return rgb


def occ_rgb(occ: np.ndarray) -> np.ndarray:
    """The colours of :data:`OCC_LEGEND` for a map of OCC outcomes.

    Parameters
    ----------
    occ : (H, W) int
        OCC codes 0..3 (``wtrace.study.shadow_coherence.OCC_CODES``), -1 where no shadow ray was sent.

    Returns
    -------
    (H, W, 3) uint8
        One RGB colour per pixel.
    """
    occ = np.asarray(occ)
    if occ.ndim != 2 or occ.size and (occ.min() < -1 or occ.max() > 3):
        raise ValueError(f"occ must be an (H, W) map of codes -1..3, got shape {occ.shape}")
    palette = np.array([rgb for _, rgb in OCC_LEGEND], np.uint8)  # code -1 indexes the last row
    return palette[occ.astype(np.int64)]


def _shadow_title(result: Any, what: str) -> str:
    rays = int(np.asarray(result.sends, bool).sum())
    head = f"{getattr(result, 'scene', '?')} · {getattr(result, 'order', '?')} · light {getattr(result, 'light', '?')}"
    if what == "occ":
        hits = int((np.asarray(result.occ) == 1).sum())
        blocked = int(np.asarray(result.blocked, bool).sum())
        return (f"{head} · {getattr(result, 'occ_cache', '?')}/{getattr(result, 'shadow_order', '?')} · "
                f"OCC {hits}/{blocked} blocked of {rays} rays")
    count = int(np.asarray(result.same, bool).sum())
    pct = 100.0 * count / rays if rays else 0.0
    return f"{head} · {count}/{rays} shadow rays ({pct:.1f}%)"


def shadow_coherence_plot(
    result: Any,
    what: str = "coherence",
    *,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    legend: bool = True,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """Shadow-ray coherence map (``what="coherence"``) or where OCC hits and misses (``what="occ"``).

    Parameters
    ----------
    result : ShadowCoherenceResult
    what : {"coherence", "occ", "both"}
        ``coherence``: :data:`SHADOW_LEGEND` colours (blue: blocked by the
        same occluder as the previous shadow ray; amber: unblocked as the
        previous one; black: different; grey: no shadow ray).  ``occ``:
        :data:`OCC_LEGEND` colours (green: answered by OCC; orange: missed
        after an unblocked ray; red: missed, the occluder changed; black:
        unblocked; grey: no shadow ray).  ``both``: the two side by side.
    screenshot, title, legend, scale, window_size
        As in :func:`coherence_plot`; the legend row lists the classes.

    Returns
    -------
    pyvista.Plotter
    """
    _require(result, "result", ("sends",), _SHADOW)
    if what not in ("coherence", "occ", "both"):
        raise ValueError(f"what must be 'coherence', 'occ' or 'both', got {what!r}")
    cells, entries = [], []
    if what in ("coherence", "both"):
        rgb = shadow_coherence_rgb(result.same, result.blocked, result.sends)
        w, h = _result_size(result, rgb)
        text = _resolve_title(title, _shadow_title(result, "coherence")) if what == "coherence" else _shadow_title(result, "coherence")
        cells.append(_Cell(image_data(rgb, "rgb"), "rgb", text, rgb=True))
        entries += list(SHADOW_LEGEND) if what == "coherence" else [(f"left: {t}", c) for t, c in SHADOW_LEGEND[:3]]
    if what in ("occ", "both"):
        rgb = occ_rgb(result.occ)
        w, h = _result_size(result, rgb)
        text = _resolve_title(title, _shadow_title(result, "occ")) if what == "occ" else _shadow_title(result, "occ")
        cells.append(_Cell(image_data(rgb, "rgb"), "rgb", text, rgb=True))
        entries += list(OCC_LEGEND) if what == "occ" else [(f"right: {t}", c) for t, c in OCC_LEGEND[:4]] + [OCC_LEGEND[4]]
    if what == "both" and title is False:
        for c in cells:
            c.title = ""
    return _figure([cells], w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot,
                   legend=entries if legend else False)


SECONDARY_LEGEND: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("every ray of the pixel hit the previous traced ray's triangle", COHERENT_RGB),
    ("some of them did", (150, 90, 255)),
    ("none did (or first ray)", (0, 0, 0)),
    ("no ray at this bounce", (72, 72, 72)),
)
"""Secondary coherence map colours and legend: (text, RGB) per class, in drawing order."""
_SECONDARY = "a SecondaryCoherenceResult (with 'pixel' and 'same' per-ray arrays)"


def secondary_coherence_rgb(rays: np.ndarray, coherent: np.ndarray) -> np.ndarray:
    """The colours of :data:`SECONDARY_LEGEND` for a map of the secondary rays per pixel.

    Parameters
    ----------
    rays : (H, W) int
        Rays of the batch that came from each pixel.
    coherent : (H, W) int
        Of those, the coherent ones (0..``rays``).

    Returns
    -------
    (H, W, 3) uint8
        One RGB colour per pixel.
    """
    rays, coherent = np.asarray(rays), np.asarray(coherent)
    if rays.ndim != 2 or coherent.shape != rays.shape:
        raise ValueError(f"rays and coherent must be (H, W) maps of one shape, got {rays.shape}, {coherent.shape}")
    if rays.size and (rays.min() < 0 or (coherent < 0).any() or (coherent > rays).any()):
        raise ValueError("coherent must lie in 0..rays at every pixel")
    rgb = np.zeros(rays.shape + (3,), np.uint8)
    rgb[(coherent == rays) & (rays > 0)] = SECONDARY_LEGEND[0][1]
    rgb[(coherent > 0) & (coherent < rays)] = SECONDARY_LEGEND[1][1]
    rgb[rays == 0] = SECONDARY_LEGEND[3][1]
    return rgb


def _secondary_title(result: Any) -> str:
    sort = getattr(result, "sort", None)
    kind = getattr(result, "kind", "all")
    rays = int(len(np.asarray(result.same)))
    count = int(np.asarray(result.same, bool).sum())
    pct = 100.0 * count / rays if rays else 0.0
    what = f"depth {getattr(result, 'depth', '?')}" + ("" if kind == "all" else f" {kind}")
    return (f"{getattr(result, 'scene', '?')} · {getattr(result, 'order', '?')} · {what} · "
            f"{'pixel order' if sort is None else f'sorted by {sort}'} · {count}/{rays} rays ({pct:.1f}%)")


def secondary_coherence_plot(
    result: Any,
    *,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    legend: bool = True,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """Secondary-ray coherence drawn back on the image: per pixel, how many of its rays at that bounce were coherent.

    Parameters
    ----------
    result : SecondaryCoherenceResult
        Needs ``pixel_counts()`` (or ``pixel``, ``same``, ``width`` and
        ``height``); ``scene``, ``order``, ``depth``, ``sort`` for the title.
    screenshot, title, legend, scale, window_size
        As in :func:`coherence_plot`; the legend row lists the
        :data:`SECONDARY_LEGEND` classes (blue: every ray of the pixel hit
        the triangle of the ray traced before it; violet: some did; black:
        none did; grey: the pixel spawned no ray at this bounce).

    Returns
    -------
    pyvista.Plotter
        Window ``(W*scale, TITLE_PX + H*scale + LEGEND_PX)`` by default.

    Raises
    ------
    TypeError
        ``result`` has no per-ray ``pixel`` and ``same``.
    """
    _require(result, "result", ("pixel",), _SECONDARY)
    if hasattr(result, "pixel_counts"):
        rays, coherent = result.pixel_counts()
    else:
        n = int(result.width) * int(result.height)
        pix = np.asarray(result.pixel, np.int64)
        rays = np.bincount(pix, minlength=n).reshape(int(result.height), int(result.width))
        coherent = np.bincount(pix, weights=np.asarray(result.same, np.float64),
                               minlength=n).astype(np.int64).reshape(rays.shape)
    rgb = secondary_coherence_rgb(rays, coherent)
    w, h = _result_size(result, rgb)
    cell = _Cell(image_data(rgb, "rgb"), "rgb", _resolve_title(title, _secondary_title(result)), rgb=True)
    return _figure([[cell]], w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot,
                   legend=list(SECONDARY_LEGEND) if legend else False)


def steps_heatmap(
    result: Any,
    kind: str = "primary",
    *,
    minus: Any | None = None,
    clim: tuple[float, float] | None = None,
    cmap: str | None = None,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """Per-pixel traversal steps as a heatmap with a "steps" scalar bar.

    Parameters
    ----------
    result : CoherenceResult or RenderResult
    kind : {"primary", "shadow", "secondary", "total"}
        See :func:`steps_array`.
    minus : result, optional
        If given, show ``result - minus`` on a diverging colormap with
        symmetric colour limits ``(-m, m)``, ``m = max |difference|``.
    clim : (float, float), optional
        Colour limits; default ``(0, max)`` (or symmetric for ``minus``).
        Pass the same limits to several heatmaps to compare them.
    cmap : str, optional
        Default ``"viridis"``, or ``"RdBu_r"`` with ``minus``.
    screenshot, title, scale, window_size
        As in :func:`coherence_plot`; the window gets a :data:`BAR_PX` column
        on the right for the scalar bar.

    Returns
    -------
    pyvista.Plotter
    """
    _require(result, "result", ("steps", "primary_steps"), _STEPS)
    values = steps_array(result, kind)
    default_title = f"{_label(result)} · {kind} steps"
    if minus is not None:
        _require(minus, "minus", ("steps", "primary_steps"), _STEPS)
        other = steps_array(minus, kind)
        if other.shape != values.shape:
            raise ValueError(f"minus has shape {other.shape}, result has {values.shape}")
        values = values - other
        default_title = f"{_label(result)} − {_label(minus)} · {kind} steps"
        m = float(np.abs(values).max()) if values.size else 0.0
        clim = clim or (-max(m, 1.0), max(m, 1.0))
        cmap = cmap or "RdBu_r"
    else:
        clim = clim or (0.0, max(float(values.max()) if values.size else 0.0, 1.0))
        cmap = cmap or "viridis"
    w, h = _result_size(result, values)
    cell = _Cell(image_data(values.astype(np.float64), "steps"), "steps", _resolve_title(title, default_title))
    return _figure([[cell]], w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot,
                   bar=_Bar(lookup_table(cmap, clim), clim, "steps"))


def image_plot(
    result: Any,
    *,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    gamma: float = 2.2,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """The rendered image, tone-mapped by :func:`to_rgb_uint8`.

    Parameters
    ----------
    result : RenderResult
        Needs ``image`` (H, W, 3) float32 linear.
    screenshot, title, scale, window_size
        As in :func:`coherence_plot` (default title ``scene · order ·
        optimizations``; no legend).
    gamma : float
        Display gamma.

    Returns
    -------
    pyvista.Plotter
    """
    _require(result, "result", ("image",), "a RenderResult (with an 'image' (H, W, 3) array)")
    rgb = to_rgb_uint8(result.image, gamma=gamma)
    w, h = _result_size(result, rgb)
    cell = _Cell(image_data(rgb, "rgb"), "rgb", _resolve_title(title, _label(result)), rgb=True)
    return _figure([[cell]], w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot)


def order_plot(
    kind: str,
    width: int,
    height: int,
    *,
    tile: int = 8,
    cmap: str = "viridis",
    line_width: float | None = None,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """A traversal order as a polyline through pixel centres.

    The line is coloured by position along the path (0 = first pixel); image
    row ``y = 0`` is at the top, as in the maps.

    Parameters
    ----------
    kind, width, height, tile
        Passed to :func:`wtrace.geometry.orders.pixel_order`.
    cmap : str
        Colormap for the path position.
    line_width : float, optional
        Default ``max(1, scale / 4)``.
    screenshot, title, window_size
        As in :func:`coherence_plot`.
    scale : int, optional
        Screen pixels per image pixel; default ``max(1, 512 // max(W, H))``.

    Returns
    -------
    pyvista.Plotter
    """
    order = pixel_order(kind, width, height, tile=tile)
    n = len(order)
    pts = np.zeros((n, 3), dtype=np.float64)
    pts[:, 0] = order[:, 0] + 0.5
    pts[:, 1] = height - order[:, 1] - 0.5
    if n > 1:
        poly = pv.PolyData(pts, lines=np.concatenate([[n], np.arange(n)]).astype(np.int64))
    else:
        poly = pv.PolyData(pts)  # a single vertex
    poly.point_data["position"] = np.arange(n, dtype=np.float64)
    default_scale = max(1, 512 // max(width, height))
    s = default_scale if scale is None else _check_int(scale, "scale")
    clim = (0.0, float(max(n - 1, 1)))
    cell = _Cell(poly, "position", _resolve_title(title, f"{kind} order · {width}×{height}"),
                 kwargs=dict(line_width=line_width if line_width is not None else max(1.0, s / 4), point_size=max(1.0, s / 2)))
    return _figure([[cell]], width, height, scale=s, window_size=_window_arg(window_size), screenshot=screenshot,
                   bar=_Bar(lookup_table(cmap, clim), clim, "step"))


def comparison_grid(
    results: Sequence[Any],
    *,
    kind: str = "coherence",
    titles: Sequence[str] | None = None,
    cmap: str = "viridis",
    clim: tuple[float, float] | None = None,
    screenshot: PathLike | None = None,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """Several results side by side in one Plotter.

    Parameters
    ----------
    results : sequence of results
        All of the same map size.
    kind : {"coherence", "primary", "shadow", "secondary", "total"}
        ``coherence`` draws coherence maps (with the legend row); the others
        step heatmaps with shared colour limits and one scalar bar (titled
        "steps") in an extra column on the right.
    titles : sequence of str, optional
        One per result; default derived from each result.
    cmap : str
        Heatmap colormap.
    clim : (float, float), optional
        Heatmap colour limits; default ``(0, max over all results)``.
    screenshot, scale, window_size
        As in :func:`coherence_plot`; ``window_size`` is the whole window.

    Returns
    -------
    pyvista.Plotter
        ``shape=(1, n)`` plus a legend row for coherence, ``(1, n + 1)``
        (last column: scalar bar) for heatmaps.
    """
    if results is None or isinstance(results, (str, bytes)) or not isinstance(results, Sequence):
        raise TypeError(f"results must be a sequence of results, got {type(results).__name__}")
    results = list(results)
    if not results:
        raise ValueError("results is empty")
    if kind != "coherence" and kind not in STEP_KINDS:
        raise ValueError(f"unknown kind {kind!r}; valid kinds: coherence, {', '.join(STEP_KINDS)}")
    if titles is not None and len(titles) != len(results):
        raise ValueError(f"{len(titles)} titles for {len(results)} results")
    if kind == "coherence":
        return coherence_grid([results], titles=[list(titles)] if titles is not None else None,
                              screenshot=screenshot, scale=scale, window_size=window_size)
    for i, r in enumerate(results):
        _require(r, f"results[{i}]", ("steps", "primary_steps"), _STEPS)
    maps = [steps_array(r, kind) for r in results]
    shapes = {m.shape[:2] for m in maps}
    if len(shapes) != 1:
        raise ValueError(f"results have different map sizes: {sorted(shapes)}")
    h, w = maps[0].shape[:2]
    clim = clim or (0.0, max(max(float(m.max()) for m in maps), 1.0))
    cells = [[
        _Cell(image_data(m.astype(np.float64), "steps"), "steps",
              titles[i] if titles is not None else f"{_label(r)} · {kind}")
        for i, (m, r) in enumerate(zip(maps, results))
    ]]  # fmt: skip
    return _figure(cells, w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot,
                   bar=_Bar(lookup_table(cmap, clim), clim, "steps"))


# --------------------------------------------------------------------------- #
# Temporal coherence along a camera path (wtrace.frame_coherence_map)
# --------------------------------------------------------------------------- #
_TEMPORAL = "a TemporalCoherenceResult (with a 'same' (F, H, W) bool stack)"
TEMPORAL_LEGEND: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("same triangle as this pixel in the previous frame", COHERENT_RGB),
    ("different (a miss is triangle -1)", (0, 0, 0)),
)
"""The legend of :func:`frame_coherence_plot`: (text, RGB) per colour."""
TEMPORAL_RGB: tuple[int, int, int] = COHERENT_RGB
"""Line colour of temporal coherence in :func:`temporal_chart`."""
SPATIAL_RGB: tuple[int, int, int] = (230, 140, 0)
"""Line colour of spatial coherence in :func:`temporal_chart`."""
GIF_WRITERS: tuple[str, ...] = ("imageio", "PIL")
"""Packages :func:`frame_coherence_gif` writes with, in order of preference (the first importable one)."""


def _temporal_frames(result: Any) -> np.ndarray:
    _require(result, "result", ("same",), _TEMPORAL)
    same = np.asarray(result.same)
    if same.ndim != 3 or same.dtype != bool:
        raise TypeError(f"result must be {_TEMPORAL}, its 'same' is {same.dtype} of shape {same.shape}")
    return same


def _frame_index(frame: Any, frames: int) -> int:
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
        raise TypeError(f"frame must be an int, got {type(frame).__name__}")
    if not -frames <= frame < frames:
        raise ValueError(f"frame must be in 0..{frames - 1} (or negative from the end), got {frame}")
    return int(frame) % frames


def frame_coherence_plot(
    result: Any,
    frame: int = -1,
    *,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    legend: bool = True,
    scale: int | None = None,
    window_size: tuple[int, int] | None = None,
) -> pv.Plotter:
    """The temporal coherence map of one frame: blue where the pixel hit the triangle it hit in the frame before.

    Parameters
    ----------
    result : TemporalCoherenceResult
    frame : int
        Which frame (default the last; negative counts from the end). Frame 0
        has no frame before it: its map is all black.
    screenshot, title, legend, scale, window_size
        As in :func:`coherence_plot` (the default title is
        ``scene · frame f/F · count/pixels (pct%) · spatial (order) pct%``).

    Returns
    -------
    pyvista.Plotter
    """
    same = _temporal_frames(result)
    f = _frame_index(frame, len(same))
    rgb = coherence_rgb(same[f])
    w, h = _result_size(result, rgb)
    count = int(same[f].sum())
    pct = 100.0 * count / same[f].size if same[f].size else 0.0
    default = f"{getattr(result, 'scene', '?')} · frame {f}/{len(same)} · {count}/{same[f].size} ({pct:.1f}%)"
    spatial = getattr(result, "spatial", None)
    if spatial is not None:
        default += f" · spatial ({getattr(result, 'order', '?')}) {100.0 * float(spatial[f]):.1f}%"
    cell = _Cell(image_data(rgb, "rgb"), "rgb", _resolve_title(title, default), rgb=True)
    return _figure([[cell]], w, h, scale=scale, window_size=_window_arg(window_size), screenshot=screenshot,
                   legend=TEMPORAL_LEGEND if legend else False)


def temporal_chart(
    result: Any,
    *,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
    window_size: tuple[int, int] = (640, 360),
) -> pv.Plotter:
    """Temporal against spatial coherence over a camera path: one line each, fraction against frame.

    The temporal line starts at frame 1 (frame 0 has no frame before it);
    the spatial line (the frame's own coherence in the result's order) covers
    every frame.  Blue (:data:`TEMPORAL_RGB`) temporal, orange
    (:data:`SPATIAL_RGB`) spatial, on white.

    Parameters
    ----------
    result : TemporalCoherenceResult
        Needs ``same`` (F, H, W) and ``spatial`` (F,).
    screenshot, title
        As in :func:`coherence_plot`.
    window_size : (int, int)
        The picture's size in pixels.

    Returns
    -------
    pyvista.Plotter
    """
    same = _temporal_frames(result)
    _require(result, "result", ("spatial",), _TEMPORAL)
    size = _check_window(window_size, "window_size")
    frames = len(same)
    temporal = same.reshape(frames, -1).mean(axis=1) if same[0].size else np.zeros(frames)
    spatial = np.asarray(result.spatial, np.float64)
    p = _new_plotter(size, screenshot)
    p.set_background("white")  # type: ignore[arg-type]  # pyvista's decorator hides the signature
    chart = pv.Chart2D()
    x = np.arange(frames, dtype=np.float64)
    if frames > 1:
        chart.line(x[1:], temporal[1:], color=TEMPORAL_RGB, width=2.0, label="temporal (previous frame)")
    else:
        chart.scatter(x, temporal, color=TEMPORAL_RGB, size=6, label="temporal (previous frame)")
    chart.line(x, spatial, color=SPATIAL_RGB, width=2.0, label=f"spatial ({getattr(result, 'order', '?')} order)")
    chart.x_axis.label = "frame"
    chart.y_axis.label = "coherent pixels (fraction)"
    chart.x_range = [0.0, float(max(frames - 1, 1))]
    chart.y_range = [0.0, 1.0]
    chart.title = _resolve_title(title, f"{getattr(result, 'scene', '?')} · {frames} frames · "
                                        f"{getattr(result, 'width', '?')}x{getattr(result, 'height', '?')}")
    chart.background_color = "white"
    p.add_chart(chart)
    return _finish(p, screenshot)


def frame_coherence_frames(result: Any, scale: int | None = None) -> np.ndarray:
    """Each frame's temporal map (:func:`coherence_rgb`) as pixels, each map pixel a ``scale x scale`` square.

    Parameters
    ----------
    result : TemporalCoherenceResult
    scale : int, optional
        Default as in :func:`coherence_plot` (1 for maps of 256 pixels or more).

    Returns
    -------
    ndarray of uint8, shape (F, H * scale, W * scale, 3)
    """
    same = _temporal_frames(result)
    h, w = same.shape[1:]
    s = _auto_scale(w, h) if scale is None else _check_int(scale, "scale")
    _check_window((w * s, h * s), f"frames of {w} x {h} at scale {s}")
    rgb = np.zeros(same.shape + (3,), np.uint8)
    rgb[same] = COHERENT_RGB
    return np.repeat(np.repeat(rgb, s, axis=1), s, axis=2)


def frame_coherence_gif(result: Any, path: PathLike, *, fps: float = 10.0, scale: int | None = None) -> Path:
    """Write the temporal maps along the path as an animated GIF (one frame per path frame, looping); returns the path.

    Written atomically (:mod:`wtrace.output.files`) by imageio where it is
    installed, else by Pillow (:data:`GIF_WRITERS`); Pillow stores
    consecutive equal maps as one GIF frame lasting as long as both.

    Parameters
    ----------
    result : TemporalCoherenceResult
    path : str or Path
        Destination, ending in ``.gif``.
    fps : float
        Frames per second, > 0 (GIF stores whole hundredths of a second).
    scale : int, optional
        As :func:`frame_coherence_frames`.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ImportError
        Neither imageio nor Pillow is installed (the message says what to install).
    """
    from .files import atomic_write, check_out_file

    frames = frame_coherence_frames(result, scale)
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not 0 < fps <= 100:
        raise ValueError(f"fps must be a number in (0, 100], got {fps!r}")
    out = check_out_file(path, (".gif",))
    writer = _gif_writer()
    ms = max(10, int(round(1000.0 / float(fps) / 10.0)) * 10)
    with atomic_write(out) as fh:
        writer(fh, frames, ms)
    return out


def _gif_writer() -> Any:
    """The first importable writer of :data:`GIF_WRITERS`: ``write(file, frames, ms_per_frame)``."""
    import importlib

    for name in GIF_WRITERS:
        try:
            module = importlib.import_module("imageio.v3" if name == "imageio" else "PIL.Image")
        except ImportError:
            continue
        if name == "imageio":
            return lambda fh, frames, ms: fh.write(module.imwrite("<bytes>", frames, extension=".gif", duration=ms, loop=0))
        return lambda fh, frames, ms: _pillow_gif(module, fh, frames, ms)
    raise ImportError("writing an animated GIF needs imageio or Pillow; install one: pip install imageio")


def _pillow_gif(image: Any, fh: Any, frames: np.ndarray, ms: int) -> None:
    first, *rest = [image.fromarray(f, "RGB") for f in frames]
    first.save(fh, format="GIF", save_all=True, append_images=rest, duration=ms, loop=0, optimize=False)
