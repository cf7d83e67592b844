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
    system = ParticleSystem(args.n, args.grid, backend=args.backend, particle_radius=args.radius,
                            cuda_graph=args.graph)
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
    bench.add_argument("--graph", action="store_true",
                       help="replay each step as a captured CUDA graph (GPU only)")
    bench.set_defaults(func=cmd_bench)

    run = sub.add_parser("run", help="run a scene and print its progress")
    run.add_argument("scene", nargs="?", default="default")
    run.add_argument("--steps", type=int, default=200)
    run.add_argument("--backend", choices=BACKENDS, default="auto")
    run.set_defaults(func=cmd_run)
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
