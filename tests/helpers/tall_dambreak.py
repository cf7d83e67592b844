"""``python tests/helpers/tall_dambreak.py OUT STEPS [tall] [BACKEND]``: a small 2D dam
break without walls (8 particles across L) run for STEPS steps, one process or
decomposed under mpiexec, its checkpoint written to OUT. With ``tall`` its tank is 2^21
kernel supports high, so that its grid (and a decomposed process's window of it) holds
more than 2^24 cells; the same keys as the short tank's (y * nx + x), so the same bits.
BACKEND: numpy (the default) or cuda."""
from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np

from particles.distributed import open_simulation
from particles.scene import cases, load_scene

TALL_SUPPORTS = 2.0 ** 21
RESOLUTION = 8  # particles across L: 128 of them, the column six cells high


def scene(tall: bool):
    base = cases.dambreak(RESOLUTION)
    height = TALL_SUPPORTS * base.support if tall else base.tank_size[1]
    sph = dataclasses.replace(base, wall_layers=0, tank_size=(base.tank_size[0], height, 0.0))
    fluid = 1
    for side in sph.fluid_size[:2]:  # the column's lattice: no wall particles
        fluid *= round(side / sph.dx)
    return dataclasses.replace(load_scene("dambreak"), sph=sph, num_particles=fluid,
                               text=f"tall dam break {tall}")


def main() -> int:
    out, steps, rest = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    tall = "tall" in rest
    backend = next((a for a in rest if a != "tall"), "numpy")
    sim = open_simulation(scene(tall), backend)
    sim.advance(steps)
    sim.save_checkpoint(out)
    if hasattr(sim, "slabs"):  # decomposed: each process's window and what it owns
        windows = [int(np.prod(sim.slabs.window(r))) for r in range(sim.transport.size)]
        owned = sim.transport.allgather(sim.owned_count)
        if sim.is_root:
            print(json.dumps({"windows": windows, "owned": owned}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
