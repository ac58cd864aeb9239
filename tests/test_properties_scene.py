"""Property tests: mutated scene files give ``SceneError`` or a valid scene, never anything else.

Every bundled TOML descriptor is mutated structurally (values replaced by
random TOML values, keys dropped or misspelt, tables emptied) and as text
(bytes inserted, deleted, replaced, the file cut short). Every bundled mesh
is mutated as a miniature of itself: the same PLY header and format with the
first triangles, also written as ASCII PLY and OBJ, then its header lines and
bytes mutated. A hang is a failure (an alarm per example); byte-level mesh
mutations, where a crash inside a parser is conceivable, also run in a
subprocess. Profiles: see ``conftest.py`` (``--hypothesis-profile=long``).
"""

from __future__ import annotations

import functools
import json
import math
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

import wtrace.scene.descriptor
from wtrace.scene import Scene, SceneError, load_mesh, load_scene, scene_dir

NAMES = ("bunny", "conference", "office", "sibenik", "sponza")
HERE = Path(__file__).resolve().parent


# ------------------------------------------------------------------ oracles
def assert_valid(sc: Scene) -> None:
    """What every loaded scene must satisfy, checked independently of Scene's own checks."""
    assert isinstance(sc, Scene)
    v, f, m = sc.vertices, sc.faces, sc.material_ids
    assert v.dtype == np.float32 and v.ndim == 2 and v.shape[1] == 3 and np.isfinite(v).all()
    assert f.dtype == np.int32 and f.shape[1] == 3 and len(f) >= 1 and 0 <= f.min() and f.max() < len(v)
    assert m.shape == (len(f),) and 0 <= m.min() and m.max() < len(sc.materials)
    assert 1 <= len(sc.lights) <= 8 and sc.name and "/" not in sc.name and ".." not in sc.name
    for li in sc.lights:
        assert np.isfinite(li.position).all() and np.isfinite(li.intensity).all() and (li.intensity >= 0).all()
    for mat in sc.materials:
        assert ((0 <= mat.color) & (mat.color <= 1)).all() and mat.kind in ("diffuse", "mirror", "glass")
        assert all(math.isfinite(x) for x in (mat.specular, mat.shininess, mat.reflectivity, mat.ior))
    assert not v.flags.writeable and not f.flags.writeable


@contextmanager
def no_hang(seconds: int = 20):
    """Turn a hang into a failure: SIGALRM raises in the main thread."""

    def fire(*_):
        raise TimeoutError(f"still loading after {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def load_or_refuse(loader, path: Path) -> str:
    """'loaded' or 'refused'; any other exception propagates and fails the test."""
    with no_hang():
        try:
            result = loader(path)
        except SceneError:
            return "refused"
    if isinstance(result, Scene):
        assert_valid(result)
    else:
        v, f = result
        assert v.dtype == np.float32 and np.isfinite(v).all() and f.dtype == np.int32
        assert f.shape[1] == 3 and len(f) >= 1 and 0 <= f.min() and f.max() < len(v)
    return "loaded"


# -------------------------------------------------------------- descriptors
def dump_toml(doc: dict) -> str:
    """A TOML writer for descriptor-shaped documents (scalars, tables, arrays of tables, one nesting level)."""
    scalars = {k: v for k, v in doc.items() if not isinstance(v, dict) and not _is_table_array(v)}
    lines = [f"{_key(k)} = {_value(v)}" for k, v in scalars.items()]
    for k, v in doc.items():
        if isinstance(v, dict):
            inner = {a: b for a, b in v.items() if not isinstance(b, dict)}
            lines += ["", f"[{_key(k)}]"] + [f"{_key(a)} = {_value(b)}" for a, b in inner.items()]
            for a, b in v.items():
                if isinstance(b, dict):
                    lines += ["", f"[{_key(k)}.{_key(a)}]"] + [f"{_key(x)} = {_value(y)}" for x, y in b.items()]
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{_key(k)}]]"] + [f"{_key(a)} = {_value(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() and k.isascii() else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(a)} = {_value(b)}" for a, b in v.items()) + "}"
    raise TypeError(type(v))


NUMBERS = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e39, -1e39, 1e300, 1e13, 1e-13, 0.5, 1.0, 1.5, 180.0, 200.0]),
)
TOML_VALUES = st.recursive(
    st.one_of(NUMBERS, st.booleans(), st.text(max_size=12), st.sampled_from(["../../x", "/abs", "", "a\nb", "glass"])),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text("abcxyz", min_size=1, max_size=4), inner, max_size=3)),
    max_leaves=8,
)
VEC3 = st.lists(NUMBERS, min_size=3, max_size=3)


def _paths(doc: dict) -> list[tuple]:
    """Every (container, key) of a document down to the leaves."""
    out = []

    def walk(node):
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in items:
            out.append((node, k))
            if isinstance(v, (dict, list)):
                walk(v)

    walk(doc)
    return out


@st.composite
def mutated_descriptor(draw, name: str) -> str:
    text = (scene_dir() / f"{name}.toml").read_text()
    if draw(st.booleans()):  # text-level: a few edits of the file's characters
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(text)))
            j = min(len(text), i + draw(st.integers(0, 40)))
            op = draw(st.sampled_from(["delete", "insert", "replace", "cut"]))
            junk = draw(st.text(max_size=10))
            text = {"delete": text[:i] + text[j:], "insert": text[:i] + junk + text[i:],
                    "replace": text[:i] + junk + text[j:], "cut": text[:i]}[op]  # fmt: skip
        return text
    doc = tomllib.loads(text)
    for _ in range(draw(st.integers(1, 3))):  # structural: replace, drop, add or misspell a key
        node, key = draw(st.sampled_from(_paths(doc)))
        op = draw(st.sampled_from(["replace", "replace_vec", "drop", "add", "rename"]))
        if op == "replace":
            node[key] = draw(TOML_VALUES)
        elif op == "replace_vec":
            node[key] = draw(VEC3)
        elif op == "drop":
            del node[key]
        elif op == "add" and isinstance(node, dict):
            node[draw(st.sampled_from(["colour", "extra", "fov", "radius", "kind"]))] = draw(TOML_VALUES)
        elif op == "add":
            node.append(draw(TOML_VALUES))
        elif isinstance(node, dict) and isinstance(key, str):
            node[key + draw(st.sampled_from(["s", "_", "x"]))] = node.pop(key)
    return dump_toml(doc)


@pytest.fixture(scope="module")
def cached_meshes():
    """The descriptor tests mutate descriptors, not meshes: read each mesh once (Scene copies the arrays)."""
    real = wtrace.scene.descriptor.load_mesh
    cached = functools.lru_cache(maxsize=None)(lambda p: real(p))
    wtrace.scene.descriptor.load_mesh = cached
    yield
    wtrace.scene.descriptor.load_mesh = real


@pytest.mark.parametrize("name", NAMES)
def test_mutated_descriptor_gives_scene_error_or_a_valid_scene(name, cached_meshes, tmp_path_factory) -> None:
    folder = tmp_path_factory.mktemp(name)
    (folder / f"{name}.ply").symlink_to(scene_dir() / f"{name}.ply")
    outcomes = []

    @settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(text=mutated_descriptor(name))
    def check(text: str) -> None:
        p = folder / "mutant.toml"
        p.write_text(text, encoding="utf-8", errors="surrogatepass")
        outcomes.append(load_or_refuse(load_scene, p))

    check()
    assert "refused" in outcomes  # the mutations do reach the checks


# ------------------------------------------------------------------- meshes
def mini_meshes(name: str, triangles: int = 60) -> dict[str, bytes]:
    """The bundled PLY's header and format with its first triangles; the same as ASCII PLY and as OBJ."""
    data = (scene_dir() / f"{name}.ply").read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii")
    v, f = load_mesh(scene_dir() / f"{name}.ply")
    f = f[:triangles]
    used, f = np.unique(f, return_inverse=True)
    v, f = v[used].astype("<f4"), f.reshape(-1, 3).astype("<i4")
    lines = [ln for ln in header.splitlines()]
    fix = {"element vertex": len(v), "element face": len(f)}
    lines = [next((f"{k} {n}" for k, n in fix.items() if ln.startswith(k)), ln) for ln in lines]
    assert lines[1] == "format binary_little_endian 1.0" and lines[-2] == "property list uchar int vertex_indices"
    head = "\n".join(lines) + "\n"
    rows = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
    rows["n"], rows["i"] = 3, f
    binary = head.encode() + v.tobytes() + rows.tobytes()
    ascii_head = head.replace("binary_little_endian", "ascii")
    body = [" ".join(f"{c:.9g}" for c in p) for p in v] + ["3 " + " ".join(map(str, t)) for t in f]
    obj = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v] + ["f " + " ".join(str(i + 1) for i in t) for t in f]
    return {
        "bin.ply": binary,
        "ascii.ply": (ascii_head + "\n".join(body) + "\n").encode(),
        "mesh.obj": ("\n".join(obj) + "\n").encode(),
    }


@functools.lru_cache(maxsize=None)
def _minis(name: str) -> dict[str, bytes]:
    return mini_meshes(name)


@st.composite
def mutated_mesh(draw, name: str) -> tuple[str, bytes]:
    kind, data = draw(st.sampled_from(sorted(_minis(name).items())))
    if draw(st.booleans()) and kind.endswith(".ply"):  # header: one line's number or word changed, or dropped
        end = data.index(b"end_header")
        lines = data[:end].split(b"\n")
        k = draw(st.integers(0, len(lines) - 1))
        words = lines[k].split()
        choice = draw(st.sampled_from(["number", "word", "drop"]))
        if choice == "number" and words:
            words[-1] = str(draw(st.sampled_from([0, 1, 2, 3, 999, 10**6, 2**31, 10**18, -1]))).encode()
        elif choice == "word" and words:
            words[draw(st.integers(0, len(words) - 1))] = draw(
                st.sampled_from([b"float", b"double", b"uchar", b"list", b"int", b"face", b"x", b""]))
        else:
            words = []
        lines[k] = b" ".join(words)
        return kind, b"\n".join(lines) + data[end:]
    for _ in range(draw(st.integers(1, 3))):  # body: bytes inserted, deleted, replaced, or the file cut
        i = draw(st.integers(0, len(data)))
        j = min(len(data), i + draw(st.integers(0, 16)))
        junk = draw(st.binary(max_size=8))
        op = draw(st.sampled_from(["delete", "insert", "replace", "cut"]))
        data = {"delete": data[:i] + data[j:], "insert": data[:i] + junk + data[i:],
                "replace": data[:i] + junk + data[j:], "cut": data[:i]}[op]  # fmt: skip
    return kind, data


@pytest.mark.parametrize("name", NAMES)
def test_mutated_mesh_gives_scene_error_or_a_valid_mesh(name, tmp_path_factory) -> None:
    folder = tmp_path_factory.mktemp(name)
    for kind, data in _minis(name).items():  # the unmutated miniatures load
        (folder / kind).write_bytes(data)
        assert load_or_refuse(load_scene, folder / kind) == "loaded", kind
    outcomes = []

    @settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(case=mutated_mesh(name))
    def check(case: tuple[str, bytes]) -> None:
        kind, data = case
        p = folder / f"mutant.{kind}"
        p.write_bytes(data)
        outcomes.append(load_or_refuse(load_scene, p))

    check()
    assert "refused" in outcomes


_CHILD = """
import sys, numpy as np
sys.path.insert(0, {here!r})
from test_properties_scene import _minis, load_or_refuse
from wtrace.scene import load_scene
rng = np.random.default_rng({seed})
counts = {{"loaded": 0, "refused": 0}}
for name in {names!r}:
    for kind, data in sorted(_minis(name).items()):
        for _ in range({per}):
            b = bytearray(data)
            for _ in range(int(rng.integers(1, 6))):
                i = int(rng.integers(0, len(b)))
                b[i] = int(rng.integers(0, 256))
            if rng.random() < 0.3:
                b = b[: int(rng.integers(0, len(b)))]
            p = {tmp!r} + "/m." + kind
            open(p, "wb").write(bytes(b))
            counts[load_or_refuse(load_scene, __import__("pathlib").Path(p))] += 1
print("outcomes", counts["loaded"], counts["refused"])
"""


def test_random_byte_flips_never_crash_the_process(tmp_path: Path) -> None:
    """Byte flips anywhere in every miniature, in a child process: a segfault or hang fails here, not the suite."""
    code = _CHILD.format(here=str(HERE), seed=20261214, names=NAMES, per=12, tmp=str(tmp_path))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, f"child died ({res.returncode}):\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    loaded, refused = (int(x) for x in res.stdout.split("outcomes")[-1].split())
    assert loaded + refused == len(NAMES) * 3 * 12 and refused > 0
