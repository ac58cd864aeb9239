"""pyvista visualisation of coherence maps, step heatmaps, images and orders.

Every public plotting function builds and returns a :class:`pyvista.Plotter`
and never calls ``show()``.  With ``screenshot=path`` the plotter renders
off-screen and writes a PNG there.

Maps are drawn pixel-exact: an ``(H, W)`` map becomes a flat
``pyvista.ImageData`` of ``W x H`` cells (one cell per map pixel, map row 0 at
the top of the picture), coloured with cell data and no lighting, viewed with a
parallel-projection camera looking down ``-z`` and fitted so one map pixel is
exactly ``scale x scale`` screen pixels (``scale = 1`` for maps of 256 pixels
or more).  Titles and scalar bars live in margins outside the map.

Colormaps ``viridis``, ``RdBu_r`` and ``coolwarm`` are embedded (256 entries,
identical to matplotlib's), so no matplotlib import is needed for them; other
names are resolved by pyvista (which then needs matplotlib or colorcet).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wtrace import gl

gl.configure_headless()

import pyvista as pv  # noqa: E402  (must follow configure_headless)

from wtrace.orders import pixel_order  # noqa: E402
from wtrace.png import to_rgb_uint8  # noqa: E402

__all__ = [
    "COHERENT_RGB",
    "STEP_KINDS",
    "coherence_plot",
    "coherence_rgb",
    "fit_camera",
    "comparison_grid",
    "image_data",
    "image_plot",
    "lookup_table",
    "order_plot",
    "read_png",
    "scalar_bar_args",
    "steps_array",
    "steps_heatmap",
    "to_rgb_uint8",
]

#: Colour of a coherent pixel in coherence maps (pure blue); others are black.
COHERENT_RGB = (0, 0, 255)
#: Heatmap kinds accepted by :func:`steps_array`.
STEP_KINDS = ("primary", "shadow", "secondary", "total")

TITLE_PX = 28  # top margin reserved for a title
BAR_PX = 110  # right margin reserved for a vertical scalar bar
_TITLE_FONT = 9  # largest title font size; shrunk to fit narrow windows
_AUTO_TARGET = 256  # maps smaller than this get an integer up-scale

PathLike = str | Path


# 256-entry colormaps, sampled from matplotlib 3.x (8-bit RGB hex).
_EMBEDDED_CMAPS_HEX: dict[str, str] = {
    "viridis": (
        "44015444025645045745055946075a46085c460a5d460b5e470d60470e61471063471164"
        "47136548146748166848176948186a481a6c481b6d481c6e481d6f481f70482071482173"
        "482374482475482576482677482878482979472a7a472c7a472d7b472e7c472f7d46307e"
        "46327e46337f463480453581453781453882443983443a83443b84433d84433e85423f85"
        "4240864241864142874144874045884046883f47883f48893e49893e4a893e4c8a3d4d8a"
        "3d4e8a3c4f8a3c508b3b518b3b528b3a538b3a548c39558c39568c38588c38598c375a8c"
        "375b8d365c8d365d8d355e8d355f8d34608d34618d33628d33638d32648e32658e31668e"
        "31678e31688e30698e306a8e2f6b8e2f6c8e2e6d8e2e6e8e2e6f8e2d708e2d718e2c718e"
        "2c728e2c738e2b748e2b758e2a768e2a778e2a788e29798e297a8e297b8e287c8e287d8e"
        "277e8e277f8e27808e26818e26828e26828e25838e25848e25858e24868e24878e23888e"
        "23898e238a8d228b8d228c8d228d8d218e8d218f8d21908d21918c20928c20928c20938c"
        "1f948c1f958b1f968b1f978b1f988b1f998a1f9a8a1e9b8a1e9c891e9d891f9e891f9f88"
        "1fa0881fa1881fa1871fa28720a38620a48621a58521a68522a78522a88423a98324aa83"
        "25ab8225ac8226ad8127ad8128ae8029af7f2ab07f2cb17e2db27d2eb37c2fb47c31b57b"
        "32b67a34b67935b77937b87838b9773aba763bbb753dbc743fbc7340bd7242be7144bf70"
        "46c06f48c16e4ac16d4cc26c4ec36b50c46a52c56954c56856c66758c7655ac8645cc863"
        "5ec96260ca6063cb5f65cb5e67cc5c69cd5b6ccd5a6ece5870cf5773d05675d05477d153"
        "7ad1517cd2507fd34e81d34d84d44b86d54989d5488bd6468ed64590d74393d74195d840"
        "98d83e9bd93c9dd93ba0da39a2da37a5db36a8db34aadc32addc30b0dd2fb2dd2db5de2b"
        "b8de29bade28bddf26c0df25c2df23c5e021c8e020cae11fcde11dd0e11cd2e21bd5e21a"
        "d8e219dae319dde318dfe318e2e418e5e419e7e419eae51aece51befe51cf1e51df4e61e"
        "f6e620f8e621fbe723fde725"
    ),
    "RdBu_r": (
        "05306106326407346708366a09386d0a3b700c3d730d3f760e41790f437b10457e114781"
        "124984134c87144e8a15508d1752901854931956961a58991b5a9c1c5c9f1d5fa21e61a5"
        "1f63a82065ab2267ac2369ad246aae266caf276eb02870b12a71b22b73b32c75b42e77b5"
        "2f79b5307ab6327cb7337eb83480b93681ba3783bb3885bc3a87bd3b88be3c8abe3e8cbf"
        "3f8ec0408fc14291c24393c34695c44997c54c99c64f9bc7529dc8569fc959a1ca5ca3cb"
        "5fa5cd62a7ce65a9cf68abd06bacd16eaed271b0d375b2d478b4d57bb6d67eb8d781bad8"
        "84bcd987beda8ac0db8dc2dc90c4dd93c6de96c7df98c8e09bc9e09dcbe1a0cce2a2cde3"
        "a5cee3a7d0e4a9d1e5acd2e5aed3e6b1d5e7b3d6e8b6d7e8b8d8e9bbdaeabddbeac0dceb"
        "c2ddecc5dfecc7e0edcae1eecce2efcfe4efd1e5f0d2e6f0d4e6f1d5e7f1d7e8f1d8e9f1"
        "dae9f2dbeaf2ddebf2deebf2e0ecf3e1edf3e3edf3e4eef4e6eff4e7f0f4e9f0f4eaf1f5"
        "ecf2f5edf2f5eff3f5f0f4f6f2f5f6f3f5f6f5f6f7f6f7f7f7f6f6f7f5f4f8f4f2f8f3f0"
        "f8f2eff8f1edf9f0ebf9efe9f9eee7f9ede5f9ebe3faeae1fae9dffae8defae7dcfbe6da"
        "fbe5d8fbe4d6fbe3d4fce2d2fce0d0fcdfcffcdecdfdddcbfddcc9fddbc7fdd9c4fcd7c2"
        "fcd5bffcd3bcfbd0b9fbceb7fbccb4facab1fac8aff9c6acf9c4a9f9c2a7f8bfa4f8bda1"
        "f8bb9ef7b99cf7b799f7b596f6b394f6b191f6af8ef5ac8bf5aa89f5a886f4a683f3a481"
        "f2a17ff19e7df09c7bef9979ee9677ec9374eb9172ea8e70e98b6ee8896ce6866ae58368"
        "e48066e37e64e27b62e17860df765ede735cdd7059dc6e57db6b55da6853d86551d7634f"
        "d6604dd55d4cd35a4ad25849d05548cf5246ce4f45cc4c44cb4942c94741c84440c6413e"
        "c53e3dc43b3cc2383ac13639bf3338be3036bd2d35bb2a34ba2832b82531b72230b61f2e"
        "b41c2db3192cb1182bae172aab162aa81529a51429a213289f12289c1127991027960f27"
        "930e26900d268d0c258a0b25870a248409248108237f08237c0722790622760521730421"
        "7003206d02206a011f67001f"
    ),
    "coolwarm": (
        "3b4cc03c4ec23d50c33e51c53f53c64055c84257c94358cb445acc455cce465ecf485fd1"
        "4961d24a63d34b64d54c66d64e68d84f69d9506bda516ddb536edd5470de5572df5673e0"
        "5875e15977e35a78e45b7ae55d7ce65e7de75f7fe86180e96282ea6384eb6485ec6687ed"
        "6788ee688aef6a8bef6b8df06c8ff16e90f26f92f37093f37295f47396f57597f67699f6"
        "779af7799cf87a9df87b9ff97da0f97ea1fa80a3fa81a4fb82a6fb84a7fc85a8fc86a9fc"
        "88abfd89acfd8badfd8caffe8db0fe8fb1fe90b2fe92b4fe93b5fe94b6ff96b7ff97b8ff"
        "98b9ff9abbff9bbcff9dbdff9ebeff9fbfffa1c0ffa2c1ffa3c2fea5c3fea6c4fea7c5fe"
        "a9c6fdaac7fdabc8fdadc9fdaec9fcafcafcb1cbfcb2ccfbb3cdfbb5cdfab6cefab7cff9"
        "b9d0f9bad0f8bbd1f8bcd2f7bed2f6bfd3f6c0d4f5c1d4f4c3d5f4c4d5f3c5d6f2c6d6f1"
        "c7d7f0c9d7f0cad8efcbd8eeccd9edcdd9eccedaebcfdaead1dae9d2dbe8d3dbe7d4dbe6"
        "d5dbe5d6dce4d7dce3d8dce2d9dce1dadce0dbdcdedcdddddddcdcdedcdbdfdbd9e0dbd8"
        "e1dad6e2dad5e3d9d3e4d9d2e5d8d1e6d7cfe7d7cee8d6cce9d5cbead5c9ead4c8ebd3c6"
        "ecd3c5edd2c3edd1c2eed0c0efcfbfefcebdf0cdbbf1cdbaf1ccb8f2cbb7f2cab5f2c9b4"
        "f3c8b2f3c7b1f4c6aff4c5adf5c4acf5c2aaf5c1a9f5c0a7f6bfa6f6bea4f6bda2f7bca1"
        "f7ba9ff7b99ef7b89cf7b79bf7b599f7b497f7b396f7b194f7b093f7af91f7ad90f7ac8e"
        "f7aa8cf7a98bf7a889f7a688f6a586f6a385f6a283f5a081f59f80f59d7ef59c7df49a7b"
        "f4987af39778f39577f39475f29274f29072f18f71f18d6ff08b6ef08a6cef886bee8669"
        "ee8468ed8366ec8165ec7f63eb7d62ea7b60e97a5fe9785de8765ce7745be67259e57058"
        "e46e56e36c55e36b54e26952e16751e0654fdf634ede614ddd5f4bdc5d4ada5a49d95847"
        "d85646d75445d65244d55042d44e41d24b40d1493fd0473dcf453ccd423bcc403acb3e38"
        "ca3b37c83836c73635c53334c43032c32e31c12b30c0282fbe242ebd1f2dbb1b2cba162b"
        "b8122ab70d28b50927b40426"
    ),
}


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
    result : CoherenceResult or RenderResult (duck-typed)
    kind : {"primary", "shadow", "secondary", "total"}
        ``primary`` uses ``primary_steps`` or, for a CoherenceResult,
        ``steps``.  ``total`` uses ``total_steps`` if present, else the sum of
        the available primary/shadow/secondary step maps.

    Returns
    -------
    ndarray of int64, shape (H, W)
    """
    if kind not in STEP_KINDS:
        raise ValueError(f"unknown steps kind {kind!r}; valid kinds: {', '.join(STEP_KINDS)}")

    def primary() -> np.ndarray:
        a = getattr(result, "primary_steps", None)
        if a is None:
            a = getattr(result, "steps", None)
        if a is None:
            raise ValueError("result has neither 'primary_steps' nor 'steps'")
        return np.asarray(a, dtype=np.int64)

    if kind == "primary":
        return primary()
    if kind in ("shadow", "secondary"):
        a = getattr(result, f"{kind}_steps", None)
        if a is None:
            raise ValueError(f"result has no '{kind}_steps' (is it a CoherenceResult?)")
        return np.asarray(a, dtype=np.int64)
    total = getattr(result, "total_steps", None)
    if total is not None:
        return np.asarray(total, dtype=np.int64)
    total = primary().copy()
    for k in ("shadow", "secondary"):
        a = getattr(result, f"{k}_steps", None)
        if a is not None:
            total += np.asarray(a, dtype=np.int64)
    return total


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
    hexstr = _EMBEDDED_CMAPS_HEX.get(cmap)
    if hexstr is not None:
        rgb = np.frombuffer(bytes.fromhex(hexstr), dtype=np.uint8).reshape(-1, 3)
        rgba = np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], axis=1)
        lut = pv.LookupTable(values=rgba)
    else:
        lut = pv.LookupTable(cmap=cmap, n_values=n_colors)
    lut.scalar_range = (float(clim[0]), float(clim[1]))
    return lut


# --------------------------------------------------------------------------- #
# Plotter / camera helpers
# --------------------------------------------------------------------------- #
def _auto_scale(w: int, h: int, target: int = _AUTO_TARGET) -> int:
    return max(1, target // max(w, h))


def _new_plotter(
    window_size: tuple[int, int],
    screenshot: PathLike | None,
    **kwargs: Any,
) -> pv.Plotter:
    gl.probe_rendering()
    off_screen = screenshot is not None or bool(pv.OFF_SCREEN) or not gl.has_display()
    p = pv.Plotter(
        off_screen=off_screen,
        window_size=[int(window_size[0]), int(window_size[1])],
        border=False,
        **kwargs,
    )
    p.disable_anti_aliasing()
    p.set_background("black", all_renderers=True)
    return p


def fit_camera(
    renderer: Any,
    w: int,
    h: int,
    view_px: tuple[float, float],
    margins: tuple[float, float, float, float] = (0, 0, 0, 0),
) -> None:
    """Parallel camera looking down -z so the ``w x h`` world rectangle
    ``[0, w] x [0, h]`` exactly fills the viewport minus ``margins``
    (top, right, bottom, left; pixels), centred if aspect ratios differ."""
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


def _add_title(plotter: pv.Plotter, title: str | None, width_px: float) -> None:
    if title:
        # ~1.15 px per character per font-size unit for VTK's default Arial.
        size = int(min(_TITLE_FONT, max(5, width_px / (1.15 * len(title)))))
        plotter.add_text(title, position="upper_edge", font_size=size, color="white")


def _finish(plotter: pv.Plotter, screenshot: PathLike | None) -> pv.Plotter:
    if screenshot is not None:
        path = Path(screenshot)
        path.parent.mkdir(parents=True, exist_ok=True)
        plotter.screenshot(str(path))
    return plotter


def _map_layout(
    w: int,
    h: int,
    *,
    title: bool,
    bar: bool,
    scale: int | None,
    window_size: tuple[int, int] | None,
) -> tuple[tuple[int, int], tuple[int, int, int, int]]:
    """Window size and (top, right, bottom, left) margins for one map."""
    margins = (TITLE_PX if title else 0, BAR_PX if bar else 0, 0, 0)
    if window_size is None:
        s = _auto_scale(w, h) if scale is None else int(scale)
        if s < 1:
            raise ValueError(f"scale must be >= 1, got {scale}")
        window_size = (w * s + margins[1] + margins[3], h * s + margins[0] + margins[2])
    return (int(window_size[0]), int(window_size[1])), margins


def scalar_bar_args(view_w: float, view_h: float, margin_right: float, margin_top: float, title: str) -> dict:
    """Vertical scalar bar inside the right margin of a viewport (scalar-bar
    positions are relative to the renderer's viewport)."""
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


def _result_size(result: Any, array: np.ndarray) -> tuple[int, int]:
    h, w = array.shape[:2]
    rw, rh = getattr(result, "width", w), getattr(result, "height", h)
    if (int(rw), int(rh)) != (w, h):
        raise ValueError(f"result says {rw}x{rh} but its map is {w}x{h}")
    return w, h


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


def _resolve_title(title: str | bool | None, default: str) -> str:
    if title is None or title is True:
        return default
    if title is False:
        return ""
    return str(title)


# --------------------------------------------------------------------------- #
# Public plots
# --------------------------------------------------------------------------- #
def _rgb_plot(rgb, w: int, h: int, text: str, scale, window_size, screenshot) -> pv.Plotter:
    """A pixel-exact RGB picture with an optional title strip (coherence maps, renders)."""
    size, margins = _map_layout(w, h, title=bool(text), bar=False, scale=scale, window_size=window_size)
    p = _new_plotter(size, screenshot)
    p.add_mesh(image_data(rgb, "rgb"), scalars="rgb", rgb=True, lighting=False, show_scalar_bar=False)
    _add_title(p, text, size[0])
    fit_camera(p.renderer, w, h, size, margins)
    return _finish(p, screenshot)


def coherence_plot(
    result: Any,
    *,
    screenshot: PathLike | None = None,
    title: str | bool | None = None,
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
    scale : int, optional
        Screen pixels per map pixel (integer, so the map stays pixel-exact).
        Default 1 for maps >= 256 pixels, else ``256 // max(W, H)``.
    window_size : (int, int), optional
        Overrides ``scale``; the map is fitted (letterboxed) inside.

    Returns
    -------
    pyvista.Plotter
        Window ``(W*scale, H*scale + 28)`` by default; the map occupies the
        bottom ``H*scale`` rows, the title the top 28.
    """
    rgb = coherence_rgb(result.same)
    w, h = _result_size(result, rgb)
    text = _resolve_title(title, _coherence_title(result))
    return _rgb_plot(rgb, w, h, text, scale, window_size, screenshot)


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
    cmap : str, optional
        Default ``"viridis"``, or ``"RdBu_r"`` with ``minus``.
    screenshot, title, scale, window_size
        As in :func:`coherence_plot`; the window gets an extra 110-pixel
        right margin for the scalar bar.

    Returns
    -------
    pyvista.Plotter
    """
    values = steps_array(result, kind)
    default_title = f"{_label(result)} · {kind} steps"
    if minus is not None:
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
    text = _resolve_title(title, default_title)
    size, margins = _map_layout(w, h, title=bool(text), bar=True, scale=scale, window_size=window_size)
    p = _new_plotter(size, screenshot)
    p.add_mesh(
        image_data(values.astype(np.float64), "steps"),
        scalars="steps",
        cmap=lookup_table(cmap, clim),
        clim=clim,
        lighting=False,
        scalar_bar_args=scalar_bar_args(size[0], size[1], margins[1], margins[0], "steps"),
    )
    _add_title(p, text, size[0])
    fit_camera(p.renderer, w, h, size, margins)
    return _finish(p, screenshot)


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
        optimizations``).
    gamma : float
        Display gamma.

    Returns
    -------
    pyvista.Plotter
    """
    rgb = to_rgb_uint8(result.image, gamma=gamma)
    w, h = _result_size(result, rgb)
    text = _resolve_title(title, _label(result))
    return _rgb_plot(rgb, w, h, text, scale, window_size, screenshot)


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
        Passed to :func:`wtrace.orders.pixel_order`.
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
    s = max(1, 512 // max(width, height)) if scale is None else int(scale)
    text = _resolve_title(title, f"{kind} order · {width}×{height}")
    size, margins = _map_layout(width, height, title=bool(text), bar=True, scale=s, window_size=window_size)
    clim = (0.0, float(max(n - 1, 1)))
    p = _new_plotter(size, screenshot)
    p.add_mesh(
        poly,
        scalars="position",
        cmap=lookup_table(cmap, clim),
        clim=clim,
        lighting=False,
        line_width=line_width if line_width is not None else max(1.0, s / 4),
        point_size=max(1.0, s / 2),
        scalar_bar_args=scalar_bar_args(size[0], size[1], margins[1], margins[0], "step"),
    )
    _add_title(p, text, size[0])
    fit_camera(p.renderer, width, height, size, margins)
    return _finish(p, screenshot)


def comparison_grid(
    results: Sequence[Any],
    *,
    kind: str = "coherence",
    titles: Sequence[str] | None = None,
    cmap: str = "viridis",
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
        ``coherence`` draws coherence maps; the others step heatmaps with
        shared colour limits ``(0, max over all results)`` and one scalar bar
        (titled "steps") in an extra column on the right.
    titles : sequence of str, optional
        One per result; default derived from each result.
    cmap : str
        Heatmap colormap.
    screenshot, scale, window_size
        As in :func:`coherence_plot`; ``window_size`` is the whole window.

    Returns
    -------
    pyvista.Plotter
        ``shape=(1, n)`` for coherence, ``(1, n + 1)`` (last column: scalar
        bar) for heatmaps.
    """
    results = list(results)
    if not results:
        raise ValueError("results is empty")
    if kind != "coherence" and kind not in STEP_KINDS:
        raise ValueError(f"unknown kind {kind!r}; valid kinds: coherence, {', '.join(STEP_KINDS)}")
    if titles is not None and len(titles) != len(results):
        raise ValueError(f"{len(titles)} titles for {len(results)} results")
    if kind == "coherence":
        maps = [coherence_rgb(r.same) for r in results]
        default_titles = [_coherence_title(r) for r in results]
    else:
        maps = [steps_array(r, kind) for r in results]
        default_titles = [f"{_label(r)} · {kind}" for r in results]
    shapes = {m.shape[:2] for m in maps}
    if len(shapes) != 1:
        raise ValueError(f"results have different map sizes: {sorted(shapes)}")
    h, w = maps[0].shape[:2]
    n = len(results)
    bar = kind != "coherence"
    if window_size is None:
        s = _auto_scale(w, h) if scale is None else int(scale)
        cell_w, cell_h = w * s, h * s + TITLE_PX
        total_w = n * cell_w + (BAR_PX if bar else 0)
        window_size = (total_w, cell_h)
    else:
        total_w = int(window_size[0])
        cell_w = (total_w - (BAR_PX if bar else 0)) / n
        cell_h = int(window_size[1])
    weights = [cell_w] * n + ([BAR_PX] if bar else [])
    shape = (1, len(weights))
    p = _new_plotter(window_size, screenshot, shape=shape, col_weights=weights)
    clim = (0.0, max(max(float(m.max()) for m in maps), 1.0)) if bar else None
    lut = lookup_table(cmap, clim) if bar else None
    actor = None
    for i, (m, r) in enumerate(zip(maps, results)):
        p.subplot(0, i)
        if bar:
            actor = p.add_mesh(
                image_data(m.astype(np.float64), "steps"),
                scalars="steps",
                cmap=lut,
                clim=clim,
                lighting=False,
                show_scalar_bar=False,
            )
        else:
            p.add_mesh(image_data(m, "rgb"), scalars="rgb", rgb=True, lighting=False, show_scalar_bar=False)
        _add_title(p, titles[i] if titles is not None else default_titles[i], cell_w)
        fit_camera(p.renderer, w, h, (cell_w, cell_h), (TITLE_PX, 0, 0, 0))
    if bar and actor is not None:
        p.subplot(0, n)
        p.add_scalar_bar(mapper=actor.mapper, **scalar_bar_args(BAR_PX, cell_h, BAR_PX, TITLE_PX, "steps"))
    return _finish(p, screenshot)
