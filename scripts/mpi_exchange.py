"""The exchange's cost per step of a run decomposed over MPI processes.

Run under MPI, e.g. two processes sharing one GPU::

    mpiexec -n 2 python3 scripts/mpi_exchange.py --backend cuda

For the DEM sample's scene at ``--dem-n`` particles (grid ``--dem-grid``, radius 1/grid:
the box filled as the sample's block fills it) and the dam break at ``--sph-resolution``
particles across L: the step on one process alone (process 0, the others waiting), then
decomposed over all of them, timed over ``--steps`` steps after a warm-up: ms per step, the
part spent in the exchange by the process that spent the most, split into its parts
(pack: the rows gathered into chunks with the counts swapped; transfer: MPI_Alltoallv, or
with --overlap only its posting; wait: with --overlap, the host's wait for the rows after
the interior's step was queued; unpack: the merge by id and the hand-over to the model;
each part its slowest process's), the halo per process and the bytes each sent per step.
DEM's step is a CUDA graph per process on the GPU (its rows padded to a fixed count; the
captures per process are printed). DEM runs decomposed twice, without and with the
overlap (``--overlap both``, the default; ``on`` or ``off`` for one), so the two lines
show what the overlap hides. A short summary comes last.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from particles.distributed import DistributedSimulation  # noqa: E402
from particles.scene.loader import builtin_text, parse_scene  # noqa: E402
from particles.simulation import Simulation  # noqa: E402
from particles.transport import Transport, world  # noqa: E402


def dem_scene(n: int, grid: int):
    text = builtin_text("default")
    for old, new in (("count = 16384", f"count = {n}"), ("grid_size = 64", f"grid_size = {grid}"),
                     ("particle_radius = 0.015625 ", f"particle_radius = {1.0 / grid!r} ")):
        if old not in text:
            raise RuntimeError(f"the default scene changed: {old!r} not found")
        text = text.replace(old, new)
    return parse_scene(text, f"default scene, {n} particles, grid {grid}")


def sph_scene(resolution: int):
    text = builtin_text("dambreak")
    old = "spacing = 0.007299999999999999"  # L / 20
    if old not in text:
        raise RuntimeError(f"the dambreak scene changed: {old!r} not found")
    return parse_scene(text.replace(old, f"spacing = {0.146 / resolution!r}"),
                       f"dambreak scene, resolution {resolution}")


def _sync(sim) -> None:
    sim.model.synchronize()


def one_process(scene, backend: str, steps: int, transport) -> float | None:
    """ms per step of the one-process run, on process 0 (None elsewhere)."""
    result = None
    if transport.is_root:
        sim = Simulation(scene, backend)
        sim.advance(3)
        _sync(sim)
        t0 = time.perf_counter()
        sim.advance(steps)
        _sync(sim)
        result = 1e3 * (time.perf_counter() - t0) / steps
        del sim
    transport.barrier()
    return result


def decomposed(scene, backend: str, steps: int, transport, overlap: bool = False) -> dict:
    sim = DistributedSimulation(scene, backend, transport, overlap=overlap)
    sim.advance(3)
    sent0 = transport.bytes_sent
    seconds, exchange = sim.timed_advance(steps)
    sent = transport.allgather((transport.bytes_sent - sent0) / steps)
    halo = transport.allgather(sim.halo_particles)
    owned = transport.allgather(sim.owned_count)
    return {"ms": 1e3 * seconds, "exchange_ms": 1e3 * exchange, "halo": halo, "owned": owned,
            "bytes_per_step": sent, "note": sim.backend_note, "n": sim.num_particles,
            "split_ms": {k: 1e3 * v for k, v in sim.exchange_split.items()},
            "captures": transport.allgather(sim.captures) if sim.padded else None,
            "overlap": overlap}


def _split(r) -> str:
    return ", ".join(f"{k} {v:.3f}" for k, v in r["split_ms"].items()) + " ms"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--backend", default="auto", choices=("auto", "cuda", "numpy"))
    parser.add_argument("--dem-n", type=int, default=1 << 20)
    parser.add_argument("--dem-grid", type=int, default=128)
    parser.add_argument("--sph-resolution", type=int, default=200)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--models", default="dem,sph", help="dem, sph or both (dem,sph)")
    parser.add_argument("--overlap", choices=("both", "on", "off"), default="both",
                        help="DEM decomposed without and with the overlap (both), or one")
    args = parser.parse_args(argv)
    comm = world()
    if comm is None:
        print("run this under MPI with two or more processes: mpiexec -n 2 python3 "
              "scripts/mpi_exchange.py ...", file=sys.stderr)
        return 2
    transport = Transport(comm)
    root = transport.is_root
    rows = []
    for kind in args.models.split(","):
        scene = dem_scene(args.dem_n, args.dem_grid) if kind == "dem" else \
            sph_scene(args.sph_resolution)
        single = one_process(scene, args.backend, args.steps, transport)
        modes = {"both": (False, True), "on": (True,), "off": (False,)}[args.overlap] \
            if kind == "dem" else (False,)  # SPH's step reduces its dt in its middle
        for overlap in modes:
            result = decomposed(scene, args.backend, args.steps, transport, overlap)
            if root:
                print(f"{kind}: {result['note']}")
                print(f"  one process: {single:.3f} ms per step; {transport.size} processes: "
                      f"{result['ms']:.3f} ms per step, exchange {result['exchange_ms']:.3f} "
                      f"ms ({100 * result['exchange_ms'] / result['ms']:.1f} %): "
                      f"{_split(result)}")
                print(f"  owned {result['owned']}, halo {result['halo']}, bytes sent per step "
                      f"{[int(b) for b in result['bytes_per_step']]}"
                      + (f", the step a CUDA graph per process (captured {result['captures']} "
                         f"times)" if result["captures"] is not None else ""))
                rows.append((kind, result["n"], single, result))
    if root:
        import socket
        print(f"\nsummary ({transport.size} processes on {socket.gethostname()}, "
              f"{args.steps} steps, backend {args.backend}, cuda-aware MPI "
              f"{'yes' if transport.cuda_aware else 'no'}):")
        for kind, n, single, r in rows:
            print(f"  {kind} N={n}{' overlap' if r['overlap'] else ''}: one process "
                  f"{single:.3f} ms/step; decomposed {r['ms']:.3f} "
                  f"ms/step, exchange {r['exchange_ms']:.3f} ms/step "
                  f"({100 * r['exchange_ms'] / r['ms']:.1f} %: {_split(r)}), "
                  f"{max(r['bytes_per_step']) / 2**20:.2f} MiB sent per process and step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
