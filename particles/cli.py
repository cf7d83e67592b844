"""The particles command: scenes, run, bench, gui, snapshot, movie, validate, doctor."""
from __future__ import annotations

import argparse
import functools
import math
import re
import signal
import sys
import time
from pathlib import Path

from . import __version__
from .backends import BACKENDS

DESCRIPTION = ("NVIDIA's CUDA Particles sample (DEM) and SPH fluids, on the GPU (cupy) or "
               "with NumPy.")
EPILOG = ("'particles COMMAND --help' tells more; 'particles run default' runs the sample's "
          "scene; 'particles doctor' says what this machine can run.")
SAMPLE_TIMESTEP = 0.5
FAST_HELP = ("grid mode fast: a counting sort into cells, the state kept in cell order; "
             "the same physics with other bits than the exact mode's (docs/FAST_MODE.md)")
STENCIL_HELP = ("SPH in grid mode fast: 2, cells of half the kernel support and the 125 "
                "around (25 in 2D); 1, cells of the support and 27 (9); without it the "
                "scene's [grid] stencil")
SKIN_HELP = ("SPH in grid mode fast, stencil 1: a neighbour list within (1 + F) 2h kept over "
             "steps, rebuilt when a particle may have moved F h (half the skin); F in "
             "(0, 0.5], e.g. 0.1 (docs/FAST_MODE.md); without it the scene's [grid] "
             "neighbour_list")
BENCH_LINE = ("particles, Throughput = %.4f KParticles/s, Time = %.5f s, Size = %u particles, "
              "NumDevsUsed = %u, Workgroup = %u")


def time_updates(system, iterations: int, dt: float = SAMPLE_TIMESTEP,
                 warmup: int = 10) -> float:
    """Seconds per update(): CUDA events around the loop on the GPU, after a warm-up."""
    for _ in range(warmup):
        system.update(dt)
    system.synchronize()
    if system.backend_name == "cuda":
        import cupy as cp
        start, stop = cp.cuda.Event(), cp.cuda.Event()
        start.record()
        for _ in range(iterations):
            system.update(dt)
        stop.record()
        stop.synchronize()
        return cp.cuda.get_elapsed_time(start, stop) * 1e-3 / iterations
    t0 = time.perf_counter()
    for _ in range(iterations):
        system.update(dt)
    system.synchronize()
    return (time.perf_counter() - t0) / iterations


def cmd_bench(args) -> int:
    from .transport import world
    comm = world()
    if comm is not None:
        return _bench_decomposed(args, comm)
    from .models.dem import ParticleSystem
    system = ParticleSystem(args.n, args.grid, backend=args.backend, particle_radius=args.radius,
                            cuda_graph=args.graph, fuse_integrate_hash=args.fuse, sort=args.sort,
                            fast=args.fast, fuse_reorder=args.fuse_reorder)
    print(system.backend_note, file=sys.stderr)
    print(f"step: {'one CUDA graph' if system.grid.capture.active else 'launch by launch'}, "
          f"{'integrateAndHashD' if system.fuse_integrate_hash else 'integrateD + calcHashD'}, "
          f"sort {system.sort}{' with the reorder fused' if system.fuse_reorder else ''}, "
          f"grid mode {system.grid_mode}", file=sys.stderr)
    system.reset("grid")
    mode = " (grid mode fast)" if system.fast else ""  # the exact mode's line is the sample's
    print(f"Run {system.num_particles} particles simulation for {args.i} iterations{mode}...\n")
    seconds = time_updates(system, args.i, warmup=0 if system.backend_name == "numpy" else 10)
    print(BENCH_LINE % (1.0e-3 * system.num_particles / seconds, seconds, system.num_particles,
                        1, 0))
    if args.kernels:
        from . import perf
        report = perf.dem_kernel_report(system, seconds * 1e3, steps=args.kernel_steps)
        print(perf.format_kernel_report(report))
    return 0


def _bench_decomposed(args, comm) -> int:
    """bench under an MPI launcher: the sample's scene of -n particles decomposed over the
    processes (distributed.py), the benchmark line from process 0 with NumDevsUsed, and
    the share of the step the exchange took."""
    from .distributed import DistributedSimulation
    from .scene.loader import builtin_text, parse_scene
    from .transport import Transport
    text = builtin_text("default")
    radius = "particle_radius = 0.015625 "  # the scene's line, the sample's 1/64
    if radius not in text:
        raise RuntimeError("the default scene has no particle_radius line to set")
    text = text.replace(radius, f"particle_radius = {args.radius!r} ")
    scene = parse_scene(text, "built-in default.toml").with_overrides(
        num_particles=args.n, grid_size=args.grid)
    if args.fast:
        scene = scene.with_grid_mode("fast")
    sim = DistributedSimulation(scene, args.backend, Transport(comm), link=args.transport,
                                overlap=args.overlap, cuda_graph=args.graph)
    root = sim.is_root
    if root:
        print(sim.backend_note, file=sys.stderr)
        print(f"Run {sim.num_particles} particles simulation for {args.i} iterations...\n")
    sim.advance(2)  # the first steps build the modules and the buffers
    seconds, exchange = sim.timed_advance(args.i)
    if root:
        print(BENCH_LINE % (1.0e-3 * sim.num_particles / seconds, seconds, sim.num_particles,
                            sim.transport.size, 0))
        print(f"exchange: {1e3 * exchange:.3f} ms of {1e3 * seconds:.3f} ms per step "
              f"({100 * exchange / seconds:.1f} %), the slowest process's; "
              + ", ".join(f"{k} {1e3 * v:.3f}" for k, v in sim.exchange_split.items())
              + (" ms (overlap: the interior stepped during the wait)" if sim.overlap
                 else " ms"))
    return 0


def cmd_scenes(args) -> int:
    from .scene import builtin_names, builtin_text, list_scenes
    if args.name is not None:
        if args.name not in builtin_names():
            raise ValueError(f"scene {args.name!r} is not built in; allowed: "
                             f"{', '.join(builtin_names())}")
        print(builtin_text(args.name), end="")
        return 0
    scenes = list_scenes()
    width = max((len(scene.name) for scene in scenes), default=0)
    for scene in scenes:
        print(scene.summary(width))
    return 0


def _add_transport(parser) -> None:
    from .transport import LINKS
    parser.add_argument("--transport", choices=LINKS, default="auto",
                        help="under mpiexec, how particles travel between the processes' "
                             "GPUs: NCCL where each has a GPU of its own on one host (auto), "
                             "else MPI (device buffers with a CUDA-aware MPI, else pinned "
                             "host buffers)")
    parser.add_argument("--overlap", action="store_true",
                        help="under mpiexec, DEM only: step each process's interior while "
                             "its halo is in flight, then the particles near its slab's "
                             "faces (the same bits; those near a face are stepped twice)")


def cmd_run(args) -> int:
    from .runner import run_scene
    from .scene import load_scene
    scene = load_scene(args.scene)
    if args.fast or args.stencil is not None:
        scene = scene.with_grid_mode("fast" if args.fast else scene.grid_mode, args.stencil)
    if args.skin is not None:
        scene = scene.with_skin(args.skin)
    result = run_scene(scene, steps=args.steps, end_time=args.time, out=args.out,
                       every=args.every, backend=args.backend, restart=args.restart,
                       verbose=args.verbose, checkpoint_every=args.checkpoint_every,
                       cuda_graph=args.graph, every_time=args.every_time,
                       frame_encoding=args.frame_encoding, link=args.transport,
                       overlap=args.overlap)
    return result.status


def _view_scene(args):
    """The named scene (or file), with the sample's -n and -grid overrides."""
    from .scene import load_scene
    scene = load_scene(args.scene).with_overrides(num_particles=args.n, grid_size=args.grid)
    return scene.with_grid_mode("fast") if args.fast else scene


def cmd_gui(args) -> int:
    # imported here: only these commands need glfw, PyOpenGL and Pillow
    from .app import run_gui
    from .render.snapshot import parse_size
    scene = _view_scene(args)
    if args.color != "auto":
        scene.check_color_field(args.color)
    return run_gui(scene, backend=args.backend, size=parse_size(args.size), look=args.look,
                   interop=args.interop, mode=args.mode, report_file=args.report_file,
                   max_frames=args.max_frames, max_fps=args.max_fps, color=args.color)


def _file_name(name: str) -> str:
    """``name`` with every character a file name may not safely hold replaced by _."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name) or "particles"


def cmd_snapshot(args) -> int:
    from .deps import require_modules
    require_modules("OpenGL", "PIL")  # before the steps: the PNG is written with Pillow
    from .render.snapshot import parse_size, save_png, take_snapshot
    scene = _view_scene(args)
    if args.color != "auto":
        scene.check_color_field(args.color)
    if args.out is None:  # in the current folder, named after the scene
        args.out = _file_name(scene.name) + ".png"
    if not args.out.lower().endswith(".png"):
        raise ValueError(f"--out must name a .png file, got {args.out!r}")
    image, info = take_snapshot(scene, steps=args.steps, size=parse_size(args.size),
                                mode=args.mode, look=args.look, backend=args.backend,
                                platform=args.gl, interop=args.interop, color=args.color)
    path = save_png(image, args.out)
    print(f"{path}: {image.shape[1]}x{image.shape[0]}, scene {scene.name!r}, {info.steps} steps, "
          f"{args.mode}, look {args.look}; {info.backend}; positions by {info.positions}; "
          f"{info.gl}")
    return 0


def cmd_movie(args) -> int:
    from .render.movie import check_movie_path, make_movie
    from .render.snapshot import parse_size
    if args.out is None:  # in the current folder, named after the run's folder
        run = Path(args.run)
        args.out = _file_name((run.parent if run.suffix == ".pvd" else run).resolve().name
                              or "movie") + ".gif"
    check_movie_path(args.out)
    made = make_movie(args.run, args.out, size=parse_size(args.size), fps=args.fps,
                      mode=args.mode, look=args.look, color=args.color, stride=args.stride,
                      platform=args.gl)
    print(f"{made['path']}: {made['frames']} frames, t = {made['first_time']:.6g} .. "
          f"{made['last_time']:.6g}, {made['kind'].upper()}, colour {made['color']}")
    return 0


def _whole_number(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < low:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= {low}")
    return value


def _non_negative_int(text: str) -> int:
    return _whole_number(text, 0)


def _positive_int(text: str) -> int:
    return _whole_number(text, 1)


def _finite_number(text: str, positive: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number "
                                         f"{'> 0' if positive else '>= 0'}")
    return value


def _non_negative_float(text: str) -> float:
    return _finite_number(text, positive=False)


def _positive_float(text: str) -> float:
    return _finite_number(text, positive=True)


def _add_view_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", nargs="?", default="default",
                        help="a built-in scene (see `particles scenes`) or FILE.toml (default)")
    parser.add_argument("-n", type=_positive_int, metavar="N",
                        help="number of particles instead of the scene's (the sample's -n)")
    parser.add_argument("--grid", type=_positive_int, metavar="G",
                        help="grid side instead of the scene's, a power of two "
                             "(the sample's -grid)")
    parser.add_argument("--size", default="640x480", help="image or window size WxH (640x480)")
    parser.add_argument("--mode", choices=("spheres", "points"), default="spheres",
                        help="particle display mode (spheres)")
    parser.add_argument("--look", choices=("sample", "thesis"), default="sample",
                        help="sample: grey background, colour ramp; thesis: cream, blue (sample)")
    parser.add_argument("--color", choices=("auto", "index", "speed", "density", "pressure"),
                        default="auto",
                        help="colour the particles by a field the scene has, with a legend: "
                             "DEM index (the sample's ramp) or speed; SPH speed, density or "
                             "pressure (auto: the first)")
    parser.add_argument("--backend", choices=BACKENDS, default="auto")
    parser.add_argument("--fast", action="store_true",
                        help=FAST_HELP + " (no interop); without it the scene's [grid] mode")
    parser.add_argument("--interop", choices=("auto", "on", "off"), default="auto",
                        help="share the position buffer between CUDA and OpenGL: auto = when "
                             "the backend is cuda and OpenGL runs on the NVIDIA GPU; "
                             "off = copy through the host (auto)")


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr (and exit status 2), naming the
    option first ("--steps: 'abc' is not a whole number >= 0")."""

    def error(self, message: str):
        if message.startswith("argument "):
            message = message[len("argument "):]
        self.exit(2, f"{self.prog}: error: {message}\n")

VALIDATIONS = ("thesis", "hydrostatic", "dambreak", "taylor-green", "poiseuille", "couette",
               "drop")


def _resolutions(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must be integers like 20 or 20,40,80; "
                                         f"got {text!r}") from None


def _replot(args, v) -> int:
    """--from-json: print the verdict of a saved run and plot it (no simulation)."""
    import json
    with open(args.from_json) as fh:
        data = json.load(fh)
    if data.get("case") != args.case:
        raise ValueError(f"{args.from_json} holds case {data.get('case')!r}, not {args.case!r}")
    results = data["runs"] if "runs" in data else [data]
    text = {"thesis": v.thesis_table_text, "hydrostatic": v.hydrostatic_text,
            "dambreak": v.dambreak_text}.get(args.case, v.exact_text)
    for r in results:
        print(r["backend"])
        print(text(r))
    if args.plot:
        if args.case == "thesis":
            v.plot_thesis(results[0], args.plot)
        else:
            {"hydrostatic": v.plot_hydrostatic, "dambreak": v.plot_dambreak}.get(
                args.case, v.plot_exact)(results, args.plot)
    passed = all(r["passed"] for r in results)
    print("validation", args.case, "PASSED" if passed else "FAILED", f"(from {args.from_json})")
    return 0 if passed else 1


def cmd_validate(args) -> int:
    """``particles validate CASE``: prints the comparison; exit 0 when every check passes."""
    from . import validation as v
    from .transport import launched_size
    if launched_size() > 1:
        raise ValueError("validate runs on one process (its cases are small); run it "
                         "without mpiexec, or use `mpiexec -n N particles run SCENE`")
    if args.plot:
        v._pyplot()  # fail before a long run, not after it, when matplotlib is missing
    if args.from_json:
        return _replot(args, v)
    progress = None if args.quiet else (lambda line: print("  " + line, file=sys.stderr,
                                                           flush=True))
    if args.slab and args.case != "dambreak":
        raise ValueError(f"--slab applies to validate dambreak (a quasi-2D slab periodic in "
                         f"z), not to {args.case}")
    if args.allow_unstable_dt and args.dt is None:
        raise ValueError("--allow-unstable-dt lets a fixed --dt run above the stable limit; "
                         "give --dt too (the default step is the CFL's, never above it)")
    if args.case == "thesis":
        if args.resolution or args.dt is not None:
            raise ValueError("validate thesis is static and takes no --resolution or --dt "
                             "(the thesis's 10 particles per axis)")
        if args.skin is not None:
            raise ValueError("validate thesis is static (one evaluation) and takes no --skin; "
                             "allowed: --skin with hydrostatic, dambreak and the exact cases")
        result = v.validate_thesis(args.backend, fast=args.fast, stencil=args.stencil)
        print(result["backend"])
        print(v.thesis_table_text(result))
        results = [result]
        plot = lambda rs, path: v.plot_thesis(rs[0], path)  # noqa: E731
    else:
        from .scene import cases
        resolutions = [r for group in (args.resolution or [[cases.default_resolution(args.case)]])
                       for r in group]
        for r in resolutions:
            if not 4 <= r <= 2000:
                raise ValueError(f"--resolution must be in [4, 2000], got {r}")
        run, text, plot = {"hydrostatic": (v.validate_hydrostatic, v.hydrostatic_text,
                                           v.plot_hydrostatic),
                           "dambreak": (v.validate_dambreak, v.dambreak_text,
                                        v.plot_dambreak)}.get(args.case, (None, None, None))
        if run is None:  # a case with an exact solution (particles/exact.py)
            run = functools.partial(v.validate_exact, args.case)
            text, plot = v.exact_text, v.plot_exact
        results = []
        for r in resolutions:
            t0 = time.perf_counter()
            extra = {"slab": True} if args.slab else {}
            if args.allow_unstable_dt:
                extra["changes"] = {"allow_unstable_dt": True}
            result = run(r, backend=args.backend, progress=progress, fixed_dt=args.dt,
                         fast=args.fast, stencil=args.stencil, skin=args.skin, **extra)
            result["wall_seconds"] = time.perf_counter() - t0
            print(result["backend"])
            print(text(result))
            print(f"({result['wall_seconds']:.1f} s)")
            results.append(result)
    passed = all(r["passed"] for r in results)
    summary = None
    if args.case in v.EXACT_CASES:
        summary = v.exact_summary(results)
        print(v.exact_summary_text(summary))
        passed = max(results, key=lambda r: r["resolution"])["passed"]  # the finest's line
    if args.json:
        v.write_json(results[0] if len(results) == 1 else {"case": args.case,
                                                           "runs": results,
                                                           "summary": summary,
                                                           "passed": passed},
                     args.json)
    if args.plot:
        plot(results, args.plot)
    print("validation", args.case, "PASSED" if passed else "FAILED")
    return 0 if passed else 1


def cmd_doctor(args) -> int:
    from .doctor import format_report, report
    print(format_report(*report()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .grid import SORTS
    parser = _Parser(prog="particles", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"particles {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")

    bench = sub.add_parser("bench", help="time update() as the sample's -benchmark mode")
    bench.add_argument("-n", type=_positive_int, default=16384,
                       help="number of particles (16384)")
    bench.add_argument("--grid", type=_positive_int, default=64,
                       help="grid side, a power of two (64)")
    bench.add_argument("--radius", type=_positive_float, default=1.0 / 64.0,
                       help="particle radius (1/64); the cell size stays one diameter")
    bench.add_argument("-i", type=_positive_int, default=300, help="timed iterations (300)")
    bench.add_argument("--backend", choices=BACKENDS, default="auto")
    _add_transport(bench)
    bench.add_argument("--graph", action=argparse.BooleanOptionalAction, default=True,
                       help="replay each step as a captured CUDA graph (GPU only; on)")
    bench.add_argument("--fuse", action=argparse.BooleanOptionalAction, default=True,
                       help="integrate and hash in one kernel, integrateAndHashD (on)")
    bench.add_argument("--sort", choices=SORTS, default="auto",
                       help="radix: ours, over the key bits in use; cupy: cupy's Thrust sort "
                            "(GPU only); auto: radix below 2^20 particles, cupy from there "
                            "(auto); radix-block: ours in one block up to 16384 particles "
                            "(opt-in, not yet timed); onesweep: ours, one kernel per digit "
                            "(opt-in, not yet timed). --no-graph --no-fuse --sort radix: the "
                            "sample's sequence")
    bench.add_argument("--fast", action="store_true", help=FAST_HELP)
    bench.add_argument("--fuse-reorder", action=argparse.BooleanOptionalAction, default=True,
                       help="with --sort onesweep: the sort's last pass also writes pos and vel "
                            "in sorted order, findCellStartD the cells (on); other sorts and "
                            "--fast ignore it")
    bench.add_argument("--kernels", action="store_true",
                       help="after the benchmark line: per-kernel ms, the bytes each must move "
                            "and the floor at the measured copy bandwidth")
    bench.add_argument("--kernel-steps", type=_positive_int, default=20, metavar="K",
                       help="instrumented steps for --kernels (20)")
    bench.set_defaults(func=cmd_bench)

    scenes = sub.add_parser("scenes", help="list the built-in scenes, one line each; with a "
                            "name, print its file (a start for your own)")
    scenes.add_argument("name", nargs="?", default=None,
                        help="a built-in scene: print its TOML file, comments and all "
                             "(`particles scenes dambreak > my_tank.toml`)")
    scenes.set_defaults(func=cmd_scenes)

    run = sub.add_parser("run", help="run a scene: progress, VTK frames, diagnostics, checkpoints")
    run.add_argument("scene", help="a built-in scene (see `particles scenes`) or FILE.toml")
    length = run.add_mutually_exclusive_group()
    length.add_argument("--steps", type=_non_negative_int, metavar="N",
                        help="run until step N (absolute; default: the scene's)")
    length.add_argument("--time", type=_non_negative_float, metavar="T",
                        help="run until simulated time T (absolute)")
    run.add_argument("--out", metavar="DIR", help="output folder (default: out/<scene>)")
    frames = run.add_mutually_exclusive_group()
    frames.add_argument("--every", type=_positive_int, metavar="K",
                        help="a frame and a diagnostics row every K steps (default: the scene's)")
    frames.add_argument("--every-time", type=_positive_float, metavar="T",
                        help="a frame and a diagnostics row every T of simulated time (at the "
                             "first step reaching each multiple of T)")
    run.add_argument("--frame-encoding", choices=("zlib", "lz4", "raw", "base64"),
                     default="zlib",
                     help="how frames store their arrays: appended binary with zlib (the "
                          "smallest), lz4 (faster, larger; needs the lz4 package), raw, or "
                          "inline base64 (zlib; docs/FRAMES.md)")
    run.add_argument("--checkpoint-every", type=_non_negative_int, metavar="C",
                     help="a checkpoint every C steps (default: the scene's; always one at "
                          "the end and on Ctrl-C)")
    run.add_argument("--backend", choices=BACKENDS, default="auto")
    _add_transport(run)
    run.add_argument("--restart", metavar="FILE.npz",
                     help="continue from a checkpoint of this scene; --steps and --time stay "
                          "the run's end and must lie beyond the checkpoint's step or time")
    run.add_argument("--graph", action=argparse.BooleanOptionalAction, default=True,
                     help="replay each step as one captured CUDA graph (GPU only; on)")
    run.add_argument("--fast", action="store_true",
                     help=FAST_HELP + "; without it the scene's [grid] mode")
    run.add_argument("--stencil", type=int, choices=(1, 2), default=None, help=STENCIL_HELP)
    run.add_argument("--skin", type=float, default=None, metavar="F", help=SKIN_HELP)
    run.add_argument("--verbose", "-v", action="store_true",
                     help="print the model flags and compiler options of the kernels")
    run.set_defaults(func=cmd_run)

    gui = sub.add_parser("gui", help="the sample's desktop program (a glfw window)")
    _add_view_options(gui)
    gui.add_argument("--report-file", metavar="PATH",
                     help="write the program's state as JSON every frame (for tests; reads "
                          "the positions back each frame)")
    gui.add_argument("--max-frames", type=_positive_int, metavar="N",
                     help="quit with status 0 after N frames")
    gui.add_argument("--max-fps", type=_non_negative_float, default=0.0, metavar="F",
                     help="at most F frames per second (0: as fast as possible, the sample's way)")
    gui.set_defaults(func=cmd_gui)

    snap = sub.add_parser("snapshot", help="draw a scene off screen into a PNG file")
    _add_view_options(snap)
    snap.add_argument("--out", metavar="FILE.png",
                      help="PNG file to write (default: SCENE.png in the current folder)")
    snap.add_argument("--steps", type=_non_negative_int, default=0,
                      help="updates before drawing (0)")
    snap.add_argument("--gl", choices=("auto", "osmesa", "egl"), default=None,
                      help="off-screen OpenGL: auto = EGL on an NVIDIA GPU, else OSMesa "
                           "(default: $PARTICLES_GL or auto)")
    snap.set_defaults(func=cmd_snapshot)

    movie = sub.add_parser("movie", help="draw a run's frames off screen into a GIF or MP4")
    movie.add_argument("run", metavar="RUN_DIR",
                       help="the folder that particles run wrote (its --out), or its .pvd file")
    movie.add_argument("--out", metavar="FILE.gif|FILE.mp4",
                       help="the video to write: .gif (Pillow) or .mp4 (imageio-ffmpeg) "
                            "(default: RUN_DIR's name .gif in the current folder)")
    movie.add_argument("--size", default="480x360", help="image size WxH (480x360)")
    movie.add_argument("--fps", type=_positive_float, default=10.0,
                       help="frames per second of the video (10)")
    movie.add_argument("--stride", type=_positive_int, default=1, metavar="K",
                       help="draw every K-th frame of the run (1)")
    movie.add_argument("--mode", choices=("spheres", "points"), default="spheres",
                       help="particle display mode (spheres)")
    movie.add_argument("--look", choices=("sample", "thesis"), default="sample",
                       help="sample: grey background, colour ramp; thesis: cream, blue (sample)")
    movie.add_argument("--color", choices=("auto", "index", "speed", "density", "pressure"),
                       default="auto", help="colour by a field, one range for the whole movie "
                                            "(auto: the sample's ramp for DEM, speed for SPH)")
    movie.add_argument("--gl", choices=("auto", "osmesa", "egl"), default=None,
                       help="off-screen OpenGL, as for snapshot")
    movie.set_defaults(func=cmd_movie)

    validate = sub.add_parser("validate", help="SPH validations: the thesis's table, a "
                              "hydrostatic tank, the dam break against Koshizuka & Oka, and "
                              "cases with exact solutions")
    validate.add_argument("case", choices=VALIDATIONS,
                          help="thesis: the thesis's static tank against its table; "
                               "hydrostatic: pressure against rho g depth; dambreak: the front "
                               "against Koshizuka & Oka; taylor-green, poiseuille, couette, "
                               "drop: errors against the exact solutions (particles/exact.py), "
                               "the line judged at the finest --resolution")
    validate.add_argument("--backend", choices=BACKENDS, default="auto")
    validate.add_argument("--fast", action="store_true", help=FAST_HELP)
    validate.add_argument("--stencil", type=int, choices=(1, 2), default=1,
                          help="2: with --fast, cells of half the kernel support and the 125 "
                               "around (25 in 2D); 1: cells of the support, 27 (9) (default)")
    validate.add_argument("--skin", type=float, default=None, metavar="F", help=SKIN_HELP)
    validate.add_argument("--resolution", type=_resolutions, action="append", default=None,
                          help="particles over the depth (hydrostatic), across L (dambreak), "
                               "per side (taylor-green), across the channel (poiseuille, "
                               "couette) or the radius (drop); several as 20,40,80 or by "
                               "repeating the option (default: the scene's own, 32 for "
                               "taylor-green, 20 for the others)")
    validate.add_argument("--dt", type=_positive_float, default=None,
                          help="fixed time step in s (default: variable, CFL 0.2); a step above "
                               "the stable limit is refused unless --allow-unstable-dt")
    validate.add_argument("--allow-unstable-dt", action="store_true",
                          help="run a --dt above the stable limit (a stability study: the run "
                               "stops with the step, particle and quantity where it diverges)")
    validate.add_argument("--slab", action="store_true",
                          help="dambreak: in 3D, a thin slab periodic in z (quasi-2D) instead "
                               "of the 2D plane")
    validate.add_argument("--json", metavar="FILE", help="write the results as JSON")
    validate.add_argument("--plot", metavar="FILE", help="write a plot (PNG)")
    validate.add_argument("--quiet", action="store_true", help="no progress lines")
    validate.add_argument("--from-json", metavar="FILE",
                          help="no run: print and plot the results saved by --json")
    validate.set_defaults(func=cmd_validate)

    doctor = sub.add_parser("doctor", help="what this machine can run (Python, numpy, cupy, "
                            "CUDA, the GPU, OpenGL paths) and the command that adds each "
                            "missing piece")
    doctor.set_defaults(func=cmd_doctor)
    return parser


def main(argv: list[str] | None = None) -> int:
    command = "particles"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:  # bare `particles`: the commands, as a usage error
            parser.print_help(sys.stderr)
            return 2
        command = f"particles {args.command}"
        return args.func(args)
    except BrokenPipeError:  # the reader of our output left (`particles scenes | head`)
        _silence_stdout()
        return 141  # as SIGPIPE would stop a C program
    except (ValueError, TypeError, MemoryError, RuntimeError, OSError) as exc:
        from .transport import LoneFailure, abort_world, launched_rank, met_alone
        alone = met_alone(exc)  # its peers wait in a collective call: it stops them
        if alone and not isinstance(exc, LoneFailure):
            exc = f"process {launched_rank()}: {type(exc).__name__}: {exc}"
        if alone or launched_rank() == 0:  # under MPI all meet a shared error: one line
            print(f"{command}: error: {exc}", file=sys.stderr, flush=True)
        if alone:
            abort_world(2)
        return 2
    except ImportError as exc:  # an optional package missing: which, and how to add it
        from .deps import import_error_message
        print(f"{command}: error: {import_error_message(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        _quietly(lambda: print(f"{command}: interrupted", file=sys.stderr))
        return 130


def _silence_stdout() -> None:
    """stdout pointed at /dev/null, so that the interpreter's flush at exit does not meet the
    closed pipe a second time."""
    import os
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def _quietly(say) -> None:
    """``say()`` with SIGINT ignored meanwhile: a second Ctrl-C gives no traceback."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: signals are not ours to set
        say()
        return
    try:
        say()
    finally:
        signal.signal(signal.SIGINT, old)


if __name__ == "__main__":
    sys.exit(main())
