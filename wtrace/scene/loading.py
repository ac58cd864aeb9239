"""``load_scene``: a scene by name (the bundled scenes, ``$WTRACE_SCENES``), a ``.toml`` descriptor or a bare mesh."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np

from ..geometry.camera import Camera
from .descriptor import load_descriptor
from .meshes import _stat_is, load_mesh_colored
from .model import MATERIAL_DEFAULTS, Light, Material, Scene, SceneError, safe_scene_name, scale_problem

__all__ = ["scene_dir", "scene_dirs", "list_scenes", "as_scene", "load_scene"]


# ---------------------------------------------------------------------- paths
def scene_dir() -> Path:
    """The folder of the bundled scenes: ``wtrace/scenes`` once installed, the checkout's ``scenes/`` in a source tree.

    The wheel carries the top-level ``scenes/`` folder as the package's
    ``scenes`` (``pyproject.toml`` maps it); an editable install or a plain
    checkout has it next to the package instead.
    """
    from importlib.resources import files

    # wtrace installs as plain files (never zipped), so the resource is a real folder.
    installed = Path(str(files("wtrace").joinpath("scenes")))
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[2] / "scenes"


def scene_dirs() -> list[Path]:
    """Folders searched for scene names: those of ``$WTRACE_SCENES`` (``os.pathsep``-separated) first, then :func:`scene_dir`."""
    env = os.environ.get("WTRACE_SCENES", "")
    return [Path(d) for d in env.split(os.pathsep) if d] + [scene_dir()]


def list_scenes() -> list[str]:
    """The scenes :func:`load_scene` finds by name.

    Returns
    -------
    list of str
        Names (file stems) of the scene descriptors in :func:`scene_dirs` (``WTRACE_SCENES``, then the
        bundled scenes), sorted.
    """
    names = {p.stem for d in scene_dirs() if _stat_is(d, stat.S_ISDIR) for p in d.glob("*.toml")}
    return sorted(names)



# ------------------------------------------------------------------ load_scene
def as_scene(scene: Scene | str | Path) -> Scene:
    """``scene`` itself if it is a loaded :class:`Scene`, else :func:`load_scene` of it."""
    if isinstance(scene, Scene):
        return scene
    if not isinstance(scene, (str, Path)):
        raise TypeError(f"scene must be a Scene, a scene name or a path, got {type(scene).__name__}")
    return load_scene(scene)


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a scene by name, a ``.toml`` descriptor or a bare mesh file.

    Parameters
    ----------
    name_or_path : str or Path
        A scene name (a descriptor in :func:`scene_dirs`, see
        :func:`list_scenes`), a path to a ``.toml`` descriptor, or a path to a
        mesh file. A bare mesh gets :meth:`Camera.framing` of its bounds, one
        light above and in front of it, and a single diffuse material.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        If the file is missing or bad, or the name is not a known scene (the
        message names the folders searched and ``WTRACE_SCENES``).
    """
    if not isinstance(name_or_path, (str, Path)):
        raise TypeError(f"name_or_path must be a str or Path, got {type(name_or_path).__name__}")
    s = str(name_or_path)
    p = Path(name_or_path)
    looks_like_path = isinstance(name_or_path, Path) or p.suffix != "" or os.sep in s or "/" in s
    if not looks_like_path:
        for d in scene_dirs():
            cand = d / f"{s}.toml"
            if _stat_is(cand, stat.S_ISREG):
                return load_descriptor(cand)
        raise SceneError(
            f"{s}: unknown scene (valid names: {', '.join(list_scenes()) or 'none'}; looked in "
            f"{', '.join(str(d) for d in scene_dirs())}; set WTRACE_SCENES to a folder of .toml "
            "descriptors to add it)"
        )
    if _stat_is(p, stat.S_ISDIR):
        raise SceneError(f"{p}: is a folder, not a scene (name a mesh file, a .toml descriptor or a scene name)")
    if p.suffix.lower() == ".toml":  # both loaders report a missing or unreadable file
        return load_descriptor(p)
    return _bare_mesh_scene(p)


def _file_materials(colors: list, n_faces: int) -> tuple[list, np.ndarray]:
    """One diffuse material per distinct file colour (``default`` where a part has none) and the face ids."""
    default = tuple(MATERIAL_DEFAULTS["diffuse"]["color"])
    palette: list = []
    ids = np.zeros(n_faces, np.int32)
    start = 0
    for color, count in colors:
        c = default if color is None else color
        if c not in palette:
            palette.append(c)
        ids[start:start + count] = palette.index(c)
        start += count
    names = ["default" if c == default else f"file{k}" for k, c in enumerate(palette)]
    return [Material(name=n, kind="diffuse", color=c) for n, c in zip(names, palette)], ids


def _bare_mesh_scene(p: Path) -> Scene:
    verts, faces, colors = load_mesh_colored(p)
    materials, material_ids = _file_materials(colors, faces.shape[0])
    used = verts[faces.reshape(-1)]
    lo, hi = used.min(axis=0).astype(np.float64), used.max(axis=0).astype(np.float64)
    problem = scale_problem(lo, hi)
    if problem:  # before the automatic camera, which would fail on a tiny mesh with its own error
        raise SceneError(f"{p}: {problem}")
    try:  # the automatic camera and light, and the scene's own checks
        cam = Camera.framing(lo, hi)
        centre = 0.5 * (lo + hi)
        size = float(np.linalg.norm(hi - lo)) or 1.0
        # above and in front (towards the camera), slightly to the side
        eye = np.asarray(cam.eye)
        to_eye = eye - centre
        to_eye /= np.linalg.norm(to_eye) or 1.0
        pos = centre + size * (0.6 * to_eye + np.array([0.0, 0.8, 0.0]))
        light = Light(position=pos, intensity=np.full(3, size * size))
        return Scene(
            name=safe_scene_name(p.stem),
            vertices=verts,
            faces=faces,
            camera=cam,
            lights=[light],
            materials=materials,
            material_ids=material_ids,
            mesh_triangles=int(faces.shape[0]),
            path=p,
            description=f"bare mesh {p.name}",
        )
    except ValueError as exc:
        raise SceneError(f"{p}: {exc}") from None
