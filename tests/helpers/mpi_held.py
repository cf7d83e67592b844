"""Run under mpiexec: a decomposed run's memory per process, and its bits.

``python tests/helpers/mpi_held.py SCENE N STEPS [BACKEND]``: every grid any model of this process
builds is recorded (its particles and cells) while the scene of N particles is built
and stepped STEPS times; process 0 prints one JSON line per process with what it held, and
a count of the grids (re)allocated after the second step (none in a steady state), the
exchange's buffers after the second step (their count of allocations, whether each later
step found the same ones, and on the GPU the memory pool's bytes in use after each step),
and process 0 also steps the scene on one process and says whether the bits agree.
"""
from __future__ import annotations

import json
import sys

import numpy as np

from particles import grid
from particles.distributed import DistributedSimulation
from particles.scene import load_scene
from particles.transport import Transport, world

held = []
_init = grid.NeighbourGrid.__init__


def _recording_init(self, backend, num_particles, sides, *args, **kwargs):
    capacity = kwargs.get("capacity") or num_particles
    held.append((int(max(num_particles, capacity)), int(np.prod(sides))))
    _init(self, backend, num_particles, sides, *args, **kwargs)


grid.NeighbourGrid.__init__ = _recording_init


def main(name: str, n: int, steps: int, backend: str = "numpy") -> None:
    scene = load_scene(name).with_overrides(num_particles=n)
    sim = DistributedSimulation(scene, backend, Transport(world()))
    built = list(held)
    most, grids, allocations, same, used, local = 0, 0, 0, True, [], []
    pool = _pool(sim)
    for k in range(steps):
        sim.advance(1)
        most = max(most, sim.model.num_particles)
        if k == 1:
            grids = len(held)
            allocations = sim.buffers.allocations
            ids = [id(b) for b in sim.buffers.held()]
        elif k > 1:
            same = same and [id(b) for b in sim.buffers.held()] == ids
            if pool is not None:
                used.append(int(pool.used_bytes()))
                local.append(int(sim.model.num_particles))
    report = {"rank": sim.transport.rank, "processes": sim.transport.size,
              "first_grid_particles": built[0][0], "most_grid_particles": max(p for p, _ in held),
              "most_stepped": most, "grids_built_after_two_steps": len(held) - grids,
              "grid_cells": sim.model.grid.num_cells,
              "global_cells": int(np.prod(sim.global_sides)),
              "device_bytes": int(sum(a.nbytes for a in sim.model.device_arrays())),
              "exchange_allocations_after_two_steps": sim.buffers.allocations - allocations,
              "exchange_buffers_kept": same, "pool_used_bytes": used, "local_counts": local,
              "backend": sim.model.backend_name}
    whole = sim.whole_state()
    if whole is not None:
        held.clear()
        one = scene.create_model(backend)
        report["one_process_grid_cells"] = one.grid.num_cells
        report["one_process_bytes"] = int(sum(a.nbytes for a in one.device_arrays()))
        one.advance(steps)
        report["same_bits"] = all(one.backend.to_host(v).tobytes() == whole[k].tobytes()
                                  for k, v in one.particle_arrays().items())
    # gathered and printed by process 0 alone: lines written by several processes at once
    # can interleave on mpiexec's shared stdout
    reports = sim.transport.allgather(report)
    if sim.transport.rank == 0:
        print("\n".join(json.dumps(r) for r in reports), flush=True)


def _pool(sim):
    """CuPy's default memory pool where the model runs on the GPU, else None."""
    if sim.model.backend.xp is np:
        return None
    import cupy
    return cupy.get_default_memory_pool()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), *sys.argv[4:5])
