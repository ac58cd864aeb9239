"""Result files: the arrays, metadata and maps of coherence and render results.

Every file goes through :func:`~wtrace.output.files.atomic_write` (a temporary file in the
destination's folder, synced and renamed over it); :mod:`wtrace.output.files` holds the writing
itself, destination checks and safe file names, whose names this module also offers.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import numpy as np

from ..base.version import installed_version
from .files import (
    OutputError,
    PathLike,
    WriteError,
    atomic_write,
    check_out_dir,
    check_out_file,
    open_own_file,
    printable,
    safe_stem,
    save_npy,
    save_npz,
    write_bytes,
    write_text,
)

__all__ = [
    "OutputError",
    "WriteError",
    "atomic_write",
    "check_out_dir",
    "check_out_file",
    "open_own_file",
    "printable",
    "safe_stem",
    "save_npy",
    "save_npz",
    "write_bytes",
    "write_text",
]


# --------------------------------------------------------------------------- #
# Result files (formats documented in docs/formats.md)
# --------------------------------------------------------------------------- #
#: Extensions ``wtrace render --out`` writes.
RENDER_FORMATS: tuple[str, ...] = (".png", ".npz", ".npy")


def metadata(result: Any, *, kind: str, camera: Any = None, optimizations: str | None = None,
             strand: int | None = None) -> dict[str, np.ndarray]:
    """The metadata keys every wtrace ``.npz`` carries (see docs/formats.md).

    Parameters
    ----------
    result : CoherenceResult or RenderResult
    kind : {"coherence", "render"}
    camera : Camera, optional
        The camera the result was traced with (``eye``, ``target``, ``up``, ``fov``).
    optimizations : str, optional
        Canonical switch name; default ``result.optimizations``.
    strand : int, optional
        Rays per strand; default ``result.strand``; -1 when unknown (the
        renderer's default strand length).
    """
    import warp

    __version__ = installed_version()

    opt = optimizations if optimizations is not None else str(result.optimizations)
    if strand is None:
        strand = int(result.strand) if hasattr(result, "strand") else -1
    meta: dict[str, Any] = {
        "kind": np.str_(kind),
        "scene": np.str_(result.scene),
        "order": np.str_(result.order),
        "width": np.int64(result.width),
        "height": np.int64(result.height),
        "strand": np.int64(strand),
        "optimizations": np.str_(opt),
        "wtrace_version": np.str_(__version__),
        "warp_version": np.str_(warp.__version__),
    }
    if camera is not None:
        meta.update(
            camera_eye=np.asarray(camera.eye, np.float64),
            camera_target=np.asarray(camera.target, np.float64),
            camera_up=np.asarray(camera.up, np.float64),
            camera_fov=np.float64(camera.fov),
        )
    return meta


def coherence_arrays(result: Any, *, camera: Any = None, optimizations: str | None = None) -> dict[str, np.ndarray]:
    """Arrays and metadata of a ``CoherenceResult`` as saved in its ``.npz``.

    ``optimizations`` names the ``pet``/``seed`` switches it was traced with;
    default the result's own ``switches`` (what ``coherence_map`` ran; "pet+seed"
    for a result without them).  The hit distance ``t`` is saved when the
    result carries one.
    """
    if optimizations is None:
        optimizations = str(getattr(result, "switches", "pet+seed"))
    arrays = {k: getattr(result, k) for k in ("same", "triangle", "nodes", "leaves", "tests", "order_xy")}
    t = getattr(result, "t", None)  # CoherenceResult has no hit distance yet
    if t is not None:
        arrays["t"] = t
    return {**arrays, **metadata(result, kind="coherence", camera=camera, optimizations=optimizations)}


def render_arrays(result: Any, *, camera: Any = None, strand: int | None = None) -> dict[str, np.ndarray]:
    """Float image, per-pixel arrays and metadata of a ``RenderResult`` as saved in its ``.npz``.

    ``counted`` says whether the ``primary`` and ``shadow`` counters were
    counted; when they were not, those keys are left out (never saved as
    zeros, which would read as no work).
    """
    keys = ("image", "triangle", "primary", "shadow", "secondary", "shadow_rays", "secondary_rays", "occ_hits")
    arrays = {k: getattr(result, k) for k in keys if getattr(result, k) is not None}
    arrays["counted"] = np.bool_(result.counted)
    t = getattr(result, "t", None)  # RenderResult has no hit distance yet
    if t is not None:
        arrays["t"] = t
    arrays["threads"] = np.int64(result.threads)
    arrays["seconds"] = np.float64(result.seconds)
    return {**arrays, **metadata(result, kind="render", camera=camera, strand=strand)}


def write_render(path: PathLike, result: Any, *, camera: Any = None, strand: int | None = None) -> Path:
    """Write a render to ``path`` in the format its extension names (:data:`RENDER_FORMATS`).

    ``.png``: the tone-mapped 8-bit image; ``.npy``: the (H, W, 3) float32
    linear image; ``.npz``: :func:`render_arrays`.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".png":
        from .png import to_rgb_uint8, write_png

        return write_png(p, to_rgb_uint8(result.image))
    if suffix == ".npy":
        return save_npy(p, np.asarray(result.image, np.float32))
    if suffix == ".npz":
        return save_npz(p, render_arrays(result, camera=camera, strand=strand))
    raise OutputError(f"{p}: extension {p.suffix!r} is not a supported output format (use {', '.join(RENDER_FORMATS)})")


def write_coherence(result: Any, out_dir: PathLike, *, camera: Any = None, png: bool = True,
                    optimizations: str | None = None) -> list[Path]:
    """Write ``<scene>_<order>.npz`` and, when rendering works, the map ``<scene>_<order>.png``.

    The stem is :func:`safe_stem` of the scene name, so the files stay in
    ``out_dir`` whatever the name.  A machine without a GL library gets the
    ``.npz`` and a warning instead of a crash.

    Returns
    -------
    list of Path
        The files written.
    """
    stem = f"{safe_stem(result.scene)}_{safe_stem(result.order)}"
    arrays = coherence_arrays(result, camera=camera, optimizations=optimizations)

    def draw(path: Path) -> None:
        from .viz import coherence_plot

        coherence_plot(result, screenshot=path).close()

    return _write_npz_and_map(out_dir, stem, arrays, draw if png else None, "coherence map")


def shadow_coherence_arrays(result: Any, *, camera: Any = None) -> dict[str, np.ndarray]:
    """Arrays and metadata of a ``ShadowCoherenceResult`` as saved in its ``.npz``."""
    keys = ("sends", "same", "occluder", "blocked", "occ", "nodes", "leaves", "tests", "order_xy", "sequence",
            "trace_order")
    arrays = {k: getattr(result, k) for k in keys}
    arrays.update(light=np.int64(result.light), occ_cache=np.str_(result.occ_cache),
                  shadow_order=np.str_(result.shadow_order), seconds=np.float64(result.seconds))
    return {**arrays, **metadata(result, kind="shadow_coherence", camera=camera)}


def write_shadow_coherence(result: Any, out_dir: PathLike, *, camera: Any = None, png: bool = True) -> list[Path]:
    """Write ``<scene>_<order>_shadow<L>.npz`` and, when rendering works, its map ``.png`` (coherence beside OCC outcomes).

    Returns
    -------
    list of Path
        The files written.
    """
    stem = f"{safe_stem(result.scene)}_{safe_stem(result.order)}_shadow{int(result.light)}"

    def draw(path: Path) -> None:
        from .viz import shadow_coherence_plot

        shadow_coherence_plot(result, "both", screenshot=path).close()

    return _write_npz_and_map(out_dir, stem, shadow_coherence_arrays(result, camera=camera), draw if png else None,
                              "shadow coherence map")


def secondary_coherence_arrays(result: Any, *, camera: Any = None) -> dict[str, np.ndarray]:
    """Arrays and metadata of a ``SecondaryCoherenceResult`` as saved in its ``.npz`` (per-ray arrays in tracing order)."""
    keys = ("pixel", "triangle", "same", "nodes", "leaves", "tests", "t", "parent", "ray_kind", "origins",
            "directions", "trace_order", "order_xy")
    arrays = {k: getattr(result, k) for k in keys}
    arrays.update(depth=np.int64(result.depth), secondary_kind=np.str_(result.kind),
                  sort=np.str_(result.sort or "none"), seconds=np.float64(result.seconds),
                  sort_seconds=np.float64(result.sort_seconds))
    return {**arrays, **metadata(result, kind="secondary_coherence", camera=camera)}


def secondary_stem(result: Any) -> str:
    """``<scene>_<order>_depth<N>``, then ``_<kind>`` unless "all" and ``_<sort>`` when sorted."""
    stem = f"{safe_stem(result.scene)}_{safe_stem(result.order)}_depth{int(result.depth)}"
    if result.kind != "all":
        stem += f"_{safe_stem(result.kind)}"
    if result.sort is not None:
        stem += f"_{safe_stem(result.sort)}"
    return stem


def write_secondary_coherence(result: Any, out_dir: PathLike, *, camera: Any = None, png: bool = True) -> list[Path]:
    """Write :func:`secondary_stem` ``.npz`` and, when rendering works, its map ``.png``, staged together.

    Returns
    -------
    list of Path
        The files written.
    """

    def draw(path: Path) -> None:
        from .viz import secondary_coherence_plot

        secondary_coherence_plot(result, screenshot=path).close()

    return _write_npz_and_map(out_dir, secondary_stem(result), secondary_coherence_arrays(result, camera=camera),
                              draw if png else None, "secondary coherence map")


def _write_npz_and_map(out_dir: PathLike, stem: str, arrays: dict, draw, what: str) -> list[Path]:
    """``<stem>.npz`` in ``out_dir``, then ``draw(<stem>.png)`` unless ``draw`` is None; the pair moves in together.

    Both files are written aside (:func:`wtrace.output.outdir.staged`), so an
    interrupted or failed write never leaves one run's ``.npz`` beside another
    run's ``.png``.  The picture never costs the data: a map too large for a
    window is drawn smaller (:class:`wtrace.output.viz.PictureScaled`), and a
    machine without a GL library, or a picture that fails otherwise, gets the
    ``.npz`` and a warning instead of losing the traced map.  Without a
    ``.png`` from this run, an earlier run's is removed (it would not match).
    """
    import warnings

    from .gl import RenderingUnavailable
    from .outdir import staged

    png_name = f"{stem}.png"
    with staged(out_dir, f"the {what} ({stem}.npz, .png)", replaces=(png_name,)) as st:
        written = [save_npz(st.dir / f"{stem}.npz", arrays)]
        if draw is not None:
            png = st.dir / png_name
            try:
                draw(png)
                written.append(png)
            except RenderingUnavailable as e:
                warnings.warn(f"{what} PNG skipped: {e}", stacklevel=3)
            except (ValueError, RuntimeError, MemoryError) as e:  # not OSError: a full disk is reported as it is
                with contextlib.suppress(OSError):
                    png.unlink()
                warnings.warn(f"{what} PNG not drawn ({' '.join(str(e).split()) or type(e).__name__}); the map "
                              f"is in {stem}.npz", stacklevel=3)
    return [st.final(p) for p in written]


# --------------------------------------------------------------------------- #
# Camera paths (format in docs/formats.md)
# --------------------------------------------------------------------------- #
#: Extensions a camera path file takes (its format follows the extension).
CAMERA_PATH_FORMATS: tuple[str, ...] = (".toml", ".json")


def write_camera_path(path: PathLike, camera_path: Any) -> Path:
    """Write a :class:`wtrace.CameraPath` to a ``.toml`` or ``.json`` file, atomically; returns the path.

    :meth:`wtrace.CameraPath.load` reads it back equal, pose for pose.

    Raises
    ------
    TypeError
        ``camera_path`` is not a ``CameraPath``.
    OutputError
        Another extension, or a folder that cannot be written.
    """
    from ..geometry.path import CameraPath

    if not isinstance(camera_path, CameraPath):
        raise TypeError(f"camera_path must be a wtrace.CameraPath, got {type(camera_path).__name__}")
    p = check_out_file(path, CAMERA_PATH_FORMATS)
    return write_text(p, camera_path.dumps(p.suffix.lower().lstrip(".")))
