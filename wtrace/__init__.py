"""wtrace: a Warp ray tracer for measuring and exploiting ray coherence."""

import warp as _wp

_wp.config.enable_backward = False  # never differentiated; compiles a third faster
_wp.config.quiet = True
_wp.config.log_level = getattr(_wp, "LOG_WARNING", 30)  # no start-up banner or per-module load lines

from .bvh import Bvh, BuildConfig, build_bvh  # noqa: E402
from .trace import Hits, trace  # noqa: E402

__version__ = "0.1.0"

__all__ = ["Bvh", "BuildConfig", "Hits", "build_bvh", "trace", "__version__"]

try:  # modules written alongside; exported when present
    from .camera import Camera  # noqa: E402,F401
    from .scene import Light, Material, Scene, SceneError, list_scenes, load_scene  # noqa: E402,F401

    __all__ += ["Camera", "Light", "Material", "Scene", "SceneError", "list_scenes", "load_scene"]
except ImportError:  # pragma: no cover
    pass
try:
    from .orders import ORDERS, pixel_order  # noqa: E402,F401

    __all__ += ["ORDERS", "pixel_order"]
except ImportError:  # pragma: no cover
    pass
