"""``occ_keep``: which blocker the occluder cache keeps (the thesis's SET/OCC hypothesis).

Oracle: a hand-built scene with two occluder layers whose blockers are known for every shadow
ray from its pixel's side of two lines, and a numpy replay of the cache for the "closest" and
"light" policies.  Answers never depend on the policy.
"""

from __future__ import annotations

import numpy as np
import pytest

from wtrace.geometry.camera import Camera
from wtrace.scene import Light, Material, Scene, load_scene
from wtrace.study.shadow_coherence import shadow_coherence_map
from wtrace.tracing.shadows import trace_shadow_strands


def two_layer_scene() -> Scene:
    """A floor (z = 0) seen from z = 5; behind the camera two occluders shadow it from a light at z = 1000:
    triangle 2 at z = 10 (near the floor) covers x <= 0, triangle 3 at z = 20 (near the light) covers y <= 0."""
    v = np.array([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0],
                  [0, -100, 10], [0, 100, 10], [-100, 0, 10],
                  [-100, 0, 20], [100, 0, 20], [0, -100, 20]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [7, 8, 9]], np.int32)
    cam = Camera(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=15.0)
    return Scene(name="two_layers", vertices=v, faces=f, camera=cam,
                 lights=[Light(np.array([0.0, 0.0, 1000.0], np.float32), np.ones(3, np.float32))],
                 materials=[Material(name="m", kind="diffuse", color=np.full(3, 0.7, np.float32))],
                 material_ids=np.zeros(4, np.int32), mesh_triangles=4)


def replay(blockers: list[set[int]], keep: str) -> int:
    """OCC hits of a one-strand triangle cache that keeps the nearest (2) or farthest (3) blocker of a traversal."""
    cache, hits = -1, 0
    for b in blockers:
        if cache in b:
            hits += 1
        elif b:
            cache = min(b) if keep == "closest" else max(b)  # 2 lies nearer the floor, 3 nearer the light
        else:
            cache = -1
    return hits


@pytest.mark.parametrize("order", ["scanline", "hilbert"])
def test_two_layers_against_a_replay(order: str) -> None:
    sc = two_layer_scene()
    n = 16
    res = {k: shadow_coherence_map(sc, n, n, order, 0, occ_keep=k) for k in ("first", "closest", "light")}
    base = res["first"]
    assert base.rays == n * n
    # Pixel (col, row): x < 0 for col < n/2, y < 0 for row >= n/2 (rows run top-down); the nearly vertical
    # shadow rays keep those signs up to both layers.
    seq = base.sequence
    col, row = seq % n, seq // n
    blockers = [({2} if c < n // 2 else set()) | ({3} if r >= n // 2 else set()) for c, r in zip(col, row)]
    np.testing.assert_array_equal(base.blocked.reshape(-1)[seq], [bool(b) for b in blockers])
    for keep in ("closest", "light"):
        r = res[keep]
        np.testing.assert_array_equal(r.blocked, base.blocked)
        np.testing.assert_array_equal(r.occluder, base.occluder)  # the closest blocker, whatever is cached
        assert r.occ_hits == replay(blockers, keep), keep
        assert r.occ_keep == keep
    if order == "scanline":  # each row's run of doubly blocked rays ends where the far layer still blocks
        assert res["light"].occ_hits > res["closest"].occ_hits


def test_policies_keep_answers_and_default_on_a_bundled_scene() -> None:
    sc = load_scene("conference")
    rs = {k: shadow_coherence_map(sc, 32, 32, "hilbert", 0, occ_keep=k) for k in ("first", "closest", "light")}
    for r in rs.values():
        np.testing.assert_array_equal(r.blocked, rs["first"].blocked)
        assert r.occ_hits <= r.blocked_count
    default = shadow_coherence_map(sc, 32, 32, "hilbert", 0)
    for key in ("occ", "nodes", "leaves", "tests"):
        np.testing.assert_array_equal(getattr(default, key), getattr(rs["first"], key))


def test_unknown_occ_keep() -> None:
    with pytest.raises(ValueError, match="unknown occ_keep 'far'; valid: first, closest, light"):
        shadow_coherence_map(two_layer_scene(), 4, 4, occ_keep="far")
    z = np.zeros((1, 3), np.float32)
    from wtrace.accel.device import scene_bvh

    with pytest.raises(ValueError, match="unknown occ_keep"):
        trace_shadow_strands(scene_bvh(two_layer_scene()), z, z + 1, np.ones(1, np.float32), occ_keep=None)
