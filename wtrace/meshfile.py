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

__all__ = ["check_mesh_file"]

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_MAX_HEADER = 1 << 16


def check_mesh_file(data: bytes, suffix: str) -> None:
    """Raise ``ValueError`` if a ``.ply`` or ``.obj`` file's body does not match its structure.

    Other formats pass unchecked (trimesh's own errors still apply).
    """
    suffix = suffix.lower()
    if suffix == ".ply":
        _check_ply(data)
    elif suffix == ".obj":
        _check_obj(data)


# ---------------------------------------------------------------------- PLY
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
                    if name == "face" and n < 3:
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
        # One list property (the usual face element): every row must have the first row's length.
        lists = [p for p in props if len(p) == 3]
        if len(lists) != 1 or props[-1] is not lists[0]:
            raise ValueError(f"element {name}: only a single trailing list property is supported in binary PLY")
        head = int(sum(np.dtype(endian + p[1]).itemsize for p in props[:-1]))
        cdt, idt = np.dtype(endian + lists[0][1]), np.dtype(endian + lists[0][2])
        if count == 0:
            continue
        if offset + head + cdt.itemsize > len(data):
            raise ValueError(f"truncated: header declares {count} {name} elements, the data ends first")
        n = int(np.frombuffer(data, cdt, 1, offset + head)[0])
        row = head + cdt.itemsize + n * idt.itemsize
        if offset + count * row > len(data):
            have = (len(data) - offset) // row
            raise ValueError(f"truncated: header declares {count} {name} elements, file has {have}")
        block = np.frombuffer(data, np.uint8, count * row, offset).reshape(count, row)
        counts = block[:, head : head + cdt.itemsize].copy().view(cdt).reshape(-1)
        if np.any(counts != n):
            k = int(np.argmax(counts != n))
            raise ValueError(f"{name} {k} has {int(counts[k])} entries, the first has {n}: mixed lists unsupported")
        if name == "face" and n < 3:
            raise ValueError(f"faces have {n} vertices (a face needs 3 or more)")
        offset += count * row
    if offset > len(data):
        raise ValueError(f"truncated: the header's elements need {offset} bytes, file has {len(data)}")
    if data[offset:].strip():
        raise ValueError(f"{len(data) - offset} bytes after the data the header declares")


# ---------------------------------------------------------------------- OBJ
def _check_obj(data: bytes) -> None:
    text = data.decode("utf-8", "replace")
    for lineno, line in enumerate(text.splitlines(), 1):
        words = line.split("#", 1)[0].split()
        if not words or words[0] not in ("v", "f"):
            continue
        if words[0] == "v":
            if len(words) < 4:
                raise ValueError(f"line {lineno}: vertex with {len(words) - 1} coordinates (needs 3)")
            continue
        refs = words[1:]
        if len(refs) < 3:
            raise ValueError(f"line {lineno}: face with {len(refs)} vertices (a face needs 3 or more)")
        for ref in refs:
            head = ref.split("/", 1)[0]
            try:
                idx = int(head)
            except ValueError:
                raise ValueError(f"line {lineno}: face vertex {ref!r} is not an index") from None
            if idx == 0:
                raise ValueError(f"line {lineno}: face index 0 (OBJ indices start at 1)")
