"""The package's layout: the module paths the README and docs name still work after the move into layers."""

import importlib

import pytest

#: Old path (documented) -> the module it now names.
MOVED = {
    "wtrace.viz": "wtrace.output.viz",
    "wtrace.cli": "wtrace.app.cli",
    "wtrace.shadows": "wtrace.tracing.shadows",
    "wtrace.limits": "wtrace.base.limits",
    "wtrace.device": "wtrace.accel.device",
}


@pytest.mark.parametrize("old, new", sorted(MOVED.items()))
def test_documented_path_is_the_moved_module(old: str, new: str) -> None:
    # The very module, not a copy of its names: patching either path patches both.
    assert importlib.import_module(old) is importlib.import_module(new)


def test_from_wtrace_import_viz_as_the_readme_does() -> None:
    from wtrace import viz
    from wtrace.output import viz as moved

    assert viz is moved


def test_scene_package_keeps_the_names_of_the_old_module() -> None:
    from wtrace.scene import Light, Material, Scene, SceneError, list_scenes, load_mesh, load_scene  # noqa: F401
    from wtrace.scene.loading import load_scene as loading_load_scene

    assert load_scene is loading_load_scene
