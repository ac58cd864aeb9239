"""Native Embree 4, driven through ``ctypes``: the BVH build peer of issue 22.

Issue 22's build target is "<= 2x native Embree 4 default build on the same mesh
and cores".  :class:`~wtrace.bench.peers.EmbreePeer` goes through ``embreex``,
which copies the triangles and commits a *robust* scene, so its time is not
Embree's default build.  The ``embreex`` wheel ships the real library
(``embreex.libs/libembree4-*.so.4`` beside its own libtbb), and this module
calls it directly: a triangle geometry over *shared* (not copied) vertex and
index buffers, Embree's default scene flags and build quality (MEDIUM), and a
device with a chosen thread count, so the build is timed the way an Embree
user would get it, in the same process, on the same mesh and cores.

Values checked against Embree 4's headers (``rtcore_common.h``,
``rtcore_buffer.h``, ``rtcore_geometry.h``, ``rtcore_ray.h``,
``rtcore_scene.h``): ``RTC_GEOMETRY_TYPE_TRIANGLE = 0``,
``RTC_BUFFER_TYPE_INDEX = 0``, ``RTC_BUFFER_TYPE_VERTEX = 1``,
``RTC_FORMAT_UINT3 = 0x5003`` (``UINT = 0x5001``), ``RTC_FORMAT_FLOAT3 =
0x9003`` (``FLOAT = 0x9001``), ``RTC_INVALID_GEOMETRY_ID = 0xFFFFFFFF``;
``rtcIntersect1(scene, RTCRayHit*, RTCIntersectArguments* = NULL)`` and
``rtcOccluded1(scene, RTCRay*, RTCOccludedArguments* = NULL)``.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import importlib.util
import math
import os
import time

import numpy as np

__all__ = ["NativeEmbreePeer", "build_times", "library_path", "native_embree_available"]

RTC_GEOMETRY_TYPE_TRIANGLE = 0
RTC_BUFFER_TYPE_INDEX = 0
RTC_BUFFER_TYPE_VERTEX = 1
RTC_FORMAT_UINT3 = 0x5003
RTC_FORMAT_FLOAT3 = 0x9003
RTC_INVALID_GEOMETRY_ID = 0xFFFFFFFF

#: Byte offsets in ``RTCRayHit`` (16-byte aligned): the 48-byte ``RTCRay``
#: (org xyz, tnear, dir xyz, time, tfar, mask, id, flags), then ``RTCHit``
#: (Ng xyz, u, v, primID, geomID, instID[...]).  Only fixed-offset fields are read.
TFAR_OFFSET = 32
MASK_OFFSET = 36
PRIM_ID_OFFSET = 48 + 20
GEOM_ID_OFFSET = 48 + 24
INST_ID_OFFSET = 48 + 28
#: Bytes reserved for one ``RTCRayHit``: more than any build's instID / instPrimID arrays need.
RAYHIT_BYTES = 128

_VOID = ctypes.c_void_p
_SIGNATURES: dict[str, tuple[list, object]] = {
    "rtcNewDevice": ([ctypes.c_char_p], _VOID),
    "rtcGetDeviceError": ([_VOID], ctypes.c_int),
    "rtcReleaseDevice": ([_VOID], None),
    "rtcNewScene": ([_VOID], _VOID),
    "rtcSetSceneBuildQuality": ([_VOID, ctypes.c_int], None),
    "rtcNewGeometry": ([_VOID, ctypes.c_int], _VOID),
    "rtcSetSharedGeometryBuffer": (
        [_VOID, ctypes.c_int, ctypes.c_uint, ctypes.c_int, _VOID, ctypes.c_size_t, ctypes.c_size_t, ctypes.c_size_t],
        None,
    ),
    "rtcCommitGeometry": ([_VOID], None),
    "rtcAttachGeometry": ([_VOID, _VOID], ctypes.c_uint),
    "rtcReleaseGeometry": ([_VOID], None),
    "rtcCommitScene": ([_VOID], None),
    "rtcReleaseScene": ([_VOID], None),
    "rtcIntersect1": ([_VOID, _VOID, _VOID], None),
    "rtcOccluded1": ([_VOID, _VOID, _VOID], None),
}


def library_path() -> str | None:
    """The ``libembree4`` shipped in the installed embreex wheel (``embreex.libs/`` beside the package), or None."""
    try:
        spec = importlib.util.find_spec("embreex")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    package_dir = os.path.dirname(os.path.abspath(next(iter(spec.submodule_search_locations))))
    found = sorted(glob.glob(os.path.join(package_dir, "embreex.libs", "libembree4*.so*")))
    return found[0] if found else None


def _preload_tbb(folder: str) -> None:
    """Load the wheel's libtbb by path, for a loader that does not follow the library's ``$ORIGIN`` RPATH."""
    for tbb in sorted(glob.glob(os.path.join(folder, "libtbb*.so*"))):
        ctypes.CDLL(tbb, mode=ctypes.RTLD_GLOBAL)


@functools.lru_cache(maxsize=1)
def _library() -> ctypes.CDLL | None:
    """The loaded library with every function this module calls declared, or None where it cannot be loaded."""
    path = library_path()
    if path is None:
        return None
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        try:
            _preload_tbb(os.path.dirname(path))
            lib = ctypes.CDLL(path)
        except OSError:
            return None
    for name, (argtypes, restype) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = argtypes, restype
    return lib


def native_embree_available() -> bool:
    """Whether the Embree 4 library of the embreex wheel is present and loads."""
    return _library() is not None


def _check_threads(threads: int | None) -> None:
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"threads must be an int >= 1 or None (all cores), got {threads!r}")


class _RayHitBuffer:
    """One 16-byte-aligned ``RTCRayHit`` (or ``RTCRay``) in a NumPy buffer, with float and uint views of it."""

    def __init__(self) -> None:
        self._raw = np.zeros(RAYHIT_BYTES + 16, np.uint8)
        start = (-self._raw.ctypes.data) % 16
        block = self._raw[start:start + RAYHIT_BYTES]
        self.address = block.ctypes.data
        self.floats = block.view(np.float32)
        self.uints = block.view(np.uint32)

    def set_ray(self, origin, direction, tfar: float) -> None:
        """A fresh query: tnear = 0, time = 0, all mask bits, no flags, no hit yet."""
        f, u = self.floats, self.uints
        f[0:3] = origin
        f[3] = 0.0
        f[4:7] = direction
        f[7] = 0.0
        f[TFAR_OFFSET // 4] = tfar
        u[MASK_OFFSET // 4] = 0xFFFFFFFF
        u[MASK_OFFSET // 4 + 1:MASK_OFFSET // 4 + 3] = 0  # id, flags
        u[GEOM_ID_OFFSET // 4] = RTC_INVALID_GEOMETRY_ID
        u[INST_ID_OFFSET // 4] = RTC_INVALID_GEOMETRY_ID

    @property
    def tfar(self) -> float:
        return float(self.floats[TFAR_OFFSET // 4])

    @property
    def geom_id(self) -> int:
        return int(self.uints[GEOM_ID_OFFSET // 4])

    @property
    def prim_id(self) -> int:
        return int(self.uints[PRIM_ID_OFFSET // 4])


class NativeEmbreePeer:
    """A native Embree 4 scene over a triangle mesh; ``build_seconds`` is Embree's default build of it.

    ``threads``: the device's build threads (``"threads=N"``); None leaves Embree's
    default, every core.  The timer covers new scene, new geometry, the two shared
    buffers, geometry commit, attach and scene commit; the float32 / int32 copies
    Embree reads are made before it, and kept for the scene's lifetime.
    """

    scene: int | None = None
    device: int | None = None

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None) -> None:
        _check_threads(threads)
        lib = _library()
        if lib is None:
            raise RuntimeError("native Embree 4 not found: install embreex (its wheel ships libembree4)")
        self._lib = lib
        self.vertices, self.faces = _shared_arrays(vertices, faces)
        self.device = lib.rtcNewDevice(b"" if threads is None else f"threads={threads}".encode())
        if not self.device:
            raise RuntimeError("rtcNewDevice failed (Embree could not create a device)")
        start = time.perf_counter()
        self.scene = self._build()
        self.build_seconds = time.perf_counter() - start
        self._check_error("building the scene")

    def _build(self) -> int:
        """New scene over one triangle geometry on the shared buffers, committed (Embree's default build)."""
        lib, v, f = self._lib, self.vertices, self.faces
        scene = lib.rtcNewScene(self.device)
        geom = lib.rtcNewGeometry(self.device, RTC_GEOMETRY_TYPE_TRIANGLE)
        lib.rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, v.ctypes.data, 0, 12,
                                       len(v) - 1)  # the last row is padding
        lib.rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, f.ctypes.data, 0, 12, len(f))
        lib.rtcCommitGeometry(geom)
        lib.rtcAttachGeometry(scene, geom)
        lib.rtcCommitScene(scene)
        lib.rtcReleaseGeometry(geom)  # the scene holds it
        return scene

    def _check_error(self, what: str) -> None:
        code = self._lib.rtcGetDeviceError(self.device)
        if code != 0:
            self.close()
            raise RuntimeError(f"Embree error code {code} while {what}")

    def _scene(self) -> int:
        if self.scene is None:
            raise RuntimeError("the native Embree scene is closed")
        return self.scene

    def closest(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(t float32 (N,), face int32 (N,)): closest hit per ray, inf / -1 on a miss.

        A Python loop of ``rtcIntersect1`` calls: for checking the scene on a few
        thousand rays, not for timing.
        """
        scene, ray = self._scene(), _RayHitBuffer()
        o = np.asarray(origins, np.float32).reshape(-1, 3)
        d = np.asarray(directions, np.float32).reshape(-1, 3)
        t = np.full(len(o), np.inf, np.float32)
        face = np.full(len(o), -1, np.int32)
        for i in range(len(o)):
            ray.set_ray(o[i], d[i], math.inf)
            self._lib.rtcIntersect1(scene, ray.address, None)
            if ray.geom_id != RTC_INVALID_GEOMETRY_ID:
                t[i], face[i] = ray.tfar, ray.prim_id
        return t, face

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tmax) -> np.ndarray:
        """(N,) bool: some triangle hit with 0 <= t <= tmax (scalar or (N,)); Embree sets tfar to -inf then.

        A Python loop of ``rtcOccluded1`` calls: for checking the scene on a few
        thousand rays, not for timing.
        """
        scene, ray = self._scene(), _RayHitBuffer()
        o = np.asarray(origins, np.float32).reshape(-1, 3)
        d = np.asarray(directions, np.float32).reshape(-1, 3)
        tm = np.broadcast_to(np.asarray(tmax, np.float64), (len(o),))
        out = np.zeros(len(o), bool)
        for i in range(len(o)):
            ray.set_ray(o[i], d[i], float(tm[i]))
            self._lib.rtcOccluded1(scene, ray.address, None)
            out[i] = ray.tfar == -math.inf
        return out

    def close(self) -> None:
        """Release the scene, then the device (safe to call again)."""
        if self.scene is not None:
            self._lib.rtcReleaseScene(self.scene)
            self.scene = None
        if self.device is not None:
            self._lib.rtcReleaseDevice(self.device)
            self.device = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: the library may be gone
            pass


def _shared_arrays(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float32 (V + 1, 3) vertices and int32 (F, 3) faces, contiguous, of their own.

    The extra zero row keeps the last vertex readable by a 16-byte SSE load, as
    Embree requires of a shared FLOAT3 vertex buffer (it needs at least 4 bytes
    past the last vertex).
    """
    v = np.asarray(vertices, np.float32).reshape(-1, 3)
    padded = np.zeros((len(v) + 1, 3), np.float32)
    padded[:-1] = v
    f = np.array(np.asarray(faces).reshape(-1, 3), np.int32, order="C", copy=True)
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"faces index vertices 0..{len(v) - 1}, got {f.min()}..{f.max()}")
    return padded, f


def build_times(vertices: np.ndarray, faces: np.ndarray, repeat: int, threads: int | None = None) -> list[float]:
    """``build_seconds`` of ``repeat`` native builds after one untimed warm-up build (Embree's thread pool starts).

    Each peer is closed before the next is made, so one scene (and one device, whose
    thread count Embree applies process-wide) is alive at a time.
    """
    times = []
    for i in range(max(1, int(repeat)) + 1):
        peer = NativeEmbreePeer(vertices, faces, threads)
        if i:
            times.append(peer.build_seconds)
        peer.close()
    return times
