"""Native Embree 4 through ctypes (wtrace.bench.native_embree), checked against float64 brute force.

The peer exists to time Embree's default build; these tests make sure the scene
it times is the mesh (closest hits and occlusion as an independent float64
oracle finds them), so a wrong binding (enum, buffer layout, ray struct) fails.
"""

from __future__ import annotations

import numpy as np
import pytest

import wtrace
from wtrace.bench.native_embree import NativeEmbreePeer, build_times, library_path, native_embree_available

import oracles as O

pytestmark = pytest.mark.skipif(
    not native_embree_available(), reason="native Embree 4 not found (embreex.libs/libembree4*.so* of the embreex wheel)"
)

N_RANDOM = 300
CAMERA = (16, 16)


@pytest.fixture(scope="module")
def bunny():
    """Bunny vertices, faces, a mix of random and camera rays, their float64 brute-force closest hits, clear rays.

    A clear ray (``oracles.brute_force_all``) decides no triangle near its edges and has no two hits within a
    tiny relative distance, so a float32 tracer must name the same triangle.  The others are rays aimed at a
    vertex or an edge (``random_rays`` aims a third of its outside rays there): Embree's default build is not
    robust (watertight), so such a ray may slip between the triangles that share the vertex or edge.
    """
    sc = wtrace.load_scene("bunny")
    v, f = sc.vertices, sc.faces
    ro, rd = O.random_rays(v, f, N_RANDOM, np.random.default_rng(22))
    co, cd = sc.camera.rays(*CAMERA)
    o = np.concatenate([ro, np.asarray(co, np.float32)])
    d = np.concatenate([rd, np.asarray(cd, np.float32)])
    ref_t, ref_id = O.brute_force(v, f, o, d)
    _, clear = O.brute_force_all(v, f, o, d)
    return v, f, o, d, ref_t, ref_id, clear


def test_library_is_the_one_the_embreex_wheel_ships():
    path = library_path()
    assert path is not None and "embreex.libs" in path and "libembree4" in path


@pytest.mark.parametrize("threads", [1, None])
def test_closest_hits_match_brute_force(bunny, threads):
    v, f, o, d, ref_t, ref_id, clear = bunny
    peer = NativeEmbreePeer(v, f, threads=threads)
    t, face = peer.closest(o, d)
    peer.close()
    assert t.dtype == np.float32 and face.dtype == np.int32 and t.shape == face.shape == (len(o),)
    assert np.all(np.isinf(t[face < 0])) and np.all(np.isfinite(t[face >= 0]))
    assert clear.mean() > 0.7 and (ref_id[clear] >= 0).mean() > 0.25  # most rays are clear, many of them hit
    wrong = np.flatnonzero(clear & (face != ref_id))
    assert len(wrong) == 0, f"{len(wrong)} clear rays name another triangle, first {wrong[:5].tolist()}"
    hit = clear & (ref_id >= 0)
    np.testing.assert_allclose(t[hit], ref_t[hit], rtol=1e-5)
    assert np.mean(face == ref_id) > 0.97  # the unclear rays that differ are few


def test_occluded_matches_brute_force_within_tmax(bunny):
    v, f, o, d, ref_t, ref_id, clear = bunny
    rng = np.random.default_rng(5)
    # Per-ray tmax well before or after the nearest hit (never on it), and a miss's tmax far away.
    frac = rng.choice([0.5, 1.5], len(o))
    tmax = np.where(np.isfinite(ref_t), ref_t * frac, 1e30)
    peer = NativeEmbreePeer(v, f)
    got = peer.occluded(o, d, tmax)
    want = ref_t <= tmax  # the float64 closest hit is the first: blocked within tmax exactly when it is within
    assert got.dtype == bool and got.shape == (len(o),)
    assert np.array_equal(got[clear], want[clear])
    assert 0.1 < want[clear].mean() < 0.9  # both answers occur
    scalar = float(np.median(ref_t[np.isfinite(ref_t)]))  # one tmax for all: some blocked, some not
    got_s = peer.occluded(o, d, scalar)
    want_s = ref_t <= scalar
    assert np.array_equal(got_s[clear], want_s[clear]) and 0 < want_s[clear].mean() < 1
    peer.close()


def test_build_seconds_are_measured_and_close_is_idempotent():
    sc = wtrace.load_scene("bunny")
    peer = NativeEmbreePeer(sc.vertices, sc.faces, threads=2)
    assert peer.build_seconds > 0
    peer.close()
    peer.close()
    with pytest.raises(RuntimeError, match="closed"):
        peer.closest(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))
    times = build_times(sc.vertices, sc.faces, 2, threads=1)
    assert len(times) == 2 and all(s > 0 for s in times)


@pytest.mark.parametrize("threads", [0, -1, True, 2.5, "2"])
def test_bad_threads_is_a_one_line_value_error(threads):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    with pytest.raises(ValueError, match="threads must be an int >= 1 or None") as err:
        NativeEmbreePeer(v, np.array([[0, 1, 2]], np.int32), threads=threads)
    assert "\n" not in str(err.value)


def test_faces_out_of_range_are_refused():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    with pytest.raises(ValueError, match="faces index vertices 0..2"):
        NativeEmbreePeer(v, np.array([[0, 1, 3]], np.int32))


def test_one_triangle_hit_and_miss_by_hand():
    # A unit right triangle in z = 0: a ray down the z axis through (0.25, 0.25) hits it at t = 2; one at x = 2 misses.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    peer = NativeEmbreePeer(v, np.array([[0, 1, 2]], np.int32), threads=1)
    o = np.array([[0.25, 0.25, 2.0], [2.0, 2.0, 2.0]], np.float32)
    d = np.array([[0, 0, -1], [0, 0, -1]], np.float32)
    t, face = peer.closest(o, d)
    assert face.tolist() == [0, -1] and t[0] == pytest.approx(2.0) and np.isinf(t[1])
    assert peer.occluded(o, d, 3.0).tolist() == [True, False]
    assert peer.occluded(o, d, 1.0).tolist() == [False, False]
    peer.close()
