"""wtrace: a Warp ray tracer for measuring and exploiting ray coherence.

The top-level verbs: :func:`load_scene`, :func:`build_bvh`, :func:`trace`,
:func:`pixel_order`, :func:`coherence_map`, :func:`render`, the camera paths
:func:`camera_path` / :class:`CameraPath` and their :func:`frame_coherence_map`, and the
tile-packet tracers :func:`trace_camera` and :func:`trace_shadows`; :func:`trace_all`
(multi-hit) and :class:`RayMeshIntersector`, a trimesh ray engine.
"""

from .base import warp_init as _warp_init

_warp_init.configure()  # Warp's settings, set once here before any kernel module is imported
_warp_init.init()  # wp.init() without the CPU-only "could not load the CUDA driver" line

from .accel.bvh import BuildConfig, Bvh, build_bvh  # noqa: E402
from .geometry.camera import Camera  # noqa: E402
from .study.coherence import CoherenceResult, coherence_map  # noqa: E402
from .geometry.orders import ORDERS as _ORDERS, pixel_order  # noqa: E402
from .base.optimizations import OPTIMIZATIONS as _OPTIMIZATIONS, SWITCHES as _SWITCHES, Optimizations  # noqa: E402
from .rendering.renderer import RenderResult, render  # noqa: E402
from .scene import Light, Material, Scene, SceneError, list_scenes, load_scene  # noqa: E402
from .tracing.closest import Hits, trace  # noqa: E402
from .tracing.packets import Shadows, trace_camera, trace_shadows  # noqa: E402
from .study.shadow_coherence import ShadowCoherenceResult, shadow_coherence_map  # noqa: E402
from .study.secondary import SecondaryCoherenceResult, secondary_coherence_map  # noqa: E402
from .tracing.multihit import AllHits, trace_all  # noqa: E402
from .engines.ray_mesh import RayMeshIntersector  # noqa: E402
from .geometry.path import CameraPath, CameraPathError  # noqa: E402
from .study.temporal import TemporalCoherenceResult, camera_path, frame_coherence_map  # noqa: E402


# The two constants are assigned here, not only imported, so that their docstrings reach the reference
# (pdoc reads a variable's docstring where the documented module assigns it).
ORDERS: tuple[str, ...] = _ORDERS
"""Names accepted by :func:`pixel_order` and every ``order=`` argument, e.g. ``"hilbert"``."""
OPTIMIZATIONS: tuple[str, ...] = _OPTIMIZATIONS
"""Switch names of :class:`Optimizations` that pay, in canonical order (``"pet"``, ``"seed"``, ... ``"wide"``): what "all" turns on."""
SWITCHES: tuple[str, ...] = _SWITCHES
"""Every switch name of :class:`Optimizations`: :data:`OPTIMIZATIONS` and ``"sort"`` (what "every" turns on)."""


from .base.version import installed_version as _installed_version  # noqa: E402

__version__ = _installed_version()
"""The installed wtrace version (``"0.1.0"`` for a source tree that was never installed)."""

__all__ = [
    "ORDERS",
    "OPTIMIZATIONS",
    "SWITCHES",
    "AllHits",
    "BuildConfig",
    "Bvh",
    "Camera",
    "CameraPath",
    "CameraPathError",
    "CoherenceResult",
    "Hits",
    "Light",
    "Material",
    "Optimizations",
    "RayMeshIntersector",
    "RenderResult",
    "Scene",
    "SceneError",
    "SecondaryCoherenceResult",
    "ShadowCoherenceResult",
    "Shadows",
    "TemporalCoherenceResult",
    "build_bvh",
    "camera_path",
    "coherence_map",
    "frame_coherence_map",
    "list_scenes",
    "load_scene",
    "pixel_order",
    "render",
    "secondary_coherence_map",
    "shadow_coherence_map",
    "trace",
    "trace_all",
    "trace_camera",
    "trace_shadows",
    "__version__",
]
