"""Trees and scenes travel: pickle, ``copy.deepcopy`` and a Dask worker, at any time, read-only on arrival.

The oracle is the original object: a copy must answer every query exactly as
the original does (hits and counters), whatever the original had cached
(device arrays, the 4-wide tree, the padded boxes) when it was copied.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import wtrace
from wtrace.accel.device import bvh_arrays, leaf_ranges, wide_arrays

COPIES = {
    "pickle": lambda x: pickle.loads(pickle.dumps(x)),
    "pickle5": lambda x: pickle.loads(pickle.dumps(x, protocol=5)),
    "deepcopy": copy.deepcopy,
}


def hits_tuple(h) -> tuple:
    return (h.t, h.triangle, h.u, h.v, h.nodes, h.leaves, h.tests)


def assert_same_hits(a, b) -> None:
    for x, y in zip(hits_tuple(a), hits_tuple(b)):
        np.testing.assert_array_equal(x, y)


def arrays_of(obj) -> dict[str, np.ndarray]:
    return {k: v for k, v in vars(obj).items() if isinstance(v, np.ndarray)}


def assert_read_only(obj) -> None:
    arrays = arrays_of(obj)
    assert arrays, "no arrays to check"
    for name, arr in arrays.items():
        assert not arr.flags.writeable, f"{type(obj).__name__}.{name} came back writeable"
        with pytest.raises(ValueError):
            arr.reshape(-1)[:1] = 0


@pytest.fixture(scope="module")
def bunny(bundled_scene):
    scene = bundled_scene("bunny")
    origins, dirs = scene.camera.rays(24, 24)
    return scene, origins, dirs


def traced_bvh(scene, origins, dirs):
    """A tree with every device cache filled: binary, wide, padded boxes, leaf ranges."""
    bvh = wtrace.build_bvh(scene.vertices, scene.faces)
    wtrace.trace(bvh, origins, dirs)
    wtrace.trace(bvh, origins, dirs, optimizations="pet,wide")
    leaf_ranges(bvh)
    assert len(bvh._device_cache) >= 4
    return bvh


@pytest.mark.parametrize("how", COPIES)
def test_a_traced_bvh_copies_and_answers_like_the_original(bunny, how):
    scene, origins, dirs = bunny
    bvh = traced_bvh(scene, origins, dirs)
    twin = COPIES[how](bvh)
    assert twin._device_cache == {} and twin._device_cache is not bvh._device_cache
    assert_read_only(twin)
    assert_read_only(bvh)  # the original is untouched
    for opts in ("pet", "pet,wide", "none"):
        assert_same_hits(wtrace.trace(twin, origins, dirs, optimizations=opts),
                         wtrace.trace(bvh, origins, dirs, optimizations=opts))
    assert twin.stats() == bvh.stats()
    twin.validate()
    # The copy has its own device arrays, not the original's.
    assert bvh_arrays(twin) is not bvh_arrays(bvh) and wide_arrays(twin) is not wide_arrays(bvh)


@pytest.mark.parametrize("how", COPIES)
def test_a_traced_scene_copies_and_answers_like_the_original(bunny, how):
    scene = copy.deepcopy(bunny[0])  # a private scene, so the session's shared one keeps no state of ours
    before = wtrace.coherence_map(scene, 20, 12, order="hilbert")
    assert scene.__dict__.get("_bvh") is not None and scene._bvh._device_cache
    twin = COPIES[how](scene)
    assert twin._bvh._device_cache == {}
    for obj in (twin, twin._bvh, *twin.lights, *twin.materials):
        assert_read_only(obj)
    after = wtrace.coherence_map(twin, 20, 12, order="hilbert")
    for key in ("same", "triangle", "nodes", "leaves", "tests", "t"):
        np.testing.assert_array_equal(getattr(after, key), getattr(before, key))
    # The copy is as immutable as the original.
    with pytest.raises(dataclasses.FrozenInstanceError, match="make a new scene"):
        twin.vertices = twin.vertices * 2


@pytest.mark.parametrize("how", COPIES)
def test_an_untraced_bvh_copies_too(bunny, how):
    scene, origins, dirs = bunny
    bvh = wtrace.build_bvh(scene.vertices, scene.faces, leaf_size=2, bins=8)
    twin = COPIES[how](bvh)
    assert twin.config == bvh.config
    assert_read_only(twin)
    assert_same_hits(wtrace.trace(twin, origins, dirs), wtrace.trace(bvh, origins, dirs))


@settings(max_examples=15)
@given(seed=st.integers(0, 2**32 - 1), n_tri=st.integers(1, 40), traced=st.sampled_from(["no", "binary", "wide"]),
       how=st.sampled_from(sorted(COPIES)))
def test_any_tree_in_any_state_copies_exactly(seed, n_tri, traced, how):
    rng = np.random.default_rng(seed)
    verts = rng.normal(size=(3 * n_tri, 3)).astype(np.float32)
    faces = rng.permutation(3 * n_tri).reshape(n_tri, 3)
    origins = rng.normal(size=(64, 3)).astype(np.float32) * 3
    dirs = (-origins + rng.normal(size=(64, 3))).astype(np.float32)
    bvh = wtrace.build_bvh(verts, faces, leaf_size=2)
    if traced != "no":
        wtrace.trace(bvh, origins, dirs, optimizations="pet,wide" if traced == "wide" else "pet")
    twin = COPIES[how](bvh)
    assert_read_only(twin)
    for name, arr in arrays_of(bvh).items():
        np.testing.assert_array_equal(getattr(twin, name), arr)
    assert_same_hits(wtrace.trace(twin, origins, dirs, optimizations="pet,wide"),
                     wtrace.trace(bvh, origins, dirs, optimizations="pet,wide"))


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as c:
        yield c


def test_a_dask_worker_receives_a_traced_tree_and_scene(bunny, client):
    """A separate worker process gets both objects through Dask's serialisation and answers as here."""
    scene, origins, dirs = bunny
    bvh = traced_bvh(scene, origins, dirs)
    scene = copy.deepcopy(scene)
    here = wtrace.coherence_map(scene, 16, 16)
    [remote_bvh, remote_scene] = client.scatter([bvh, scene])
    hits = client.submit(wtrace.trace, remote_bvh, origins, dirs, optimizations="pet,wide").result()
    assert_same_hits(hits, wtrace.trace(bvh, origins, dirs, optimizations="pet,wide"))
    there = client.submit(wtrace.coherence_map, remote_scene, 16, 16).result()
    for key in ("same", "triangle", "nodes", "leaves", "tests", "t"):
        np.testing.assert_array_equal(getattr(there, key), getattr(here, key))
    writeable = client.submit(lambda b, s: [a.flags.writeable for o in (b, s) for a in vars(o).values()
                                            if hasattr(a, "flags")], remote_bvh, remote_scene).result()
    assert writeable and not any(writeable)
    # And back: the worker's traced tree returns to this process.
    back = client.submit(lambda b, o, d: (__import__("wtrace").trace(b, o, d), b)[1], remote_bvh, origins,
                         dirs).result()
    assert_read_only(back)
    assert_same_hits(wtrace.trace(back, origins, dirs), wtrace.trace(bvh, origins, dirs))
