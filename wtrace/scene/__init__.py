"""Layer 3: scenes. The model (:mod:`.model`: ``Scene``, ``Light``, ``Material``, ``SceneError``),
mesh files (:mod:`.meshes`, :mod:`.meshfile`), the TOML descriptor (:mod:`.descriptor`) and
:func:`load_scene` (:mod:`.loading`). No Warp.

The names below are the scene layer's face: ``wtrace.scene.load_scene`` and friends keep the paths
they had when ``wtrace.scene`` was one module.
"""

from .loading import as_scene, list_scenes, load_scene, scene_dir, scene_dirs
from .meshes import icosphere, load_mesh, load_mesh_colored, read_bounded
from .model import (
    MATERIAL_DEFAULTS,
    MATERIAL_KINDS,
    MATERIAL_RANGES,
    Light,
    Material,
    Scene,
    SceneError,
    check_range,
    check_scene_name,
    safe_scene_name,
    scale_problem,
)

__all__ = [
    "SceneError", "Light", "Material", "Scene", "scene_dir", "scene_dirs", "list_scenes", "load_scene",
    "as_scene", "load_mesh", "load_mesh_colored", "read_bounded", "icosphere", "check_range",
    "check_scene_name", "safe_scene_name", "scale_problem", "MATERIAL_KINDS", "MATERIAL_DEFAULTS", "MATERIAL_RANGES",
]
