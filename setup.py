"""Ship the top-level ``scenes/`` folder inside the wheel as ``wtrace/scenes`` (``wtrace.scene.scene_dir`` finds it).

Everything else about the build is in ``pyproject.toml``.  A checkout (or an editable install)
reads the top-level folder directly.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SCENES = Path(__file__).resolve().parent / "scenes"


class BuildWithScenes(build_py):
    """``build_py``, then the bundled scenes (meshes, descriptors, credits) copied into the built package."""

    def run(self) -> None:
        super().run()
        dest = Path(self.build_lib) / "wtrace" / "scenes"
        dest.mkdir(parents=True, exist_ok=True)
        for f in sorted(SCENES.iterdir()):
            if f.suffix in (".ply", ".toml") or f.name == "ATTRIBUTION.md":
                shutil.copy2(f, dest / f.name)


setup(cmdclass={"build_py": BuildWithScenes})
