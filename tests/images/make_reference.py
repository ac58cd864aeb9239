"""Reference images for tests/test_viz.py.

Regenerate (only when a plot's look changes on purpose) with::

    PYTHONPATH=. .venv/bin/python tests/images/make_reference.py

and inspect the PNGs before committing them.  They were generated headless
(EGL, Mesa llvmpipe, VTK 9.7, pyvista 0.49).

Comparison threshold (:func:`within_threshold`), chosen to absorb font
rasterisation / GL driver differences but catch any layout, orientation or
colormap change:

* mean absolute difference over all pixels and channels < 2/255, and
* fewer than 1 % of pixels differ by more than 16/255 in any channel.

The synthetic results defined here are also used by the tests.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

#: Max mean |a - b| over all pixels and channels (0..255 units), i.e. 2/255.
MEAN_ABS_MAX = 2.0
#: A pixel "differs" when any channel differs by more than this (0..255 units).
BAD_PIXEL_DIFF = 16
#: Max fraction of differing pixels.
BAD_PIXEL_FRAC_MAX = 0.01

W, H = 32, 24


def synthetic_same(w: int = W, h: int = H) -> np.ndarray:
    """(H, W) bool: left half coherent, whole top row coherent, plus the
    bottom-right pixel -- asymmetric, so flips and transposes show."""
    same = np.zeros((h, w), dtype=bool)
    same[:, : w // 2] = True
    same[0, :] = True
    same[h - 1, w - 1] = True
    return same


def synthetic_steps(w: int = W, h: int = H, scale: int = 1) -> np.ndarray:
    """(H, W) int32 gradient ``scale * (3x + y)`` (0 top-left, max bottom-right)."""
    y, x = np.mgrid[0:h, 0:w]
    return (scale * (3 * x + y)).astype(np.int32)


def synthetic_coherence(order: str = "hilbert", w: int = W, h: int = H, scale: int = 1):
    """A CoherenceResult of made-up arrays (its steps all counted as interior nodes)."""
    from wtrace.study.coherence import CoherenceResult

    same = synthetic_same(w, h)
    zeros = np.zeros((h, w), np.int32)
    return CoherenceResult(
        scene="synthetic", order=order, width=w, height=h, strand=w * h, same=same,
        triangle=np.where(same, 7, -1).astype(np.int32), nodes=synthetic_steps(w, h, scale).astype(np.int32),
        leaves=zeros, tests=zeros, order_xy=np.zeros((w * h, 2), np.int32), seconds=0.0,
        t=np.ones((h, w), np.float32),
    )


def synthetic_render(order: str = "scanline", w: int = W, h: int = H):
    """A RenderResult of made-up arrays (each kind's steps all counted as interior nodes)."""
    from wtrace.rendering.renderer import RenderResult

    y, x = np.mgrid[0:h, 0:w]
    image = np.zeros((h, w, 3), dtype=np.float32)
    image[..., 0] = x / (w - 1)
    image[..., 1] = y / (h - 1)
    image[..., 2] = 0.25
    image[0, 0] = 4.0  # over-exposed: clipped to white
    steps = synthetic_steps(w, h).astype(np.int32)
    zeros = np.zeros((h, w), np.int32)

    def as_counters(a):
        return np.stack([a, zeros, zeros], axis=2)

    return RenderResult(
        scene="synthetic", order=order, optimizations="sah", width=w, height=h, image=image,
        triangle=zeros, primary=as_counters(steps), shadow=as_counters((steps // 2).astype(np.int32)),
        secondary=as_counters(np.ascontiguousarray(steps[::-1, ::-1])), shadow_rays=zeros,
        secondary_rays=zeros, occ_hits=zeros, seconds=0.0,
    )


def _cases() -> dict[str, Callable[[Path], object]]:
    from wtrace.output import viz
    coh = synthetic_coherence()
    ren = synthetic_render()
    return {
        "coherence_32x24": lambda p: viz.coherence_plot(coh, screenshot=p),
        "steps_primary_32x24": lambda p: viz.steps_heatmap(coh, "primary", screenshot=p),
        "steps_total_minus_32x24": lambda p: viz.steps_heatmap(ren, "total", minus=coh, screenshot=p),
        "grid_primary_32x24": lambda p: viz.comparison_grid(
            [coh, synthetic_coherence("morton", scale=2)], kind="primary", screenshot=p
        ),
        "order_hilbert_8x8": lambda p: viz.order_plot("hilbert", 8, 8, screenshot=p),
    }


CASE_NAMES = ("coherence_32x24", "steps_primary_32x24", "steps_total_minus_32x24", "grid_primary_32x24", "order_hilbert_8x8")


def render_case(name: str, path: Path) -> None:
    """Render reference case ``name`` to ``path`` (PNG)."""
    plotter = _cases()[name](path)
    plotter.close()


def image_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(mean abs diff in 0..255 units, fraction of pixels differing by > BAD_PIXEL_DIFF).

    ``a`` and ``b``: uint8 (H, W, C) of equal shape (alpha ignored).
    """
    if a.shape[:2] != b.shape[:2]:
        raise ValueError(f"image sizes differ: {a.shape} vs {b.shape}")
    d = np.abs(a[..., :3].astype(np.int16) - b[..., :3].astype(np.int16))
    return float(d.mean()), float((d.max(axis=2) > BAD_PIXEL_DIFF).mean())


def within_threshold(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two renders match under the documented threshold."""
    mean_abs, frac = image_difference(a, b)
    return mean_abs < MEAN_ABS_MAX and frac < BAD_PIXEL_FRAC_MAX


def main() -> int:
    for name in CASE_NAMES:
        path = HERE / f"{name}.png"
        render_case(name, path)
        print("wrote", path)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parents[1]))
    sys.exit(main())
