"""Run under mpiexec: a decomposed DEM run whose step is keyed for a CUDA graph.

``python tests/helpers/mpi_graph.py SCENE STEPS BACKEND PAD [OVERLAP]``: the scene stepped
STEPS times by DistributedSimulation(pad=PAD, overlap=OVERLAP), PAD 0, 1 or auto (padded
where graphs run), OVERLAP 0 or 1;
process 0 prints one JSON line per process (its captures of the step, the padding column,
the steps it ran padded) and, from process 0, whether the gathered state has the bits of
the same steps on one process.
"""
from __future__ import annotations

import json
import sys

import numpy as np

from particles.distributed import DistributedSimulation
from particles.scene import load_scene
from particles.simulation import Simulation
from particles.transport import Transport, world


def main(path: str, steps: int, backend: str, pad: bool | None, overlap: bool = False) -> None:
    scene = load_scene(path)
    t = Transport(world())
    sim = DistributedSimulation(scene, backend, t, pad=pad, overlap=overlap)
    enabled = 0
    for _ in range(steps):
        sim.advance(1)
        enabled += int(sim.model.grid.capture.enabled)
    graph = sim.model.grid.capture.graph
    report = {"rank": t.rank, "captures": sim.captures, "padded": sim.padded,
              "column": sim._pad_column, "padded_steps": enabled,
              "capacity": int(sim.model.grid.capacity),
              "graph_failure": getattr(graph, "failure", None)}
    whole = sim.whole_state()
    reports = t.allgather(report)
    if t.is_root:
        one = Simulation(scene, backend, cuda_graph=False)
        one.advance(steps)
        mine = one.model.particle_arrays()
        same = all(np.array_equal(np.asarray(whole[k]), one.model.backend.to_host(v))
                   for k, v in mine.items())
        for r in reports:
            print(json.dumps(r))
        print(json.dumps({"same_bits": bool(same)}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3],
         None if sys.argv[4] == "auto" else sys.argv[4] == "1",
         len(sys.argv) > 5 and sys.argv[5] == "1")
