"""Table 1 of the thesis: scanline vs Hilbert primary-ray coherence on five scenes.

The thesis table (256 x 256 = 65,536 pixels) prints a "coherence" that is the
Hilbert count / pixels and a "Hilbert gain" that is (Hilbert - scanline) /
scanline divided by ten (Sibenik: 2390 / 38427 = 6.2 %, printed 0.6 %).  We
print its figures as printed and the gains recomputed from its own counts.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .camera import Camera
from .coherence import CoherenceResult, coherence_map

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


def table1(
    scenes: list[str] | None = None,
    size: int = 256,
    poses: int = 0,
    seed: int = 0,
    threads: int | None = 1,
    progress: bool = True,
) -> list[Row]:
    """Scanline and Hilbert coherence per scene (and over ``poses`` jittered cameras).

    Candidate poses where one triangle fills half the image (the eye ended up
    against a wall) are redrawn, at most five candidates per requested pose.
    """
    from tqdm.auto import tqdm

    from .scene import load_scene

    scenes = list(scenes or THESIS)
    total = len(scenes) * (1 + poses)
    rows = []
    with tqdm(total=total, desc="table1", unit="view", disable=not progress) as bar:
        for name in scenes:
            bar.set_postfix_str(name)
            scene = load_scene(name)
            maps = {o: coherence_map(scene, size, size, o, threads=threads) for o in ("scanline", "hilbert")}
            bar.update(1)
            row = Row(
                scene=scene.name,
                triangles=scene.triangle_count,
                pixels=size * size,
                scanline=maps["scanline"].count,
                hilbert=maps["hilbert"].count,
                scanline_hits=maps["scanline"].hit_count,
                hilbert_hits=maps["hilbert"].hit_count,
                maps=maps,
            )
            # Up to 5 candidates per pose: a jitter can put the eye inside a wall.
            for cam in jittered_poses(scene.camera, 5 * poses, seed=seed):
                if len(row.poses) == poses:
                    break
                scan = coherence_map(scene, size, size, "scanline", camera=cam, threads=threads)
                if degenerate_view(scan.triangle):
                    row.rejected_poses += 1
                    continue
                h = coherence_map(scene, size, size, "hilbert", camera=cam, threads=threads).count
                row.poses.append((100.0 * h / (size * size), gain(scan.count, h)))
                bar.update(1)
            rows.append(row)
    return rows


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
    lines += [
        "",
        "coherence = Hilbert count / pixels (as the thesis's row). The thesis prints its gain as "
        "(Hilbert - scanline) / scanline / 10; the recomputed column is the real relative gain.",
    ]
    return "\n".join(lines)


def write(rows: list[Row], out: Path) -> list[Path]:
    """Write table1.md, table1.csv and the coherence maps (PNG when rendering works, always .npz)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "table1.md", out / "table1.csv"]
    written[0].write_text(markdown(rows) + "\n")
    dicts = [r.as_dict() for r in rows]
    keys = list(dict.fromkeys(k for d in dicts for k in d))
    with open(written[1], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(dicts)
    from .coherence import save_maps

    for r in rows:
        for res in r.maps.values():
            written += save_maps(res, out)
    return written
