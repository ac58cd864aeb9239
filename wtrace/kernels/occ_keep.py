"""Which blocker the occluder cache keeps after a traversal: the thesis's SET/OCC hypothesis.

With SET the any-hit traversal keeps the *first* blocker it finds.  The
thesis argues that this one tends to lie farther from the shadow ray's
origin, nearer the light, and so occludes more of the following rays than
the closest blocker would.  To test it, the shadow strands can keep instead
the blocker closest to the ray's origin (a closest-hit walk of the same
segment) or the one closest to the light (a closest-hit walk of the segment
from its light end back toward the origin).  Only the cached triangle
changes, never an answer: OCC re-tests whatever it holds on the next ray.
The extra walk's work is added to the ray's counters.
"""

import warp as wp

from .intersect import make_ray
from .strands import ShadowAnswer
from .traverse import traverse
from .types import MISS, BvhArrays, Hit, Switches


#: Values of ``occ_keep``: "first" is the kernels' own behaviour (no code added).
OCC_KEEPS = ("first", "closest", "light")


@wp.func
def with_blocker(ans: ShadowAnswer, h: Hit) -> ShadowAnswer:
    """``ans`` with a second traversal's work added and its closest blocker (if any) as the occluder to keep."""
    ans.nodes += h.nodes
    ans.leaves += h.leaves
    ans.tests += h.tests
    if h.slot >= 0:
        ans.occluder = h.slot
    return ans


@wp.func
def keep_closest(bvh: BvhArrays, org: wp.vec3, dir: wp.vec3, t_max: float, ans: ShadowAnswer,
                 sw: Switches) -> ShadowAnswer:
    """Keep the blocker closest to the origin (without SET the traversal already found it)."""
    if ans.blocked != 0 and ans.cached == 0 and sw.set != 0:
        h = traverse(bvh, make_ray(org, dir), 0.0, t_max, int(MISS), sw.pet, 0)
        ans = with_blocker(ans, h)
    return ans


@wp.func
def keep_light(bvh: BvhArrays, org: wp.vec3, dir: wp.vec3, t_max: float, ans: ShadowAnswer,
               sw: Switches) -> ShadowAnswer:
    """Keep the blocker closest to the light: the closest hit of the segment walked from its light end."""
    if ans.blocked != 0 and ans.cached == 0:
        h = traverse(bvh, make_ray(org + t_max * dir, -dir), 0.0, t_max, int(MISS), sw.pet, 0)
        ans = with_blocker(ans, h)
    return ans


def keep_func(occ_keep: str):
    """The keep function of ``occ_keep`` "closest" or "light", for ``wp.static``."""
    if occ_keep == "closest":
        return keep_closest
    if occ_keep == "light":
        return keep_light
    raise ValueError(f"unknown occ_keep {occ_keep!r}; valid: {', '.join(OCC_KEEPS)}")
