"""Table 1 of the thesis: scanline vs Hilbert primary-ray coherence on five scenes.

The thesis table (256 x 256 = 65,536 pixels) prints a "coherence" that is the
Hilbert count / pixels and a "Hilbert gain" that is (Hilbert - scanline) /
scanline divided by ten (Sibenik: 2390 / 38427 = 6.2 %, printed 0.6 %).  We
print its figures as printed and the gains recomputed from its own counts.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..geometry.camera import Camera
from .coherence import CoherenceResult, coherence_map
from ..scene import Scene

#: scene -> (scanline count, Hilbert count, printed coherence %, printed Hilbert gain %).
THESIS: dict[str, tuple[int, int, float, float]] = {
    "bunny": (61662, 61590, 94.0, 0.0),
    "conference": (53836, 54168, 83.0, 0.1),
    "sibenik": (38427, 40817, 62.0, 0.6),
    "office": (59392, 58335, 89.0, -0.2),
    "sponza": (44016, 45645, 70.0, 0.4),
}
THESIS_PIXELS = 65536


def gain(scanline: int, hilbert: int) -> float:
    """Relative Hilbert gain in percent: (hilbert - scanline) / scanline."""
    return 100.0 * (hilbert - scanline) / scanline if scanline else math.nan


@dataclass
class Row:
    """One scene of the table: our counts beside the thesis's."""

    scene: str
    triangles: int
    pixels: int
    scanline: int
    hilbert: int
    scanline_hits: int
    hilbert_hits: int
    maps: dict[str, CoherenceResult] = field(default_factory=dict, repr=False)
    poses: list[tuple[float, float]] = field(default_factory=list)  # (coherence %, gain %) per pose
    rejected_poses: int = 0  # candidates dropped by degenerate_view
    spheres: bool = False  # traced with the descriptor's appended spheres
    camera: Camera | None = field(default=None, repr=False)  # the default camera of the maps

    @property
    def coherence(self) -> float:
        """Hilbert count / pixels, in percent (the thesis's "coherence" row)."""
        return 100.0 * self.hilbert / self.pixels

    @property
    def gain(self) -> float:
        return gain(self.scanline, self.hilbert)

    def as_dict(self) -> dict[str, object]:
        t = THESIS.get(self.scene)
        d: dict[str, object] = {
            "scene": self.scene,
            "spheres": int(self.spheres),
            "triangles": self.triangles,
            "pixels": self.pixels,
            "scanline": self.scanline,
            "hilbert": self.hilbert,
            "coherence_pct": round(self.coherence, 2),
            "hilbert_gain_pct": round(self.gain, 2),
            "scanline_hits_only": self.scanline_hits,
            "hilbert_hits_only": self.hilbert_hits,
        }
        if t:
            d.update(
                thesis_scanline=t[0],
                thesis_hilbert=t[1],
                thesis_coherence_printed_pct=t[2],
                thesis_gain_printed_pct=t[3],
                thesis_gain_recomputed_pct=round(gain(t[0], t[1]), 2),
            )
        if self.poses:
            coh = np.array([p[0] for p in self.poses])
            g = np.array([p[1] for p in self.poses])
            d.update(
                poses=len(self.poses),
                rejected_poses=self.rejected_poses,
                pose_coherence_min=round(float(coh.min()), 2),
                pose_coherence_median=round(float(np.median(coh)), 2),
                pose_coherence_max=round(float(coh.max()), 2),
                pose_gain_min=round(float(g.min()), 2),
                pose_gain_median=round(float(np.median(g)), 2),
                pose_gain_max=round(float(g.max()), 2),
                pose_gain_positive=int((g > 0).sum()),
            )
        return d


def jittered_poses(camera: Camera, n: int, seed: int = 0, yaw_deg: float = 25.0, pitch_deg: float = 10.0) -> list[Camera]:
    """``n`` seeded poses around ``camera``: orbit the eye about the target, jitter the distance and target."""
    rng = np.random.default_rng(seed)
    eye, target = np.asarray(camera.eye, float), np.asarray(camera.target, float)
    up = np.asarray(camera.up, float)
    up = up / np.linalg.norm(up)
    poses = []
    for _ in range(n):
        offset = eye - target
        dist = np.linalg.norm(offset)
        yaw = np.radians(rng.uniform(-yaw_deg, yaw_deg))
        pitch = np.radians(rng.uniform(-pitch_deg, pitch_deg))
        offset = _rotate(offset, up, yaw)
        side = np.cross(up, offset)
        if np.linalg.norm(side) > 1e-9:
            offset = _rotate(offset, side / np.linalg.norm(side), pitch)
        offset *= rng.uniform(0.8, 1.2)
        new_target = target + rng.normal(scale=0.05 * dist, size=3)
        poses.append(Camera(tuple(new_target + offset), tuple(new_target), tuple(up), camera.fov))
    return poses


def degenerate_view(triangle: np.ndarray, share: float = 0.5) -> bool:
    """True when one triangle fills ``share`` of the image (eye against a wall) or nothing is hit."""
    ids = triangle[triangle >= 0]
    if len(ids) == 0:
        return True
    return np.bincount(ids).max() >= share * triangle.size


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation of ``v`` about unit ``axis``."""
    return v * np.cos(angle) + np.cross(axis, v) * np.sin(angle) + axis * np.dot(axis, v) * (1 - np.cos(angle))


def bare_mesh(scene: Scene) -> Scene:
    """``scene`` without the objects appended after its mesh (the descriptor's ``[[spheres]]``).

    :func:`wtrace.load_scene` appends sphere triangles after the mesh file's
    ``mesh_triangles`` faces, so the bare mesh is the first ``mesh_triangles``
    rows of ``faces`` and ``material_ids`` (triangle ids are unchanged; the
    sphere vertices stay in ``vertices``, unreferenced).  The thesis traced
    the bare models.
    """
    n = int(scene.mesh_triangles)
    if n == scene.triangle_count:
        return scene
    return dataclasses.replace(scene, faces=scene.faces[:n], material_ids=scene.material_ids[:n])


def _check_count(value, name: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < lo:
        raise ValueError(f"{name} must be >= {lo}, got {value}")
    return int(value)


def table1(
    scenes: list[str] | None = None,
    size: int = 256,
    poses: int = 0,
    seed: int = 0,
    threads: int | None = 1,
    progress: bool | None = None,
    *,
    spheres: bool = False,
) -> list[Row]:
    """Scanline and Hilbert coherence per scene (and over ``poses`` jittered cameras).

    Parameters
    ----------
    scenes : list of str, optional
        Scene names or paths; default the thesis's five.
    size : int
        Image width = height.
    poses : int
        Jittered camera poses per scene (>= 0).  Candidate poses where one
        triangle fills half the image (the eye ended up against a wall) are
        redrawn, at most five candidates per requested pose.
    seed : int
        Seed of the pose jitter.
    threads : int or None
        Views (scene x order x pose candidate) traced concurrently (None: all
        cores).  Each view is one strand, so the counts do not depend on it.
    progress : bool or None
        A progress bar on stderr: None (default) on a terminal only, True always, False never
        (:mod:`wtrace.base.progress`).
    spheres : bool
        Keep the mirror and glass spheres the descriptors append for
        secondary rays (default False: the bare meshes, as the thesis).

    Returns
    -------
    list of Row

    Raises
    ------
    ValueError, TypeError
        On a negative ``poses`` or a bad ``size`` / ``threads``.
    """
    from ..base.parallel import resolve_threads
    from ..base.progress import bar as progress_bar

    poses = _check_count(poses, "poses", 0)
    size = _check_count(size, "size", 1)
    workers = resolve_threads(threads)
    scenes = list(scenes or THESIS)
    total = len(scenes) * (1 + poses)
    rows = []
    with ThreadPoolExecutor(max_workers=workers) as pool, progress_bar(total, "table1", progress, unit="view") as bar:
        for name in scenes:
            bar.set_postfix_str(str(name))
            scene, trace = _scene_views(name, size, spheres)
            row = _default_view_row(pool, scene, trace, size, spheres)
            bar.update(1)
            _add_poses(row, pool, trace, scene.camera, poses, seed, workers, bar)
            rows.append(row)
    return rows


def _scene_views(name, size: int, spheres: bool):
    """The scene (its bare mesh unless ``spheres``), its tree built and uploaded once, and
    ``trace(order, camera=None)``: the :class:`CoherenceResult` of one view of it, traced as one strand."""
    from ..accel.device import bvh_arrays, scene_bvh
    from ..scene import load_scene

    scene = load_scene(name)
    if not spheres:
        scene = bare_mesh(scene)
    bvh_arrays(scene_bvh(scene))  # build and upload once, before the threads share it

    def trace(order: str, camera=None) -> CoherenceResult:
        return coherence_map(scene, size, size, order, camera=camera, threads=1)

    return scene, trace


def _default_view_row(pool: ThreadPoolExecutor, scene: Scene, trace, size: int, spheres: bool) -> Row:
    """The scene's row for its own camera, its scanline and Hilbert views traced side by side."""
    scan, hil = pool.map(trace, ("scanline", "hilbert"))
    return Row(
        scene=scene.name,
        triangles=scene.triangle_count,
        pixels=size * size,
        scanline=scan.count,
        hilbert=hil.count,
        scanline_hits=scan.hit_count,
        hilbert_hits=hil.hit_count,
        maps={"scanline": scan, "hilbert": hil},
        spheres=bool(spheres),
        camera=scene.camera,
    )


def _add_poses(row: Row, pool: ThreadPoolExecutor, trace, camera: Camera, poses: int, seed: int, workers: int,
               bar) -> None:
    """Appends ``poses`` poses jittered around ``camera`` (coherence %, Hilbert gain) to ``row``, counting the
    degenerate candidates it rejects; ``bar`` advances once per pose kept."""

    def pose(cam: Camera) -> tuple[int, int | None]:
        """(scanline count, Hilbert count or None when the view is degenerate)."""
        s = trace("scanline", cam)
        if degenerate_view(s.triangle):
            return s.count, None
        return s.count, trace("hilbert", cam).count

    # Up to 5 candidates per pose: a jitter can put the eye inside a wall.
    # Candidates are traced ``workers`` at a time and used in order, so
    # the accepted poses are the same whatever the thread count.
    candidates = jittered_poses(camera, 5 * poses, seed=seed)
    k = 0
    while len(row.poses) < poses and k < len(candidates):
        batch = candidates[k : k + max(1, min(workers, poses - len(row.poses)))]
        k += len(batch)
        for scan_count, h in pool.map(pose, batch):
            if len(row.poses) == poses:
                break
            if h is None:
                row.rejected_poses += 1
                continue
            row.poses.append((100.0 * h / row.pixels, gain(scan_count, h)))
            bar.update(1)


def markdown(rows: list[Row]) -> str:
    """The table side by side with the thesis's figures, printed and recomputed."""
    lines = [
        "| scene | triangles | scanline | Hilbert | coherence | Hilbert gain | thesis scanline | thesis Hilbert "
        "| thesis coherence (printed) | thesis gain (printed) | thesis gain (recomputed) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        t = THESIS.get(r.scene)
        ts = (f"{t[0]} | {t[1]} | {t[2]:.0f}% | {t[3]:.1f}% | {gain(t[0], t[1]):+.1f}%") if t else "- | - | - | - | -"
        lines.append(
            f"| {r.scene} | {r.triangles:,} | {r.scanline} | {r.hilbert} | {r.coherence:.1f}% | {r.gain:+.1f}% | {ts} |"
        )
    if any(r.poses for r in rows):
        lines += [
            "",
            "Camera sensitivity (jittered poses around each default camera):",
            "",
            "| scene | poses (rejected) | coherence min / median / max | Hilbert gain min / median / max | poses with gain > 0 |",
            "|---|---:|---|---|---:|",
        ]
        for r in rows:
            d = r.as_dict()
            if r.poses:
                lines.append(
                    f"| {r.scene} | {d['poses']} ({r.rejected_poses}) | {d['pose_coherence_min']:.1f} / {d['pose_coherence_median']:.1f} / "
                    f"{d['pose_coherence_max']:.1f}% | {d['pose_gain_min']:+.1f} / {d['pose_gain_median']:+.1f} / "
                    f"{d['pose_gain_max']:+.1f}% | {d['pose_gain_positive']} |"
                )
    with_spheres = sorted({r.scene for r in rows if r.spheres})
    traced = ("with the mirror and glass spheres added for secondary rays (" + ", ".join(with_spheres) + ")"
              if with_spheres else "on the bare meshes (as the thesis; --with-spheres adds the mirror and glass spheres)")
    lines += [
        "",
        f"Traced {traced}. "
        "coherence = Hilbert count / pixels (as the thesis's row). The thesis prints its gain as "
        "(Hilbert - scanline) / scanline / 10; the recomputed column is the real relative gain.",
    ]
    return "\n".join(lines)
