"""One walk per tree shape: a visitor written outside ``wtrace.kernels`` drives both, and finds every hit.

The visitor here counts every triangle a ray crosses (no culling below the
ray's ``t_max``); its counts on the binary and the 4-wide walk must equal a
float64 brute force on the rays whose answer is clear-cut.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import warp as wp

import wtrace
from wtrace.accel.device import bvh_arrays, wide_arrays
from wtrace.kernels.intersect import make_ray, triangle_hit
from wtrace.kernels.traverse import NEAREST, Visitor, binary_walk
from wtrace.kernels.types import T_FAR, BvhArrays, Ray
from wtrace.kernels.wide import WideArrays, wide_walk

import oracles as O


@wp.struct
class Segment:
    t_max: float


@wp.func
def count_leaf(bvh: BvhArrays, ray: Ray, first: int, count: int, t_min: float, t_eps: float, c: Segment,
               n: int) -> int:
    for slot in range(first, first + count):
        if triangle_hit(ray, bvh.tri_a[slot], bvh.tri_b[slot], bvh.tri_c[slot], t_min, c.t_max)[0] < T_FAR:
            n += 1
    return n


@wp.func
def count_node(n: int) -> int:
    return n


@wp.func
def count_done(c: Segment, n: int) -> bool:
    return False


@wp.func
def count_reach(c: Segment, n: int) -> float:
    return c.t_max


COUNT = Visitor("test_count", Segment, int, count_leaf, count_node, count_done, count_reach)


@wp.kernel(enable_backward=False)
def count_kernel(bvh: BvhArrays, wide: WideArrays, origins: wp.array(dtype=wp.vec3),
                 directions: wp.array(dtype=wp.vec3), use_wide: int, count_out: wp.array(dtype=wp.int32)):
    i = wp.tid()
    ray = make_ray(origins[i], directions[i])
    c = Segment()
    c.t_max = T_FAR
    n = int(0)
    if ray.valid != 0:
        if use_wide != 0:
            n = wp.static(wide_walk(COUNT))(bvh, wide, ray, 0.0, c, n)
        else:
            n = wp.static(binary_walk(COUNT))(bvh, ray, 0.0, c, n)
    count_out[i] = n


def nested_spheres() -> tuple[np.ndarray, np.ndarray]:
    """Three concentric icospheres (radii 1, 2, 3): up to six crossings per ray."""
    m = trimesh.creation.icosphere(subdivisions=3)
    n = len(m.vertices)
    v = np.concatenate([r * m.vertices for r in (1.0, 2.0, 3.0)]).astype(np.float32)
    f = np.concatenate([m.faces + k * n for k in range(3)]).astype(np.int32)
    return v, f


def test_a_counting_visitor_finds_every_hit_on_both_trees() -> None:
    v, f = nested_spheres()
    bvh = wtrace.build_bvh(v, f)
    o, d = O.random_rays(v, f, 2000, np.random.default_rng(3))
    hits, clear = O.brute_force_all(v, f, o, d)
    counts = {}
    for use_wide in (0, 1):
        out = wp.zeros(len(o), dtype=wp.int32)
        wp.launch(count_kernel, dim=len(o), inputs=[bvh_arrays(bvh), wide_arrays(bvh), wp.array(o, dtype=wp.vec3),
                                                    wp.array(d, dtype=wp.vec3), use_wide, out])
        counts[use_wide] = out.numpy()
    want = np.array([len(h) for h in hits])
    assert clear.sum() > 1000 and (want[clear] >= 4).sum() > 200
    np.testing.assert_array_equal(counts[0][clear], want[clear])
    np.testing.assert_array_equal(counts[1], counts[0])


def test_walks_are_cached_and_named_per_shape_and_visitor() -> None:
    assert binary_walk(NEAREST) is binary_walk(NEAREST) and wide_walk(COUNT) is wide_walk(COUNT)
    keys = {w.key for w in (binary_walk(NEAREST), wide_walk(NEAREST), binary_walk(COUNT), wide_walk(COUNT))}
    assert len(keys) == 4
    with pytest.raises(ValueError, match="test_count"):
        binary_walk(COUNT._replace(reach=count_reach_half))


@wp.func
def count_reach_half(c: Segment, n: int) -> float:
    return 0.5 * c.t_max
