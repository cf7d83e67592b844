"""``python tests/helpers/mpi_fail.py WHERE RANK ARGS...``: the ``particles`` command with
process RANK of a decomposed run failing at its third step, where its peers are bound for
a collective call: WHERE "hand-over" (the rows handed to the model: a local part of the
step, told to all at the step's agreement), "model-step" (inside SPH's step, before its
dt is reduced over every process: its peers wait in that reduction) or "alone" (before
the step, outside any agreement: its peers wait in the step's exchange), with the lone
failure's grace cut to 2 s. The run must stop on every process rather than hang."""
from __future__ import annotations

import sys

from particles import distributed, transport


def main() -> int:
    where, rank = sys.argv[1], int(sys.argv[2])
    transport.LONE_FAILURE_GRACE = 2.0
    if where == "model-step":
        from mpi4py import MPI

        from particles.models.sph.system import SPHSystem
        owner, name = SPHSystem, "_time_step"
        failing_here = lambda system: (MPI.COMM_WORLD.Get_rank() == rank  # noqa: E731
                                       and system.steps == 2)
    else:
        owner = distributed.DistributedSimulation
        name = {"hand-over": "_hand_over", "alone": "advance"}[where]
        failing_here = lambda sim: sim.transport.rank == rank and sim.model.steps == 2  # noqa: E731
    original = getattr(owner, name)

    def failing(self, *args, **kwargs):
        if failing_here(self):
            raise ValueError(f"a failure injected in {where} on process {rank}")
        return original(self, *args, **kwargs)
    setattr(owner, name, failing)
    from particles.cli import main as particles
    return particles(sys.argv[3:])


if __name__ == "__main__":
    sys.exit(main())
