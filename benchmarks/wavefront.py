"""The renderer's wavefront pass (the ``sort`` switch) against the depth-first kernel: docs/secondary_coherence.md.

    python benchmarks/wavefront.py [--size 512] [--repeat 5] [--scenes bunny,sponza]

Per bundled scene, one thread, Hilbert order: render time with the secondary rays traced in
the render kernel (``optimizations="all"``, today's default) against the wavefront pass
(``"every"`` = all + sort) with its batches in pixel order and sorted by each key, the sort
included; and the wavefront's secondary pass on its own (pack, sort, trace and shade, gather)
and its sort alone.  Times are ``time.thread_time()`` of the launching thread (Warp CPU launches
run on it), best of ``--repeat``, the variants interleaved so that a busy moment hits all alike.
Every variant's image is checked bit for bit against the depth-first one.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wtrace.base.optimizations import SORT_KEYS
from wtrace.bench.rows import machine_line
from wtrace.rendering import wavefront
from wtrace.rendering.renderer import render
from wtrace.scene import load_scene

SCENES = ("bunny", "conference", "office", "sibenik", "sponza")
VARIANTS = ("depth-first", "unsorted", *SORT_KEYS)


class _PassClock:
    """thread_time of the wavefront's secondary pass and of its sorts, by wrapping them where the renderer calls them."""

    def __init__(self) -> None:
        self.pass_s = self.sort_s = 0.0
        self._passes, self._sort = wavefront.secondary_passes, wavefront.sort_order
        wavefront.secondary_passes, wavefront.sort_order = self._timed_passes, self._timed_sort

    def _timed_passes(self, *a, **k):
        start = time.thread_time()
        out = self._passes(*a, **k)
        self.pass_s += time.thread_time() - start
        return out

    def _timed_sort(self, *a, **k):
        start = time.thread_time()
        out = self._sort(*a, **k)
        self.sort_s += time.thread_time() - start
        return out


def run(name: str, size: int, repeat: int, clock: _PassClock) -> dict:
    sc = load_scene(name)
    kw = {v: dict(optimizations="every", sort_key=None if v == "unsorted" else v) for v in VARIANTS[1:]}
    kw["depth-first"] = dict(optimizations="all")
    best = {v: [np.inf, np.inf, np.inf] for v in VARIANTS}  # render, pass, sort
    ref = render(sc, size, size, threads=1, **kw["depth-first"])
    rays = {}
    for _ in range(repeat):
        for v in VARIANTS:
            clock.pass_s = clock.sort_s = 0.0
            start = time.thread_time()
            r = render(sc, size, size, threads=1, **kw[v])
            seconds = time.thread_time() - start
            assert r.image.tobytes() == ref.image.tobytes(), f"{name} {v}: image differs"
            for i, s in enumerate((seconds, clock.pass_s, clock.sort_s)):
                best[v][i] = min(best[v][i], s)
            rays[v] = (r.stats["secondary_rays"], r.stats["secondary_steps"])
    return {"best": best, "rays": rays, "batches": r.wavefront["rays"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenes", default=",".join(SCENES))
    args = ap.parse_args()
    clock = _PassClock()
    print(f"# {args.size}x{args.size}, hilbert, 1 thread, best of {args.repeat}; {machine_line()}")
    print("| scene | secondary rays (per bounce) | " + " | ".join(VARIANTS) + " |")
    print("|---|---|" + "---:|" * len(VARIANTS))
    for name in args.scenes.split(","):
        res = run(name, args.size, args.repeat, clock)
        b = res["best"]
        cells = [f"{b['depth-first'][0] * 1e3:.0f}"]
        for v in VARIANTS[1:]:
            cells.append(f"{b[v][0] * 1e3:.0f} (pass {b[v][1] * 1e3:.0f}, sort {b[v][2] * 1e3:.1f}; "
                         f"{res['rays'][v][1] / max(res['rays'][v][0], 1):.1f} st/ray)")
        first = res["rays"]["depth-first"]
        cells[0] += f" ({first[1] / max(first[0], 1):.1f} st/ray)"
        print(f"| {name} | {first[0]:,} ({', '.join(f'{n:,}' for n in res['batches'])}) | " + " | ".join(cells) + " |",
              flush=True)


if __name__ == "__main__":
    main()
