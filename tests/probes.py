"""Probes run where a sweep runs (this process or a Dask worker): what happened inside its timed renders."""

from __future__ import annotations


def timed_render_probe(plan: list) -> list[dict]:
    """Measure each run of ``plan`` with :func:`wtrace.bench.runs.execute`, watching every render it makes.

    Returns one dict per run: ``calls`` (the arguments of each render call,
    in order), ``repeat``, ``loads`` (Warp modules loaded inside any render
    call) and ``timed_loads`` (Warp modules that had to be
    loaded -- compiled or read from the kernel cache -- during the last
    ``repeat`` calls, the timed ones).  A variant warmed before timing has
    no timed loads.
    """
    from warp._src import context

    from wtrace.rendering import renderer
    from wtrace.bench import runs

    real_load, real_render = context.Module.load, renderer.render
    state = {"calls": [], "loads": [], "inside": None}

    def load(self, *a, **k):
        before = len(self.execs)
        out = real_load(self, *a, **k)
        if len(self.execs) != before and state["inside"] is not None:
            state["loads"].append((state["inside"], self.name))
        return out

    def render(scene, *a, **k):
        state["calls"].append((a, tuple(sorted(k.items()))))
        state["inside"] = len(state["calls"])
        try:
            return real_render(scene, *a, **k)
        finally:
            state["inside"] = None

    context.Module.load, renderer.render = load, render
    out = []
    try:
        for run in plan:
            state["calls"], state["loads"] = [], []
            runs.execute(run)
            first_timed = len(state["calls"]) - run.repeat + 1  # call numbers are 1-based in the loads
            out.append({"calls": list(state["calls"]), "repeat": run.repeat,
                        "loads": [name for _, name in state["loads"]],
                        "timed_loads": [name for n, name in state["loads"] if n >= first_timed]})
    finally:
        context.Module.load, renderer.render = real_load, real_render
    return out
