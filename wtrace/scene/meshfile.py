"""Structural checks of PLY and OBJ files before trimesh reads them (numpy only).

trimesh is lenient: it loads a PLY whose header declares more faces than the
body holds, drops faces with fewer than three vertices, and turns the invalid
OBJ index 0 into a real vertex. A scene must match its file exactly, so these
checks read the file's structure first and raise ``ValueError`` with the line
or element at fault; :func:`wtrace.scene.load_mesh` turns that into a
``SceneError`` naming the file.
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_mesh_file", "ply_without_edges", "read_obj", "read_mtl_colors"]

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_MAX_HEADER = 1 << 16
#: Names of a PLY face's vertex index list.
_FACE_INDEX_LISTS = ("vertex_indices", "vertex_index")


def check_mesh_file(data: bytes, suffix: str) -> None:
    """Raise ``ValueError`` if a ``.ply`` or ``.obj`` file's body does not match its structure.

    Other formats pass unchecked (trimesh's own errors still apply).
    """
    suffix = suffix.lower()
    if suffix == ".ply":
        _check_ply(data)
    elif suffix == ".obj":
        read_obj(data)


# ---------------------------------------------------------------------- PLY
def ply_without_edges(data: bytes) -> bytes | None:
    """The PLY ``data`` with its ``edge`` elements renamed so trimesh skips them, or None if it has none.

    trimesh turns PLY edges into a path, which needs scipy; wtrace reads only
    triangles.  Only the header changes: the body (ascii or binary) is the same.
    """
    end = data.find(b"end_header", 0, _MAX_HEADER)
    if end < 0:
        return None
    lines = data[:end].split(b"\n")
    renamed = [b"element ignored_edge" + ln[len(b"element edge"):] if ln.split()[:2] == [b"element", b"edge"]
               else ln for ln in lines]
    if renamed == lines:
        return None
    return b"\n".join(renamed) + data[end:]


def _ply_header(data: bytes) -> tuple[str, list[tuple[str, int, list[tuple]]], int]:
    """(format, elements, body offset); an element is (name, count, properties).

    A property is ``(name, dtype)`` or ``(name, count dtype, item dtype)`` for a list.
    """
    end = data.find(b"end_header", 0, _MAX_HEADER)
    if not data.startswith(b"ply") or end < 0:
        raise ValueError("not a PLY file (no 'ply' magic or no end_header in the first 64 KiB)")
    nl = data.find(b"\n", end)
    body = len(data) if nl < 0 else nl + 1
    fmt, elements = "", []  # type: str, list[tuple[str, int, list]]
    for raw in data[:end].decode("ascii", "replace").splitlines()[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            if not words[2].isdigit():
                raise ValueError(f"header: element {words[1]} has count {words[2]!r}")
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            props = elements[-1][2]
            if len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES and words[3] in _PLY_TYPES:
                props.append((words[4], _PLY_TYPES[words[2]], _PLY_TYPES[words[3]]))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                props.append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise ValueError(f"header: bad property line {raw.strip()!r}")
        else:
            raise ValueError(f"header: unexpected line {raw.strip()!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ValueError(f"header: unknown format {fmt!r}")
    return fmt, elements, body


def _check_ply(data: bytes) -> None:
    fmt, elements, body = _ply_header(data)
    if fmt == "ascii":
        _check_ply_ascii(data[body:], elements)
    else:
        _check_ply_binary(data, body, elements, "<" if fmt == "binary_little_endian" else ">")


def _check_ply_ascii(body: bytes, elements: list) -> None:
    lines = [ln.split() for ln in body.decode("ascii", "replace").splitlines()]
    lines = [w for w in lines if w]
    row = 0
    for name, count, props in elements:
        rows = lines[row : row + count]
        if len(rows) < count:
            raise ValueError(f"truncated: header declares {count} {name} elements, file has {len(rows)}")
        for k, words in enumerate(rows):
            need, pos = 0, 0
            for prop in props:
                if len(prop) == 3:  # list: a count, then that many items
                    if pos >= len(words) or not words[pos].isdigit():
                        raise ValueError(f"{name} {k}: bad list count in line {' '.join(words)!r}")
                    n = int(words[pos])
                    if name == "face" and prop[0] in _FACE_INDEX_LISTS and n < 3:
                        raise ValueError(f"face {k} has {n} vertices (a face needs 3 or more)")
                    pos += 1 + n
                else:
                    pos += 1
                need = pos
            if len(words) != need:
                raise ValueError(f"{name} {k}: {len(words)} values, the header's properties need {need}")
        row += count
    if row != len(lines):
        raise ValueError(f"{len(lines) - row} lines after the {row} the header declares")


def _check_ply_binary(data: bytes, offset: int, elements: list, endian: str) -> None:
    for name, count, props in elements:
        if all(len(p) == 2 for p in props):
            offset += count * int(sum(np.dtype(endian + p[1]).itemsize for p in props))
            continue
        if count == 0:
            continue
        # Rows with lists (faces, maybe with colours after the indices): every row must have the
        # first row's list lengths, so rows have one size and the count columns can be read at once.
        lists, row = _first_row_layout(data, offset, name, count, props, endian)
        if offset + count * row > len(data):
            have = (len(data) - offset) // row
            raise ValueError(f"truncated: header declares {count} {name} elements, file has {have}")
        block = np.frombuffer(data, np.uint8, count * row, offset).reshape(count, row)
        for prop, pos, cdt, n in lists:
            counts = block[:, pos : pos + cdt.itemsize].copy().view(cdt).reshape(-1)
            if np.any(counts != n):
                k = int(np.argmax(counts != n))
                raise ValueError(f"{name} {k} has {int(counts[k])} entries in {prop}, the first has {n}: "
                                 "mixed lists unsupported")
            if name == "face" and prop in _FACE_INDEX_LISTS and n < 3:
                raise ValueError(f"faces have {n} vertices (a face needs 3 or more)")
        offset += count * row
    if offset > len(data):
        raise ValueError(f"truncated: the header's elements need {offset} bytes, file has {len(data)}")
    if data[offset:].strip():
        raise ValueError(f"{len(data) - offset} bytes after the data the header declares")


def _first_row_layout(data: bytes, offset: int, name: str, count: int, props: list, endian: str):
    """``([(list name, count byte position, count dtype, length)], row bytes)`` of an element's first row."""
    lists, pos = [], 0
    for prop in props:
        if len(prop) == 2:
            pos += np.dtype(endian + prop[1]).itemsize
            continue
        cdt, idt = np.dtype(endian + prop[1]), np.dtype(endian + prop[2])
        if offset + pos + cdt.itemsize > len(data):
            raise ValueError(f"truncated: header declares {count} {name} elements, the data ends first")
        n = int(np.frombuffer(data, cdt, 1, offset + pos)[0])
        lists.append((prop[0], pos, cdt, n))
        pos += cdt.itemsize + n * idt.itemsize
    return lists, pos


# ---------------------------------------------------------------------- OBJ
def read_obj(data: bytes) -> tuple[np.ndarray, np.ndarray, list[str], list[tuple[str | None, int]]]:
    """The triangles of an OBJ file in the file's order: ``(vertices, faces, mtllib names, runs)``.

    trimesh groups an OBJ's faces by material, so its triangle ids would not be
    the file's; here a polygon of n vertices becomes n - 2 fan triangles at its
    place in the file (a quad k of an all-quad file gives triangles 2k, 2k + 1).
    ``vertices`` are the file's ``v`` lines (float64, in order), ``runs`` the
    ``usemtl`` name (None before any) and triangle count of each stretch of faces.
    """
    verts: list[list[float]] = []
    tris: list[tuple[int, int, int]] = []
    libs: list[str] = []
    runs: list[tuple[str | None, int]] = []
    material = None
    for lineno, line in enumerate(data.decode("utf-8", "replace").splitlines(), 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if words[0] == "v":
            verts.append(_obj_vertex(words, lineno))
        elif words[0] == "f":
            idx = _obj_face(words[1:], len(verts), lineno)
            tris += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
            if runs and runs[-1][0] == material:
                runs[-1] = (material, runs[-1][1] + len(idx) - 2)
            else:
                runs.append((material, len(idx) - 2))
        elif words[0] == "usemtl":
            material = line.split("#", 1)[0].strip()[len("usemtl"):].strip() or None
        elif words[0] == "mtllib":
            libs += words[1:]
    v = np.array(verts, np.float64).reshape(-1, 3)
    return v, np.array(tris, np.int64).reshape(-1, 3), libs, runs


def _obj_vertex(words: list[str], lineno: int) -> list[float]:
    if len(words) < 4:
        raise ValueError(f"line {lineno}: vertex with {len(words) - 1} coordinates (needs 3)")
    try:
        return [float(w) for w in words[1:4]]
    except ValueError:
        raise ValueError(f"line {lineno}: vertex {' '.join(words[1:4])!r} is not three numbers") from None


def _obj_face(refs: list[str], n_verts: int, lineno: int) -> list[int]:
    """0-based vertex indices of one ``f`` line (negative indices count back from the last vertex)."""
    if len(refs) < 3:
        raise ValueError(f"line {lineno}: face with {len(refs)} vertices (a face needs 3 or more)")
    out = []
    for ref in refs:
        try:
            idx = int(ref.split("/", 1)[0])
        except ValueError:
            raise ValueError(f"line {lineno}: face vertex {ref!r} is not an index") from None
        if idx == 0:
            raise ValueError(f"line {lineno}: face index 0 (OBJ indices start at 1)")
        out.append(idx - 1 if idx > 0 else n_verts + idx)
    return out


def read_mtl_colors(data: bytes) -> dict[str, tuple[float, float, float]]:
    """``{material name: Kd}`` of an MTL file, as written (components clipped to [0, 1])."""
    colors: dict[str, tuple[float, float, float]] = {}
    name = None
    for line in data.decode("utf-8", "replace").splitlines():
        words = line.split("#", 1)[0].split()
        if words[:1] == ["newmtl"]:
            name = line.split("#", 1)[0].strip()[len("newmtl"):].strip()
        elif words[:1] == ["Kd"] and name is not None and len(words) >= 4:
            try:
                rgb = np.array([float(w) for w in words[1:4]])
            except ValueError:
                continue
            if np.all(np.isfinite(rgb)):
                r, g, b = (float(x) for x in np.clip(rgb, 0.0, 1.0))
                colors[name] = (r, g, b)
    return colors
