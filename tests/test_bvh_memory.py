"""``Bvh.nbytes``: the bytes a tree holds, host and device, each byte counted once (and shown by ``wtrace info``)."""

from __future__ import annotations

import json
import pickle
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import warp as wp

import wtrace
from wtrace.app.cli import main
from wtrace.accel.device import bvh_arrays, node_boxes, wide_arrays
from wtrace.kernels.types import BvhArrays
from wtrace.base.memory import held_bytes

HOST_FIELDS = ("node_link", "child_box", "root_box", "prim_idx", "vertices", "faces")  # what a tree stores


def mesh(n: int = 300, seed: int = 1):
    rng = np.random.default_rng(seed)
    v = (rng.random((n, 1, 3)) * 10 + rng.normal(scale=0.3, size=(n, 3, 3))).reshape(-1, 3)
    return v.astype(np.float32), np.arange(3 * n).reshape(n, 3)


def host_bytes(bvh) -> int:
    return sum(getattr(bvh, k).nbytes for k in HOST_FIELDS)


def test_held_bytes_counts_shared_memory_once():
    a = np.zeros(100)
    assert held_bytes(a) == 800
    assert held_bytes(a, a[10:20], a.reshape(10, 10)) == 800  # views of it add nothing
    assert held_bytes(a, np.zeros(3)) == 824
    assert held_bytes(a, wp.array(a, dtype=wp.float64, device="cpu", copy=False)) == 800  # Warp wrapping it
    assert held_bytes(a, wp.array(a, dtype=wp.float64, device="cpu")) == 1600  # a Warp copy
    assert held_bytes({"x": [a, (a[:50], {"y": a[50:]})]}) == 800  # nested containers
    assert held_bytes(np.zeros(0), None, 3, "text") == 0


def test_nbytes_of_an_untraced_tree_is_its_arrays():
    bvh = wtrace.build_bvh(*mesh())
    assert bvh.nbytes == host_bytes(bvh)
    n, v, f = bvh.node_count_total, *mesh()
    assert bvh.nbytes == (8 + 48) * n + 24 + 4 * len(bvh.prim_idx) + v.nbytes + 3 * 4 * len(f)  # nodes stored once
    bvh.node_lo, bvh.node_first, bvh.stats()  # the per-node views are made on access, not kept
    assert bvh.nbytes == host_bytes(bvh)


def test_nbytes_grows_by_the_traversal_arrays_and_copies_travel_without_them():
    v, f = mesh()
    bvh = wtrace.build_bvh(v, f)
    host = bvh.nbytes
    s = bvh_arrays(bvh)
    device = [getattr(s, name) for name in BvhArrays.vars if isinstance(getattr(s, name), wp.array)]
    assert len(device) == 6
    # The three per-slot vertex arrays are new memory in the kernels' layout; the rest may share the host arrays.
    tri = 3 * len(bvh.prim_idx) * 12
    assert host + tri <= bvh.nbytes <= host + sum(a.capacity for a in device) + 2 * bvh.node_lo.nbytes
    before = bvh.nbytes
    node_boxes(bvh)
    wide_arrays(bvh)
    assert bvh.nbytes > before
    assert pickle.loads(pickle.dumps(bvh)).nbytes == host


def test_info_shows_the_tree_bytes(capsys):
    assert main(["info", "bunny"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("BVH memory"))
    mib = [float(x) for x in re.findall(r"([\d.]+) MiB", line)]
    per_tri = [int(x) for x in re.findall(r"(\d+) B per triangle", line)]
    bvh = wtrace.build_bvh(*(lambda s: (s.vertices, s.faces))(wtrace.load_scene("bunny")))
    assert abs(mib[0] - bvh.nbytes / 2**20) < 0.06
    assert abs(per_tri[0] - bvh.nbytes / bvh.triangle_count) <= 1
    bvh_arrays(bvh)
    assert abs(mib[1] - bvh.nbytes / 2**20) < 0.06 and mib[1] > mib[0]
    assert abs(per_tri[1] - bvh.nbytes / bvh.triangle_count) <= 1


def test_cpu_traversal_arrays_are_one_copy():
    """On the CPU the Warp arrays wrap host memory: the tree grows by exactly the arrays in the kernels' layout."""
    bvh = wtrace.build_bvh(*mesh(500, seed=3))
    host = bvh.nbytes
    s = bvh_arrays(bvh)
    for name, field in (("prim_id", "prim_idx"), ("node_link", "node_link"), ("child_box", "child_box")):
        assert getattr(s, name).ptr == getattr(bvh, field).ctypes.data, f"{name} is a copy"
    p, n = len(bvh.prim_idx), bvh.node_count_total
    assert bvh.nbytes == host + 3 * 12 * p  # only the per-slot vertices are new
    lo, hi = node_boxes(bvh)
    assert bvh.nbytes == host + 3 * 12 * p + 24 * n  # padded boxes, held once (numpy + Warp)
    assert bvh_arrays(bvh) is s  # made once


def test_read_only_arrays_are_shared_and_writeable_ones_copied():
    scene = wtrace.load_scene("office")
    bvh = wtrace.build_bvh(scene.vertices, scene.faces)
    assert np.shares_memory(bvh.vertices, scene.vertices) and np.shares_memory(bvh.faces, scene.faces)
    v, f = mesh(50)
    view = v[:]
    view.flags.writeable = False  # read-only, but its base is not: must be copied
    for verts in (v, view):
        b = wtrace.build_bvh(verts, f)
        kept = v.copy()
        assert not np.shares_memory(b.vertices, v) and not b.vertices.flags.writeable
        assert v.flags.writeable and f.flags.writeable  # the caller's arrays keep their flags
        origins, dirs = np.full((10, 3), 5, np.float32), v[:10] - 5
        before = wtrace.trace(b, origins, dirs)
        v[:] += 1  # the caller edits their mesh: the tree does not change
        after = wtrace.trace(b, origins, dirs)
        np.testing.assert_array_equal(before.triangle, after.triangle)
        np.testing.assert_array_equal(b.vertices, kept)
    b = wtrace.build_bvh(v.astype(np.float64), f.astype(np.int64))  # cast copies are kept, not copied again
    for arr in (b.vertices, b.faces):  # a view of the cast itself, so that writeable cannot be turned back on
        assert not arr.flags.writeable and arr.base is not None and arr.base.base is None


def test_depths_walk_level_by_level_and_refuse_a_cycle():
    """``depths`` (run by every trace's depth check) holds one level at a time; a cyclic hand-made tree is refused."""
    from wtrace.accel.bvh import BvhError

    bvh = wtrace.build_bvh(*mesh(400, seed=5))
    d = bvh.depths()
    interior = np.flatnonzero(bvh.node_count == 0)
    assert d[0] == 0 and np.all(d[interior + 1] == d[interior] + 1)
    assert np.all(d[bvh.node_first[interior]] == d[interior] + 1)
    v, f = mesh(2)
    lo, hi = np.zeros((4, 3)), np.ones((4, 3))
    cyclic = wtrace.Bvh(lo, hi, np.array([2, 0, 0, 1]), np.array([0, 1, 0, 1]), np.arange(2), v, f, wtrace.BuildConfig())
    with pytest.raises(BvhError, match="not a tree"):
        cyclic.depths()


@pytest.mark.parametrize("threads", [1, 2])
def test_the_process_grows_by_what_the_tree_holds(threads):
    """In a fresh process: build + upload + first trace grow the process by about ``Bvh.nbytes`` (less the shared mesh).

    The builder's temporaries are gone (back to the OS) once the tree is made,
    with one thread or with stitched parallel subtrees alike.
    """
    code = textwrap.dedent(f"""
        import gc, json, wtrace, wtrace.accel.bvh
        from wtrace.base.memory import process_memory, reset_peak
        wtrace.accel.bvh.PARALLEL_BUILD_MIN = 20_000  # many stitched subtrees on 2 threads
        scene = wtrace.load_scene("conference")
        o, d = scene.camera.rays(64, 64)
        wtrace.trace(wtrace.build_bvh(scene.vertices, scene.faces[:500], threads={threads}), o, d)  # kernels loaded
        import warp as wp
        from wtrace.base.limits import WIDE_STACK_SIZE, WIDE_STACK_SMALL
        from wtrace.kernels.batch import trace_kernel
        for stack in (WIDE_STACK_SMALL, WIDE_STACK_SIZE):  # both stack variants (a cold cache compiles them)
            wp.load_module(trace_kernel(True, stack=stack).module, device="cpu")
        gc.collect()
        reset_peak()
        base = process_memory()["rss"]
        bvh = wtrace.build_bvh(scene.vertices, scene.faces, threads={threads})
        wtrace.trace(bvh, o, d)
        now = process_memory()
        kept = bvh.nbytes - scene.vertices.nbytes - scene.faces.nbytes  # the tree shares the scene's mesh
        print(json.dumps([now["rss"] - base, now["peak"] - base, kept, len(scene.faces)]))
    """)
    # A first process fills the kernel cache: compiling in the measuring process would leave the compiler's
    # freed memory for the tree to reuse (a cold cache measured 85 B/tri grown for a tree of 108.5).
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    grown, peak, kept, tris = json.loads(out.stdout.strip().splitlines()[-1])
    assert 0.9 * kept <= grown <= 1.15 * kept + 2**21, f"grew {grown / tris:.1f} B/tri, the tree keeps {kept / tris:.1f}"
    assert peak <= 1.3 * kept + 2**21, f"peak {peak / tris:.1f} B/tri"
    assert kept / tris < 120  # both trees: the binary one and the 8-wide one trace() walks (issue 31's bound)


def test_release_unwritten_keeps_the_front_and_drops_the_rest():
    """The builder hands back a node buffer's never-written tail: the front's bytes stay, whole pages after it read 0."""
    import mmap as _mmap

    from wtrace.base.memory import release_unwritten

    a = np.empty((3 << 20) // 4, np.float32)  # 3 MiB: numpy backs it with huge pages where it can
    a[:] = 7.0
    front = 100_003  # not a page multiple: the page holding its end is kept whole
    release_unwritten(a, front * 4)
    np.testing.assert_array_equal(a[:front], 7.0)
    if sys.platform.startswith("linux") and hasattr(_mmap, "MADV_DONTNEED"):
        first_dropped = -(-(a.ctypes.data + front * 4) // _mmap.PAGESIZE) * _mmap.PAGESIZE
        k = (first_dropped - a.ctypes.data) // 4
        np.testing.assert_array_equal(a[front:k], 7.0)  # the rest of the page holding the front's end
        last = (a.ctypes.data + a.nbytes) // _mmap.PAGESIZE * _mmap.PAGESIZE
        np.testing.assert_array_equal(a[k:(last - a.ctypes.data) // 4], 0.0)  # whole pages past it: given back
