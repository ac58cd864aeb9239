"""The ``wtrace`` command line: ``info``, ``coherence``, ``table1``, ``render``, ``view``, ``bench``.

Every user error -- a bad scene, a bad value, an unwritable ``--out`` -- is one
line on stderr (``wtrace: error: ...``) and exit status 2, never a traceback
(set ``WTRACE_DEBUG=1`` to get the traceback of an unexpected error).
Destinations are checked before any work, and every file is written
atomically (see :mod:`wtrace.output.io`).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import NoReturn

from ..base.memory import is_allocation_failure
from ..base.stderr import note

DESCRIPTION = (
    "wtrace: a Warp ray tracer on the CPU that measures and exploits ray coherence. "
    "Scenes are bundled names (bunny, conference, office, sibenik, sponza), .toml descriptors or mesh files."
)
SIZE_HELP = "image width = height in pixels, 1..16384"


class _Parser(argparse.ArgumentParser):
    """``ArgumentParser`` whose usage errors are one line (exit status 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _one_line(exc: BaseException | str) -> str:
    """An exception's message on one line (multi-line messages are joined)."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


@contextlib.contextmanager
def _warnings_as_lines() -> Iterator[None]:
    """Print each warning raised inside as one ``wtrace: warning: ...`` line (e.g. a PNG skipped without GL)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for w in caught:  # a note: a closed or full stderr never costs the work
                note(f"wtrace: warning: {_one_line(w.message)}")


def _int_at_least(minimum: int, what: str, maximum: int | None = None):
    """An argparse type: an int >= ``minimum`` (and <= ``maximum``), else one line naming ``what`` was expected."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_count = _int_at_least(0, "an integer >= 0")


def _scene_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="bundled scene name (bunny, conference, office, sibenik, sponza), a .toml descriptor or a mesh file")


def _locked(out: Path | None):
    """Hold ``out``'s folder lock (:func:`wtrace.output.outdir.folder_lock`) for a command; nothing for no ``--out``."""
    from ..output.outdir import folder_lock

    return contextlib.nullcontext() if out is None else folder_lock(out)


def _warm(*jobs: str) -> None:
    """Load (on a cold cache: compile, with a one-line notice) the kernel modules a command needs, before timing."""
    from ..base import warp_init
    from ..kernels import warm_list

    warp_init.load_kernels([k for job in jobs for k in warm_list(job)])


# --------------------------------------------------------------------------- #
# Commands
# --------------------------------------------------------------------------- #
def cmd_info(args: argparse.Namespace) -> int:
    from ..accel.device import bvh_arrays, scene_bvh
    from ..output.io import safe_stem
    from ..scene import load_scene

    t0 = time.perf_counter()
    scene = load_scene(args.scene)
    load_s = time.perf_counter() - t0
    _warm("build")  # the build time below is the build, not Warp's start-up or a compile
    bvh = scene_bvh(scene)
    st = bvh.stats()
    lo, hi = scene.bounds
    print(f"scene        {scene.name}  ({scene.path})")
    print(f"triangles    {scene.triangle_count:,} ({scene.mesh_triangles:,} from the mesh, {st['triangles'] - st['indexed_triangles']:,} zero-area)")
    print(f"bounds       {tuple(round(float(x), 4) for x in lo)} .. {tuple(round(float(x), 4) for x in hi)}")
    print(f"camera       eye {scene.camera.eye} target {scene.camera.target} fov {scene.camera.fov}")
    print(f"lights       {len(scene.lights)}   materials {', '.join(f'{m.name} ({m.kind})' for m in scene.materials)}")
    print(f"load         {load_s:.3f} s")
    print(f"BVH build    {st['build_seconds']:.3f} s (binned SAH, {bvh.config.bins} bins, leaf <= {bvh.config.leaf_size})")
    print(f"BVH nodes    {st['nodes']:,} ({st['leaves']:,} leaves), depth {st['depth']}, SAH cost {st['sah_cost']:.2f}")
    print(f"leaf sizes   {st['leaf_sizes']}")
    stem = safe_stem(scene.name)
    print(f"output files {stem}_<order>.npz and .png (coherence), {stem}_<order>_shadow<L>.npz, {stem}_table1.png")
    host = bvh.nbytes
    bvh_arrays(bvh)  # the traversal arrays a first trace makes
    held, tris = bvh.nbytes, max(scene.triangle_count, 1)
    print(f"BVH memory   {host / 2**20:.1f} MiB tree ({host / tris:.0f} B per triangle), "
          f"{held / 2**20:.1f} MiB with its traversal arrays ({held / tris:.0f} B per triangle)")
    return 0


def cmd_coherence(args: argparse.Namespace) -> int:
    from ..output.io import check_out_dir
    from ..scene import load_scene

    if args.threads != 1 and args.strand is None and (args.shadow is not None or args.depth is not None):
        raise ValueError("--threads with --shadow or --depth needs --strand: without it the rays are one strand, "
                         "traced by one thread")
    if args.shadow is None and (args.occ_cache is not None or args.shadow_order is not None or args.occ_keep is not None):
        raise ValueError("--occ-cache, --shadow-order and --occ-keep need --shadow LIGHT")
    if args.depth is None and (args.sort is not None or args.kind is not None):
        raise ValueError("--sort and --kind need --depth N")
    if args.depth is not None and args.shadow is not None:
        raise ValueError("--depth and --shadow are two different maps: choose one")
    if args.out is not None:
        check_out_dir(args.out)
    with _locked(args.out):
        scene = load_scene(args.scene)
        if args.shadow is not None:
            return _shadow_coherence(args, scene)
        if args.depth is not None:
            return _secondary_coherence(args, scene)
        return _coherence(args, scene)


def _coherence(args: argparse.Namespace, scene) -> int:
    """``coherence``: the primary-ray coherence map (the folder is locked by the caller)."""
    from ..study.coherence import coherence_map
    from ..output.io import write_coherence

    _warm("build", "coherence")
    r = coherence_map(scene, args.size, args.size, args.order, strand=args.strand, threads=args.threads)
    written = _write_maps(args.out, lambda: write_coherence(r, args.out, camera=scene.camera))
    print(f"{r.scene} {r.order} {r.width}x{r.height}: {r.count} / {r.pixels} coherent ({100 * r.fraction:.1f}%), "
          f"{r.hit_count} counting only hits ({100 * r.hit_fraction:.1f}%), "
          f"{r.steps.mean():.1f} steps/ray, {r.seconds:.3f} s")
    _print_written(written)
    return 0


def _write_maps(out: Path | None, write) -> list[Path]:
    """Run a writer of map files (its warnings as one-line notes) unless there is no ``--out``; the paths written.

    The files come before anything is printed: the run's work must not hang on its output (a closed pipe, a full
    disk under a redirected stdout).
    """
    if out is None:
        return []
    with _warnings_as_lines():
        written = write()
    _WROTE.append(True)
    return written


def _print_written(paths: list[Path]) -> None:
    for p in paths:
        print(f"wrote {p}")


def _shadow_coherence(args: argparse.Namespace, scene) -> int:
    """``coherence --shadow LIGHT``: shadow-ray coherence toward one light and what OCC captures of it."""
    from ..output.io import write_shadow_coherence
    from ..study.shadow_coherence import check_light, shadow_coherence_map

    check_light(scene, args.shadow)  # before any compile or trace
    _warm("build", "trace", "shadows")
    r = shadow_coherence_map(scene, args.size, args.size, args.order, args.shadow, strand=args.strand,
                             threads=args.threads, occ_cache=args.occ_cache or "triangle",
                             shadow_order=args.shadow_order or "pixel", occ_keep=args.occ_keep or "first")
    written = _write_maps(args.out, lambda: write_shadow_coherence(r, args.out, camera=scene.camera))
    print(f"{r.scene} {r.order} {r.width}x{r.height} light {r.light}: {r.count} / {r.rays} shadow rays coherent "
          f"({100 * r.fraction:.1f}%), {100 * r.blocked_fraction:.1f}% blocked; OCC ({r.optimizations}, "
          f"{r.occ_cache} cache, {r.shadow_order} order, keeps {r.occ_keep}) answered {100 * r.occ_hit_rate:.1f}% of the rays, "
          f"missed {r.miss_after_unblocked} after an unblocked ray and {r.miss_changed} where the occluder changed; "
          f"{r.steps_per_ray:.1f} steps/ray, {r.seconds:.3f} s")
    _print_written(written)
    return 0


def _secondary_coherence(args: argparse.Namespace, scene) -> int:
    """``coherence --depth N``: coherence of the rays spawned at bounce N, in pixel order or sorted."""
    from ..base import warp_init
    from ..output.io import write_secondary_coherence
    from ..kernels import coherence, secondary
    from ..study.secondary import secondary_coherence_map

    _warm("build")
    warp_init.load_kernels([secondary.spawn_kernel, secondary.sort_keys_kernel, coherence.coherence_kernel])
    r = secondary_coherence_map(scene, args.size, args.size, args.depth, kind=args.kind or "all", order=args.order,
                                sort=args.sort, strand=args.strand, threads=args.threads,
                                max_depth=max(args.depth, 4))  # a render of that many bounces spawns them
    written = _write_maps(args.out, lambda: write_secondary_coherence(r, args.out, camera=scene.camera))
    how = "pixel order" if r.sort is None else f"sorted by {r.sort} ({1e3 * r.sort_seconds:.1f} ms)"
    print(f"{r.scene} {r.order} {r.width}x{r.height} depth {r.depth} ({r.kind}, {how}): {r.count} / {r.rays} rays "
          f"coherent ({100 * r.fraction:.1f}%), {r.hit_count} counting only hits, "
          f"{r.steps.mean() if r.rays else 0.0:.1f} steps/ray, {r.seconds:.3f} s")
    _print_written(written)
    return 0


def cmd_table1(args: argparse.Namespace) -> int:
    from ..output.io import check_out_dir

    if args.out is not None:
        check_out_dir(args.out)
    with _locked(args.out):
        return _table1(args)


def _table1(args: argparse.Namespace) -> int:
    """``table1`` (the folder is locked by the caller)."""
    from ..output.table1 import write
    from ..study.table1 import markdown, table1

    _warm("build", "coherence")
    t0 = time.perf_counter()
    if args.workers is not None or args.scheduler:
        from ..bench.poses import table1_rows

        rows = table1_rows(size=args.size, poses=args.poses, seed=args.seed, threads=args.threads,
                           workers=args.workers, scheduler=args.scheduler, spheres=args.with_spheres)
    else:
        rows = table1(size=args.size, poses=args.poses, seed=args.seed, threads=args.threads,
                      spheres=args.with_spheres)
    written = _write_maps(args.out, lambda: write(rows, args.out))
    print(markdown(rows))
    if args.out is not None:
        print(f"wrote {len(written)} files to {args.out}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from ..output.io import RENDER_FORMATS, check_out_file, write_render
    from ..rendering.renderer import render
    from ..scene import load_scene

    if args.out is not None:
        check_out_file(args.out, RENDER_FORMATS)
    w, h = args.size
    scene = load_scene(args.scene)
    _warm("build", "render")
    r = render(scene, w, h, order=args.order, optimizations=args.opt, max_depth=args.max_depth,
               strand=args.strand, threads=args.threads, stats=True)
    written = None if args.out is None else write_render(args.out, r, camera=scene.camera, strand=args.strand)
    s = r.stats
    print(f"{r.scene} {w}x{h} order={r.order} opt={r.optimizations} threads={r.threads}: "
          f"{s['seconds']:.3f} s, {s['mrays_per_s']:.2f} Mrays/s, OCC hit rate {100 * s['occ_hit_rate']:.1f}%")
    print("| rays | count | nodes | leaves | tests | steps/ray |")
    print("|---|---:|---:|---:|---:|---:|")
    for kind in ("primary", "shadow", "secondary"):
        n = s[f"{kind}_rays"]
        per = s[f"{kind}_steps"] / n if n else 0.0
        print(f"| {kind} | {n:,} | {s[f'{kind}_nodes']:,} | {s[f'{kind}_leaves']:,} | {s[f'{kind}_tests']:,} | {per:.1f} |")
    if written is not None:
        print(f"wrote {written}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from ..output import gl
    from . import viewer

    if args.screenshot is not None:
        from ..output.io import check_out_file

        check_out_file(args.screenshot, (".png",))
    if args.screenshot is not None or gl.has_display():  # else run() says there is no display
        _warm("build", "render", "trace")
    return viewer.run(args)


# --------------------------------------------------------------------------- #
# Parser
# --------------------------------------------------------------------------- #
def build_parser() -> argparse.ArgumentParser:
    """The ``wtrace`` argument parser (every option has a help text)."""
    import warp

    from .. import __version__

    parser = _Parser(prog="wtrace", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"wtrace {__version__} (warp {warp.__version__})",
                        help="print the wtrace and Warp versions and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add_command in (_add_info, _add_coherence, _add_table1, _add_render, _add_view, _add_bench):
        add_command(sub)
    return parser


def _add_info(sub: argparse._SubParsersAction) -> None:
    """``wtrace info``: a scene's numbers."""
    p = sub.add_parser("info", help="triangles, bounds, BVH stats and build time of a scene",
                       description="Triangles, bounds, camera, lights, materials and BVH statistics of a scene.")
    _scene_arg(p)
    p.set_defaults(func=cmd_info)


def _add_coherence(sub: argparse._SubParsersAction) -> None:
    """``wtrace coherence``: primary, shadow (``--shadow``) or secondary (``--depth``) ray coherence."""
    from ..base.limits import MAX_DEPTH
    from ..geometry.orders import ORDERS

    orders = ", ".join(ORDERS)
    p = sub.add_parser("coherence", help="primary-ray coherence map of one scene and order",
                       description="Count the pixels whose primary ray hits the same triangle as the previous pixel "
                                   "in the traversal order (a miss counts as triangle -1).")
    _scene_arg(p)
    p.add_argument("--order", default="hilbert", choices=ORDERS, metavar="ORDER",
                   help=f"pixel traversal order: {orders} (default hilbert)")
    p.add_argument("--size", type=_positive_int, default=256, help=f"{SIZE_HELP} (default 256)")
    p.add_argument("--strand", type=_positive_int, default=None,
                   help="rays per Warp thread; coherence restarts at each strand's first ray (default: the whole image, one strand)")
    p.add_argument("--threads", type=_positive_int, default=1,
                   help="CPU threads to share the rays (default 1; with --shadow or --depth it needs --strand); "
                        "no result depends on it")
    p.add_argument("--shadow", type=_count, default=None, metavar="LIGHT",
                   help="shadow-ray coherence toward light LIGHT (an index) instead: same occluder or both unblocked "
                        "as the previous shadow ray, and where the occluder cache (OCC) hits and misses")
    p.add_argument("--occ-cache", default=None, choices=("triangle", "leaf"),
                   help="with --shadow: OCC re-tests the last occluder's triangle (default) or its whole BVH leaf")
    p.add_argument("--shadow-order", default=None, choices=("pixel", "light"),
                   help="with --shadow: trace shadow rays in pixel order (default) or sorted by direction from the light")
    p.add_argument("--occ-keep", default=None, choices=("first", "closest", "light"),
                   help="with --shadow: the blocker OCC keeps after a traversal: the first found (default), the "
                        "closest to the ray's origin or the closest to the light")
    p.add_argument("--depth", type=_int_at_least(1, f"a bounce in 1..{MAX_DEPTH}", MAX_DEPTH), default=None,
                   metavar="N", help=f"secondary-ray coherence instead: the mirror and glass rays spawned at bounce N "
                                     f"(1..{MAX_DEPTH}), each against the ray traced before it")
    p.add_argument("--sort", default=None, choices=("morton", "direction", "parent"),
                   help="with --depth: trace the batch sorted by origin Morton code, octahedral direction cell or "
                        "parent triangle (default: pixel order)")
    p.add_argument("--kind", default=None, choices=("all", "reflection", "refraction"),
                   help="with --depth: every ray of the bounce (default), or only reflected or refracted ones")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for <scene>_<order>.npz (arrays and metadata) and the .png map "
                        "(with --shadow: <scene>_<order>_shadow<LIGHT>.npz and .png; with --depth: "
                        "<scene>_<order>_depth<N>[_<kind>][_<sort>].npz and .png)")
    p.set_defaults(func=cmd_coherence)


def _add_table1(sub: argparse._SubParsersAction) -> None:
    """``wtrace table1``: the thesis's table, locally, threaded or on Dask."""
    p = sub.add_parser("table1", help="the thesis's Table 1: five scenes, scanline vs Hilbert",
                       description="Scanline and Hilbert coherence of the five bundled scenes, beside the thesis's "
                                   "figures. The bare meshes are traced unless --with-spheres is given.")
    p.add_argument("--size", type=_positive_int, default=256, help=f"{SIZE_HELP} (default 256, as the thesis)")
    p.add_argument("--poses", type=_count, default=0, help="also trace N jittered camera poses per scene (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the pose jitter (default 0)")
    p.add_argument("--threads", type=_positive_int, default=1,
                   help="CPU threads: the views (scene, order, pose) are traced concurrently (default 1)")
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="trace the scenes as tasks on a local Dask cluster of N worker processes (pip install 'wtrace[dist]')")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="send the scenes as tasks to an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--with-spheres", action="store_true",
                   help="trace the scenes with the mirror and glass spheres added for secondary rays")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for table1.md, table1.csv, the maps (.npz, .png) and the figures")
    p.set_defaults(func=cmd_table1)


def _add_render(sub: argparse._SubParsersAction) -> None:
    """``wtrace render``: an image with the optimization switches."""
    from ..base.limits import MAX_DEPTH
    from ..base.optimizations import SWITCHES
    from ..geometry.orders import ORDERS

    orders = ", ".join(ORDERS)
    opts_help = ('optimization switches: "all" (default: every switch that pays), "every" (sort too), "none", '
                 f'"thesis" or a list such as pet,occ of {", ".join(SWITCHES)}')
    p = sub.add_parser("render", help="Whitted render with the optimization switches",
                       description="Whitted render (shadows, mirrors, glass) and the work per ray kind.")
    _scene_arg(p)
    p.add_argument("--size", type=_positive_int, nargs=2, default=(256, 256), metavar=("W", "H"),
                   help="image width and height in pixels, 1..16384 each (default 256 256)")
    p.add_argument("--order", default="hilbert", choices=ORDERS, metavar="ORDER",
                   help=f"pixel traversal order that strands follow: {orders} (default hilbert)")
    p.add_argument("--opt", default="all", help=opts_help)
    p.add_argument("--max-depth", type=int, default=4,
                   help=f"bounces of reflection and refraction, 0..{MAX_DEPTH} (default 4)")
    p.add_argument("--strand", type=_positive_int, default=None,
                   help="pixels per Warp thread; seed and occluder state carry along a strand (default: 128 strands per thread)")
    p.add_argument("--threads", type=_positive_int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="image file: .png (8-bit sRGB), .npy (float32 linear image) or .npz (image, per-pixel arrays, metadata)")
    p.set_defaults(func=cmd_render)


def _add_view(sub: argparse._SubParsersAction) -> None:
    """``wtrace view``: the viewer's options are its own (:func:`wtrace.app.viewer.add_arguments`)."""
    from . import viewer

    p = sub.add_parser("view", help="interactive pyvista viewer (or --screenshot FILE headless)")
    viewer.add_arguments(p)
    p.set_defaults(func=cmd_view)


def _add_bench(sub: argparse._SubParsersAction) -> None:
    """``wtrace bench``, its options from :mod:`wtrace.bench` (a one-line error in its place if that cannot load)."""
    p = sub.add_parser("bench", help="benchmark sweeps: CSV and Markdown report")
    try:
        mod = __import__("wtrace.bench", fromlist=["add_arguments", "run"])
    except ImportError as e:  # pragma: no cover - optional pieces
        p.set_defaults(func=lambda args, e=e: _unavailable(e))
        return
    mod.add_arguments(p)
    p.set_defaults(func=mod.run)


def _unavailable(e: Exception) -> int:
    print(f"wtrace: this command is unavailable: {_one_line(e)}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wtrace`` console script; returns the exit status.

    Usage errors exit through ``SystemExit(2)`` with one line on stderr;
    every other error returns 2 after one ``wtrace: error: ...`` line.
    SIGTERM and SIGHUP take Ctrl-C's path (the ``--out`` folder as it was, one
    line, status 128 + N), and a closed stdout silences the output, not the run.
    """
    from ..base import signals, stdout

    with signals.as_interrupts(), stdout.guarded():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    """:func:`main` with SIGTERM and SIGHUP raising :class:`~wtrace.base.signals.Terminated` and stdout guarded."""
    from ..base.signals import Terminated

    args = None
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP as Terminated
        from ..output.outdir import AFTER_COMMIT

        if exc.args == (AFTER_COMMIT,):
            _WROTE.append(True)
        # Objects cut off mid-construction (a pyvista renderer, say) would print their
        # finalisers' tracebacks at exit; the one line below is the whole message.
        sys.unraisablehook = lambda unraisable: None
        what = f"terminated by {exc.name}" if isinstance(exc, Terminated) else "interrupted"
        print(f"wtrace: {what}{_interrupted_out(args)}", file=sys.stderr)
        return 128 + exc.signum if isinstance(exc, Terminated) else 130
    except SystemExit:
        raise
    except MemoryError as e:
        return _out_of_memory(e, args)
    except Exception as e:  # every error is one line; WTRACE_DEBUG=1 shows the traceback
        if os.environ.get("WTRACE_DEBUG"):
            raise
        if is_allocation_failure(e):  # Warp's RuntimeError for an allocation it could not make
            return _out_of_memory(e, args)
        print(f"wtrace: error: {_error_text(e)}", file=sys.stderr)
        return 2


def _out_of_memory(e: BaseException, args) -> int:
    """One line for a refused or failed allocation; the ``--size`` hint only for a command that has ``--size``."""
    from ..base.memory import NotEnoughMemory, out_of_memory

    # A refusal up front says what it needs and what is left; a failed allocation gets what is left.
    text = _one_line(e) if isinstance(e, NotEnoughMemory) else out_of_memory(e)
    hint = " (try a smaller --size)" if getattr(args, "size", None) is not None else ""
    print(f"wtrace: error: {text}{hint}", file=sys.stderr)
    return 2


#: Set when a command has moved its files into its --out folder (what an interrupt then reports).
_WROTE: list[bool] = []


def _interrupted_out(args) -> str:
    """What an interrupt left in the command's ``--out`` folder, for the one-line message."""
    from ..output.outdir import PARTIAL_MARKER

    out = getattr(args, "out", None)
    if out is None or getattr(args, "command", None) not in ("coherence", "table1"):
        return ""
    if (Path(out) / PARTIAL_MARKER).exists():
        return f"; {out} mixes two runs' files (see {Path(out) / PARTIAL_MARKER})"
    return f"; its files are in {out}" if _WROTE else f"; nothing in {out} was changed"


def _error_text(e: BaseException) -> str:
    from ..output.gl import RenderingUnavailable
    from ..scene import SceneError

    if isinstance(e, (SceneError, ValueError, TypeError, RenderingUnavailable)):
        return _one_line(e)
    if isinstance(e, OSError):
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        return f"{where}{e.strerror or _one_line(e)}"
    return f"unexpected {type(e).__name__}: {_one_line(e)} (set WTRACE_DEBUG=1 for the traceback)"


if __name__ == "__main__":
    sys.exit(main())

