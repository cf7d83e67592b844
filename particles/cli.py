"""The ``particles`` command: ``bench`` (the sample's benchmark mode) and ``run``."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .backends import BACKENDS
from .system import ParticleSystem

SAMPLE_TIMESTEP = 0.5
BENCH_LINE = ("particles, Throughput = %.4f KParticles/s, Time = %.5f s, Size = %u particles, "
              "NumDevsUsed = %u, Workgroup = %u")


def time_updates(system: ParticleSystem, iterations: int, dt: float = SAMPLE_TIMESTEP,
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
    system = ParticleSystem(args.n, args.grid, backend=args.backend, particle_radius=args.radius)
    print(system.backend_note, file=sys.stderr)
    system.reset("grid")
    print(f"Run {system.num_particles} particles simulation for {args.i} iterations...\n")
    seconds = time_updates(system, args.i, warmup=0 if system.backend_name == "numpy" else 10)
    print(BENCH_LINE % (1.0e-3 * system.num_particles / seconds, seconds, system.num_particles, 1, 0))
    return 0


def cmd_run(args) -> int:
    if args.scene != "default":
        raise ValueError(f"scene must be 'default' (the sample's 16384-particle block); "
                         f"got {args.scene!r}")
    system = ParticleSystem(16384, 64, backend=args.backend)
    print(system.backend_note)
    system.reset("grid")
    report_every = max(1, args.steps // 10)
    t0 = time.perf_counter()
    for step in range(1, args.steps + 1):
        system.update(SAMPLE_TIMESTEP)
        if step % report_every == 0 or step == args.steps:
            vel = system.get_array("velocity")
            pos = system.get_array("position")
            speed = np.linalg.norm(vel[:, :3], axis=1)
            rate = step * system.num_particles / (time.perf_counter() - t0)
            print(f"step {step:6d}  t = {step * SAMPLE_TIMESTEP:8.1f}  mean height = "
                  f"{pos[:, 1].mean():+.4f}  max speed = {speed.max():.5f}  "
                  f"{rate / 1e3:10.1f} Kparticle-steps/s")
    print(f"largest number of particles in one cell: {system.dump_grid()}")
    return 0


VALIDATIONS = ("thesis", "hydrostatic", "dambreak")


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
            "dambreak": v.dambreak_text}[args.case]
    for r in results:
        print(r["backend"])
        print(text(r))
    if args.plot:
        if args.case == "thesis":
            v.plot_thesis(results[0], args.plot)
        else:
            {"hydrostatic": v.plot_hydrostatic, "dambreak": v.plot_dambreak}[args.case](
                results, args.plot)
    passed = all(r["passed"] for r in results)
    print("validation", args.case, "PASSED" if passed else "FAILED", f"(from {args.from_json})")
    return 0 if passed else 1


def cmd_validate(args) -> int:
    """``particles validate CASE``: prints the comparison; exit 0 when every check passes."""
    from . import validation as v
    if args.plot:
        v._pyplot()  # fail before a long run, not after it, when matplotlib is missing
    if args.from_json:
        return _replot(args, v)
    progress = None if args.quiet else (lambda line: print("  " + line, file=sys.stderr,
                                                           flush=True))
    if args.case == "thesis":
        if args.resolution or args.dt is not None:
            raise ValueError("validate thesis is static and takes no --resolution or --dt "
                             "(the thesis's 10 particles per axis)")
        result = v.validate_thesis(args.backend)
        print(result["backend"])
        print(v.thesis_table_text(result))
        results = [result]
        plot = lambda rs, path: v.plot_thesis(rs[0], path)  # noqa: E731
    else:
        resolutions = [r for group in (args.resolution or [[20]]) for r in group]
        for r in resolutions:
            if not 4 <= r <= 2000:
                raise ValueError(f"--resolution must be in [4, 2000], got {r}")
        run, text, plot = {"hydrostatic": (v.validate_hydrostatic, v.hydrostatic_text,
                                           v.plot_hydrostatic),
                           "dambreak": (v.validate_dambreak, v.dambreak_text,
                                        v.plot_dambreak)}[args.case]
        results = []
        for r in resolutions:
            t0 = time.perf_counter()
            result = run(r, backend=args.backend, progress=progress, fixed_dt=args.dt)
            result["wall_seconds"] = time.perf_counter() - t0
            print(result["backend"])
            print(text(result))
            print(f"({result['wall_seconds']:.1f} s)")
            results.append(result)
    if args.json:
        v.write_json(results[0] if len(results) == 1 else {"case": args.case,
                                                           "runs": results,
                                                           "passed": all(r["passed"] for r in
                                                                         results)},
                     args.json)
    if args.plot:
        plot(results, args.plot)
    passed = all(r["passed"] for r in results)
    print("validation", args.case, "PASSED" if passed else "FAILED")
    return 0 if passed else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="particles", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    bench = sub.add_parser("bench", help="time update() as the sample's -benchmark mode")
    bench.add_argument("-n", type=int, default=16384, help="number of particles (16384)")
    bench.add_argument("--grid", type=int, default=64, help="grid side, a power of two (64)")
    bench.add_argument("--radius", type=float, default=1.0 / 64.0,
                       help="particle radius (1/64); the cell size stays one diameter")
    bench.add_argument("-i", type=int, default=300, help="timed iterations (300)")
    bench.add_argument("--backend", choices=BACKENDS, default="auto")
    bench.set_defaults(func=cmd_bench)

    run = sub.add_parser("run", help="run a scene and print its progress")
    run.add_argument("scene", nargs="?", default="default")
    run.add_argument("--steps", type=int, default=200)
    run.add_argument("--backend", choices=BACKENDS, default="auto")
    run.set_defaults(func=cmd_run)

    validate = sub.add_parser("validate", help="SPH validations: the thesis's table, a "
                              "hydrostatic tank, the dam break against Koshizuka & Oka")
    validate.add_argument("case", choices=VALIDATIONS)
    validate.add_argument("--backend", choices=BACKENDS, default="auto")
    validate.add_argument("--resolution", type=_resolutions, action="append", default=None,
                          help="particles over the depth (hydrostatic) or across L (dambreak); "
                               "several as 20,40,80 or by repeating the option (default 20)")
    validate.add_argument("--dt", type=float, default=None,
                          help="fixed time step in s (default: variable, CFL 0.2); a step above "
                               "the stable limit is refused")
    validate.add_argument("--json", metavar="FILE", help="write the results as JSON")
    validate.add_argument("--plot", metavar="FILE", help="write a plot (PNG)")
    validate.add_argument("--quiet", action="store_true", help="no progress lines")
    validate.add_argument("--from-json", metavar="FILE",
                          help="no run: print and plot the results saved by --json")
    validate.set_defaults(func=cmd_validate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError, MemoryError, RuntimeError) as exc:
        print(f"particles {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"particles {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
