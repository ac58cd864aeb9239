"""Rays as Dask arrays: the same answers as ``trace`` and the engine, bit for bit, on every scheduler.

The oracle is the numpy query in this process (itself held to Embree and the
float64 brute force elsewhere): every field, counters included, must be equal
for every chunking, on the local scheduler, a ``LocalCluster`` of worker
processes and an external ``dask scheduler`` with ``dask worker`` processes.
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

da = pytest.importorskip("dask.array")
distributed = pytest.importorskip("distributed")

import wtrace  # noqa: E402
import wtrace.dask  # noqa: E402
from wtrace.base import cluster as wcluster  # noqa: E402
from wtrace.tracing import on_dask  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
FIELDS = ("t", "triangle", "u", "v", "nodes", "leaves", "tests")


@pytest.fixture(scope="module")
def bunny(bundled_scene):
    scene = bundled_scene("bunny")
    bvh = wtrace.build_bvh(scene.vertices, scene.faces)
    o, d = scene.camera.rays(20, 20)
    rng = np.random.default_rng(7)
    lo, hi = bvh.root_box
    o2 = rng.uniform(lo, hi, size=(200, 3)).astype(np.float32)  # random rays from inside the box, all ways
    d2 = rng.normal(size=(200, 3)).astype(np.float32)
    o, d = np.vstack([o, o2]), np.vstack([d, d2])
    o[3], d[5], d[9] = np.nan, 0.0, [np.inf, 0, 0]  # bad rays: a documented miss, never a failed task
    return bvh, o, d


def assert_same(hits, ref) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(hits, name), getattr(ref, name), err_msg=name)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as c:
        yield c


@pytest.mark.parametrize("chunks", [1, 77, "one"])
@pytest.mark.parametrize("kw", [dict(), dict(any_hit=True), dict(optimizations="none"),
                                dict(optimizations="pet,wide", tmin=0.1, tmax=3.0)])
def test_every_chunking_equals_trace(bunny, chunks, kw):
    bvh, o, d = bunny
    if chunks == 1:
        o, d = o[:40], d[:40]  # one row per chunk: a few dozen tasks
    rows = len(o) if chunks == "one" else chunks
    ref = wtrace.trace(bvh, o, d, **kw)
    hits = on_dask.trace(bvh, da.from_array(o, chunks=(rows, 3)), da.from_array(d, chunks=(rows, 3)), **kw)
    assert isinstance(hits.t, da.Array) and len(hits.t.chunks[0]) == -(-len(o) // rows)
    assert_same(hits.compute(progress=False), ref)
    assert ref.triangle[3] == ref.triangle[5] == -1 and np.isinf(ref.t[9])  # the bad rays missed


def test_numpy_rays_and_per_ray_intervals_of_either_kind(bunny):
    bvh, o, d = bunny
    rng = np.random.default_rng(1)
    tmax = rng.uniform(0.5, 4, len(o)).astype(np.float32)
    tmin = rng.uniform(0, 0.3, len(o)).astype(np.float32)
    ref = wtrace.trace(bvh, o, d, tmax, tmin=tmin, optimizations="pet,wide")
    hits = wtrace.dask.trace(bvh, o, d, tmax, tmin=da.from_array(tmin, chunks=50), chunk=64,
                             optimizations="pet,wide")
    assert hits.t.chunks[0][0] == 64
    assert_same(hits.compute(progress=False), ref)
    np.testing.assert_array_equal(hits.steps.compute(), ref.steps)
    np.testing.assert_array_equal(hits.hit.compute(), ref.hit)


def test_nothing_runs_until_computed_and_only_the_chunks_asked_for(bunny, monkeypatch):
    bvh, o, d = bunny
    calls = []
    real = on_dask.trace_numpy
    monkeypatch.setattr(on_dask, "trace_numpy", lambda *a, **k: calls.append(len(a[1])) or real(*a, **k))
    hits = on_dask.trace(bvh, o, d, chunk=100)
    assert calls == [] and "lazy" in repr(hits)
    np.testing.assert_array_equal(hits.triangle[:100].compute(), wtrace.trace(bvh, o[:100], d[:100]).triangle)
    assert calls == [100]  # one chunk traced, not the six


def test_bad_arguments_are_refused_before_any_graph(bunny):
    bvh, o, d = bunny
    with pytest.raises(ValueError, match="origins must have shape"):
        on_dask.trace(bvh, da.zeros((4, 2)), d[:4])
    with pytest.raises(ValueError, match="differ in shape"):
        on_dask.trace(bvh, o, d[:5])
    with pytest.raises(ValueError, match="tmax must be a scalar or have shape"):
        on_dask.trace(bvh, o, d, np.ones(3))
    with pytest.raises(ValueError, match="chunk must be a positive int"):
        on_dask.trace(bvh, o, d, chunk=0)
    with pytest.raises(TypeError, match="bvh must be a wtrace.Bvh"):
        on_dask.trace("tree", o, d)


def test_the_local_graph_holds_the_tree_once(bunny):
    bvh, o, d = bunny
    rays = np.repeat(o[:1], 1000, axis=0), np.repeat(d[:1], 1000, axis=0)
    graph = dict(on_dask.trace(bvh, *rays, chunk=1).t.__dask_graph__())
    tree = len(pickle.dumps(bvh))
    size = len(pickle.dumps(graph))
    assert tree < size < tree + 1000 * 2000, (tree, size)  # the tree once, then a small task per chunk


def test_missing_dask_is_one_line(bunny, monkeypatch):
    bvh, o, d = bunny
    for name in ("dask", "dask.array"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError) as info:
        on_dask.trace(bvh, o, d)
    assert str(info.value) == wcluster.DASK_MISSING and "pip install 'wtrace[dist]'" in str(info.value)
    monkeypatch.delitem(sys.modules, "wtrace.dask", raising=False)
    with pytest.raises(ImportError, match="pip install 'wtrace"):
        import wtrace.dask  # noqa: F401


def test_import_wtrace_imports_no_dask():
    code = "import sys, wtrace; print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))"
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(REPO)),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr[-2000:]


def test_progress_bar_when_asked_and_none_off_a_terminal(bunny, capsys):
    bvh, o, d = bunny
    on_dask.trace(bvh, o, d, chunk=100).compute(progress=True)
    assert "trace" in capsys.readouterr().err
    on_dask.trace(bvh, o, d, chunk=100).compute()  # auto: stderr is not a terminal here
    assert capsys.readouterr().err == ""


# ------------------------------------------------------------------ the engine
@pytest.fixture(scope="module")
def sphere():
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(0)
    o = rng.normal(size=(600, 3)) * 2
    d = -o + rng.normal(size=o.shape) * 0.5
    o[:4] = [0, 0, -3]  # through a vertex and along an axis: shared edges and vertices
    d[:4] = [[0, 0, 1], [0, 1e-9, 1], [1e-9, 0, 1], [0, 0, 0]]
    o[5], d[6] = np.nan, np.nan
    return wtrace.RayMeshIntersector(mesh), o, d


@pytest.mark.parametrize("rows", [1, 97, 600])
def test_engine_queries_on_dask_equal_the_numpy_ones(sphere, rows):
    import dask

    engine, o, d = sphere
    if rows == 1:
        o, d = o[:30], d[:30]
    do, dd = da.from_array(o, chunks=(rows, 3)), da.from_array(d, chunks=(rows, 3))
    first = engine.intersects_first(do, dd)
    assert isinstance(first, da.Array)
    np.testing.assert_array_equal(first.compute(), engine.intersects_first(o, d))
    np.testing.assert_array_equal(engine.intersects_any(do, dd).compute(), engine.intersects_any(o, d))
    for multiple in (True, False):
        got = dask.compute(*engine.intersects_location(do, dd, multiple_hits=multiple))
        for a, b in zip(got, engine.intersects_location(o, d, multiple_hits=multiple)):
            np.testing.assert_array_equal(a, b)
    assert engine.intersects_first(o, d)[5] == -1


# ------------------------------------------------------------------ worker processes
def test_a_local_cluster_gives_the_same_answers_and_ships_the_tree_once(bunny, cluster, sphere):
    bvh, o, d = bunny
    with distributed.Client(cluster) as client:
        client.run(_count_unpickles)
        rays = np.repeat(o, 2, axis=0), np.repeat(d, 2, axis=0)
        many = on_dask.trace(bvh, *rays, chunk=1, optimizations="pet,wide")  # 1,200 chunks, not computed
        assert len(many.t.chunks[0]) >= 1000
        graph = len(pickle.dumps(dict(many.t.__dask_graph__())))
        assert graph < len(pickle.dumps(bvh)) / 2, graph  # the tree is not in the graph: a key names it
        hits = on_dask.trace(bvh, *rays, chunk=50, optimizations="pet,wide")  # 24 chunks, computed
        assert_same(hits.compute(progress=False), wtrace.trace(bvh, *rays, optimizations="pet,wide"))
        unpickled = client.run(_unpickles)
        assert sorted(unpickled.values()) == [1, 1], unpickled  # each worker received the tree once
        hits = on_dask.trace(bvh, o, d, chunk=50)
        assert_same(hits.compute(progress=False), wtrace.trace(bvh, o, d))
        again = client.run(_unpickles)  # Dask's memory manager may drop spare copies between queries:
        assert all(again[a] - unpickled[a] <= 1 for a in again), again  # then at most one more per worker
    with distributed.Client(cluster) as client:  # another client of the same scheduler: the workers' copies serve
        assert_same(on_dask.trace(bvh, o, d, chunk=100).compute(progress=False), wtrace.trace(bvh, o, d))
        assert client.run(_unpickles) == again
        engine, so, sd = sphere
        first = engine.intersects_first(da.from_array(so, chunks=(100, 3)), da.from_array(sd, chunks=(100, 3)))
        np.testing.assert_array_equal(first.compute(), engine.intersects_first(so, sd))


def _count_unpickles() -> None:
    from wtrace.accel.bvh import Bvh

    counter = {"n": 0}
    original = Bvh.__setstate__

    def counting(self, state):
        counter["n"] += 1
        original(self, state)

    Bvh.__setstate__ = counting  # type: ignore[method-assign]
    Bvh._unpickles = counter  # type: ignore[attr-defined]


def _unpickles() -> int:
    from wtrace.accel.bvh import Bvh

    return Bvh._unpickles["n"]  # type: ignore[attr-defined]


def test_a_worker_killed_mid_run_loses_nothing(bunny, cluster):
    bvh, o, d = bunny
    rays = np.tile(o, (600, 1)), np.tile(d, (600, 1))
    ref = wtrace.trace(bvh, *rays)
    with distributed.Client(cluster) as client:
        pids = client.run(os.getpid)
        hits = on_dask.trace(bvh, *rays, chunk=2000)
        futures = client.compute(list(hits.triangle.to_delayed().ravel()))
        distributed.wait(futures, return_when="FIRST_COMPLETED")
        busy = [a for a, keys in client.processing().items() if keys and a in pids]
        os.kill(pids[busy[0] if busy else next(iter(pids))], signal.SIGKILL)
        finished = sum(f.status == "finished" for f in futures)
        assert finished < len(futures)  # killed mid-run
        np.testing.assert_array_equal(np.concatenate(client.gather(futures)), ref.triangle)
        client.wait_for_workers(2, timeout=60)  # the nanny restarts it, for the tests after


@pytest.mark.filterwarnings("ignore:Port 8787 is already in use")
def test_a_tree_too_big_for_a_worker_is_refused_before_any_task(bunny):
    bvh, o, d = bunny
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                  memory_limit="4MiB", silence_logs=50) as c, distributed.Client(c) as client:
        with pytest.raises(MemoryError) as info:
            on_dask.trace(bvh, o, d, client=client)
        tasks = client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))
    message = str(info.value)
    assert "\n" not in message and "needs about" in message and "memory limit of 4.0 MiB" in message, message
    assert tasks == 0  # nothing was scattered or submitted


def test_an_external_scheduler_and_workers_on_loopback(bunny, tmp_path):
    bvh, o, d = bunny
    dask_cli = str(Path(sys.executable).with_name("dask"))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([dask_cli, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        procs += [subprocess.Popen([dask_cli, "worker", "--scheduler-file", str(info), "--host", "127.0.0.1",
                                    "--nthreads", "1", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL) for _ in range(2)]
        with distributed.Client(scheduler_file=str(info), timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
            assert all(a.startswith("tcp://127.0.0.1:") for a in client.scheduler_info()["workers"])
            hits = on_dask.trace(bvh, o, d, chunk=60, any_hit=True, client=client)
            assert_same(hits.compute(progress=False, client=client), wtrace.trace(bvh, o, d, any_hit=True))
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


# ------------------------------------------------------------------ tiled coherence maps
COHERENCE_FIELDS = ("same", "triangle", "nodes", "leaves", "tests", "t")


def assert_same_map(got, ref) -> None:
    for name in COHERENCE_FIELDS:
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
    np.testing.assert_array_equal(got.order_xy, ref.order_xy)
    assert (got.count, got.hit_count, got.switches, got.strand) == (ref.count, ref.hit_count, ref.switches, ref.strand)


@pytest.mark.parametrize("order, strand, tile_rays, size", [
    ("hilbert", None, 1000, (64, 48)),  # one strand cut by every tile edge
    ("scanline", 64, 777, (64, 48)),  # tile edges inside strands and on them
    ("morton", 5, 5000, (64, 48)),  # one tile
    ("hilbert", 3, 1, (8, 6)),  # one pixel per tile
])
def test_tiled_coherence_map_equals_the_single_process_map(bundled_scene, order, strand, tile_rays, size):
    scene = bundled_scene("office")  # big triangles: neighbouring pixels share them
    ref = wtrace.coherence_map(scene, *size, order, strand)
    got = wtrace.dask.coherence_map(scene, *size, order, strand, tile_rays=tile_rays, progress=False)
    assert_same_map(got, ref)
    assert ref.count > 0 and ref.same[ref.triangle >= 0].any()


def test_tiled_coherence_map_on_worker_processes(bundled_scene, cluster, capsys):
    scene = bundled_scene("office")
    ref = wtrace.coherence_map(scene, 48, 40, "hilbert", optimizations="pet")
    with distributed.Client(cluster):
        got = wtrace.dask.coherence_map(scene, 48, 40, "hilbert", optimizations="pet", tile_rays=300,
                                        progress=True)
    assert_same_map(got, ref)
    err = capsys.readouterr().err  # the bar counts the 7 tiles as they finish on the cluster
    assert "coherence 48x40" in err and "7/7" in err, err
