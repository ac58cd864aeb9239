"""Mesh files read safely (bounded, never blocking) into vertex and face arrays; the icosphere shape."""

from __future__ import annotations

import io
import math
import os
import stat
from pathlib import Path
from typing import Any

import numpy as np

from ..base import limits
from .model import SceneError

__all__ = ["load_mesh", "load_mesh_colored", "read_bounded", "icosphere"]


def _stat_is(p: Path, test: Any) -> bool:
    """``test(mode)`` of ``p``; False for any OS error (a name too long, a loop), not only a missing file."""
    try:
        return bool(test(p.stat().st_mode))
    except (OSError, ValueError):
        return False


#: Bytes read at a time past the file's stated size (a file that grows while read): the
#: read never asks for its whole ``limit`` at once, which an address-space limit refuses.
READ_CHUNK = 16 << 20


def read_bounded(p: Path, limit: int, what: str) -> bytes:
    """The bytes of regular file ``p``, at most ``limit``: never blocks on a FIFO or reads a device forever.

    Reads what the file's size says in one call, then bounded chunks
    (:data:`READ_CHUNK`), so it holds about the file's bytes, never ``limit``.
    """
    try:
        # O_NONBLOCK: opening a FIFO returns at once instead of waiting for a writer.
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise SceneError(f"{p}: {what} not found") from None
    except OSError as exc:
        raise SceneError(f"{p}: cannot read {what} ({exc.strerror})") from None
    except ValueError:  # os.open refuses a NUL byte in the path
        raise SceneError(f"{str(p)!r}: {what} path contains a NUL byte") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):  # before fdopen, which raises IsADirectoryError on a folder
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise SceneError(f"{p}: {what} is a folder (name a mesh file or a .toml descriptor)")
        raise SceneError(f"{p}: {what} is not a regular file")
    size = os.fstat(fd).st_size
    with os.fdopen(fd, "rb") as fh:
        if size > limit:
            raise SceneError(f"{p}: {what} is larger than {limit} bytes")
        try:
            parts = _read_parts(fh, limit + 1, size + 1)
        except OSError as exc:
            raise SceneError(f"{p}: cannot read {what} ({exc.strerror})") from None
    data = parts[0] if len(parts) == 1 else b"".join(parts)
    if len(data) > limit:
        raise SceneError(f"{p}: {what} is larger than {limit} bytes")
    return data


def _read_parts(fh: Any, most: int, first: int) -> list[bytes]:
    """Up to ``most`` bytes of ``fh``: ``first`` in one read (the stated size, plus one to see the end), then chunks.

    A buffered read returns less than asked only at the end of the file, so a
    file of its stated size takes one read: no further chunk is asked for
    (a big buffer freed unused would also raise glibc's mmap threshold, and
    every later mid-sized array would come from the fragmenting heap).
    """
    parts: list[bytes] = []
    got, want = 0, min(most, first)
    while got < most:
        part = fh.read(want)
        parts.append(part)
        got += len(part)
        if len(part) < want:
            break
        want = min(most - got, READ_CHUNK)
    return parts


# ----------------------------------------------------------------------- mesh
def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh, keeping the file's vertex and face order.

    (:func:`load_mesh_colored` also returns the file's material colours.)

    Parameters
    ----------
    path : str or Path
        Any format trimesh reads (PLY, OBJ, STL, OFF, GLB, ...). Multi-geometry
        files are concatenated.

    Returns
    -------
    vertices : ndarray, shape (V, 3), float32
    faces : ndarray, shape (F, 3), int32
        In file order; degenerate (zero-area) and duplicate faces are kept.
        (Polygons with more than 3 vertices are triangulated by trimesh.)

    Raises
    ------
    SceneError
        Missing, unreadable, oversized or empty file; a PLY body that does not
        match its header (truncated, a half line, faces of fewer than 3
        vertices); an OBJ face index 0 or a face of fewer than 3 vertices;
        non-finite vertices or vertices overflowing float32; face indices out
        of range.
    """
    verts, faces, _ = load_mesh_colored(path)
    return verts, faces


def load_mesh_colored(path: str | Path) -> tuple[np.ndarray, np.ndarray, list]:
    """:func:`load_mesh` plus the diffuse colour of each stretch of faces: a list of ``(rgb or None, faces)``.

    OBJ files are read here (``meshfile.read_obj``: trimesh would regroup the
    faces by material), with their MTL ``Kd`` colours; other formats through
    trimesh, with glTF base colours.  Faces without a colour give ``None``.
    """
    p = Path(path)
    data = read_bounded(p, limits.MAX_MESH_BYTES, "mesh file")
    if p.suffix.lower() == ".obj":
        verts, faces, colors = _obj_arrays(data, p)
    else:
        verts, faces, colors = _trimesh_arrays(data, p)
    if faces.size == 0 or faces.shape[0] == 0:
        raise SceneError(f"{p}: mesh has no faces")
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise SceneError(f"{p}: vertices have shape {verts.shape}, expected (V, 3)")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise SceneError(f"{p}: faces have shape {faces.shape}, expected (F, 3) triangles")
    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        raise SceneError(
            f"{p}: {int(bad.sum())} vertices are NaN or infinite (first: vertex {int(np.argmax(bad))})"
        )
    if faces.min() < 0 or faces.max() >= verts.shape[0]:
        raise SceneError(
            f"{p}: face indices out of range (min {int(faces.min())}, max {int(faces.max())}, "
            f"{verts.shape[0]} vertices)"
        )
    with np.errstate(over="ignore"):
        v32 = verts.astype(np.float32)
    if not np.isfinite(v32).all():
        raise SceneError(f"{p}: vertex coordinates overflow float32")
    return np.ascontiguousarray(v32), np.ascontiguousarray(faces.astype(np.int32)), colors



def _obj_arrays(data: bytes, p: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """An OBJ file's vertices, faces in file order and ``(Kd or None, faces)`` runs."""
    from .meshfile import read_mtl_colors, read_obj

    try:
        verts, faces, libs, runs = read_obj(data)
    except ValueError as exc:
        raise SceneError(f"{p}: cannot read mesh: {exc}") from None
    palette: dict = {}
    for lib in libs:  # as trimesh: a library that cannot be read gives no colours
        try:
            palette.update(read_mtl_colors(read_bounded(p.parent / lib, limits.MAX_DESCRIPTOR_BYTES, "material file")))
        except (SceneError, OSError, ValueError):
            continue
    return verts, faces, [(palette.get(name) if name else None, n) for name, n in runs]


def _trimesh_arrays(data: bytes, p: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """Any other format through trimesh, after the structure checks of :mod:`wtrace.scene.meshfile`."""
    import trimesh  # deferred: trimesh import is slowish

    from .meshfile import check_mesh_file, ply_without_edges

    try:
        check_mesh_file(data, p.suffix)
    except (ValueError, OverflowError, IndexError) as exc:  # numbers in a header that make no sense
        raise SceneError(f"{p}: cannot read mesh: {exc}") from None
    try:
        # validate=False / process=False keep faces exactly as in the file.
        opts: dict[str, Any] = {"process": False, "validate": False, "maintain_order": True}
        edgeless = ply_without_edges(data) if p.suffix.lower() == ".ply" else None
        if edgeless is None:
            loaded = trimesh.load(p, **opts)
        else:  # a PLY with edges: trimesh would build a path of them (and need scipy)
            loaded = trimesh.load(io.BytesIO(edgeless), file_type="ply", **opts)
    except IndexError as exc:  # e.g. a face referencing a missing vertex
        raise SceneError(f"{p}: face indices out of range ({exc})") from exc
    except Exception as exc:  # trimesh raises many exception types on bad input
        raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    return _geometry_arrays(loaded, p)


def _part_color(g: Any) -> tuple[float, float, float] | None:
    """The diffuse (OBJ + MTL) or base (glTF) colour of a trimesh geometry, in [0, 1], if it has one."""
    material = getattr(getattr(g, "visual", None), "material", None)
    for attr in ("baseColorFactor", "diffuse", "main_color"):
        c = getattr(material, attr, None) if material is not None else None
        if c is None:
            continue
        raw = np.asarray(c)
        # By dtype: trimesh hands over uint8 (1 means 1/255, not 1.0); floats are in [0, 1] already.
        c = raw.astype(np.float64).reshape(-1)[:3] / (255.0 if raw.dtype.kind in "ui" else 1.0)
        if c.size != 3 or not np.all(np.isfinite(c)):
            continue
        r, g, b = (float(x) for x in np.clip(c, 0.0, 1.0))
        return r, g, b
    return None


def _geometry_arrays(loaded: Any, p: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """Vertices (float64), faces (int64) and per-part ``(colour, faces)`` from a trimesh object or scene."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        try:
            dumped = loaded.dump(concatenate=False)
        except Exception as exc:
            raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
        # dump() walks the nodes sorted by name; the file's order is that of its meshes (geometry's keys).
        rank = {name: k for k, name in enumerate(loaded.geometry)}
        geoms = sorted((g for g in dumped if isinstance(g, trimesh.Trimesh)),
                       key=lambda g: rank.get(g.metadata.get("name"), len(rank)))
        parts = [_part_arrays(g, p) for g in geoms]
        if not parts:
            raise SceneError(f"{p}: mesh has no faces (no triangle geometry in file)")
        offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
        colors = [(_part_color(g), len(f)) for g, (_, f) in zip(geoms, parts)]
        return (np.concatenate([v for v, _ in parts]), np.concatenate([f + o for (_, f), o in zip(parts, offsets)]),
                colors)
    if isinstance(loaded, trimesh.Trimesh):
        v, f = _part_arrays(loaded, p)
        return v, f, [(_part_color(loaded), len(f))]
    raise SceneError(f"{p}: mesh has no faces (file holds {type(loaded).__name__}, not triangles)")


def _part_arrays(g: Any, p: Path) -> tuple[np.ndarray, np.ndarray]:
    """One trimesh geometry's (V, 3) float64 vertices and (F, 3) int64 faces, or ``SceneError``."""
    try:
        v = np.asarray(g.vertices, dtype=np.float64)
        f = np.asarray(g.faces, dtype=np.int64)
    except (TypeError, ValueError) as exc:
        raise SceneError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    v = v.reshape(0, 3) if v.size == 0 else v
    f = f.reshape(0, 3) if f.size == 0 else f
    if v.ndim != 2 or v.shape[1] != 3:
        raise SceneError(f"{p}: vertices have shape {v.shape}, expected (V, 3)")
    if f.ndim != 2 or f.shape[1] != 3:
        raise SceneError(f"{p}: faces have shape {f.shape}, expected (F, 3) triangles")
    return v, f


# ----------------------------------------------------------------- icosphere
def icosphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere.

    Parameters
    ----------
    subdivisions : int
        Number of 4-way subdivisions of the icosahedron (0..6); the sphere has
        ``20 * 4**subdivisions`` triangles.

    Returns
    -------
    vertices : ndarray, shape (V, 3), float64, on the unit sphere
    faces : ndarray, shape (F, 3), int64, counter-clockwise seen from outside
    """
    t = (1.0 + math.sqrt(5.0)) / 2.0
    verts = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0),
        (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
        (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]  # fmt: skip
    faces = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
        (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
        (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
        (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    v = np.array(verts, dtype=np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.array(faces, dtype=np.int64)
    for _ in range(int(subdivisions)):
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        key = np.sort(edges, axis=1)
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        mids = v[uniq[:, 0]] + v[uniq[:, 1]]
        mids /= np.linalg.norm(mids, axis=1, keepdims=True)
        m = inv + v.shape[0]
        n = f.shape[0]
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:n], m[n : 2 * n], m[2 * n :]
        f = np.concatenate(
            [np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
             np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)]
        )  # fmt: skip
        v = np.concatenate([v, mids])
    return v, f
