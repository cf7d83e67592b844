"""The SPH step's state on the device: its clock and its divergence record.

The time step is computed and applied where the particles are (sphTimeStepD), so a
captured step needs nothing from the host and the host reads nothing back per step.
Both live in one small buffer (``StepRecord``), read back in one copy every few
steps. The indices below are the kernels' (kernels/sph_step.cuh), checked by a test.

clock (float64): the time after the last step, its dt, the steps done, the velocity
factor of the settling phase for that step (1 outside it), and whether that step was
Verlet's corrective (first-order) step.

status (uint32): the step of the first failure (0: none), then per checked quantity
the smallest index of a particle out of range and how many are, the quantity and the
particle reported, and whether the step's CFL maxima were not finite (then its dt is 0,
the integrators leave the state as it was, and the failure is put down to the first
particle quantity out of range, else to the acceleration); status_value (float64): the
value reported (up to three components) and the time of that step.
"""
from __future__ import annotations

import numpy as np

CLOCK_TIME, CLOCK_DT, CLOCK_STEP, CLOCK_SETTLE, CLOCK_EULER = 0, 1, 2, 3, 4
CLOCK_SIZE = 8

# checked quantities, in the order a step reports them; ACCELERATION is the time step's
QUANTITIES = ("density", "position", "velocity", "position (outside the domain)",
              "acceleration")
Q_DENSITY, Q_POSITION, Q_VELOCITY, Q_OUTSIDE, Q_ACCELERATION = range(5)
CHECKED = 4  # the per-particle quantities sphCheckD looks at
STATUS_STEP = 0
STATUS_FIRST = 1                  # + quantity: smallest bad particle index
STATUS_COUNT = STATUS_FIRST + CHECKED  # + quantity: how many are bad
STATUS_QUANTITY = STATUS_COUNT + CHECKED
STATUS_PARTICLE = STATUS_QUANTITY + 1
STATUS_PENDING = STATUS_PARTICLE + 1  # 1: this step's CFL maxima were not finite
STATUS_SIZE = 16
NO_PARTICLE = 0xFFFFFFFF
VALUE_TIME = 3
VALUE_SIZE = 4


class StepRecord:
    """clock, status and status_value as views of one buffer of the backend."""

    BYTES = 8 * CLOCK_SIZE + 8 * VALUE_SIZE + 4 * STATUS_SIZE

    def __init__(self, xp):
        self.buffer = xp.zeros(self.BYTES, dtype=np.uint8)
        self.clock, self.status_value, self.status = split(self.buffer)
        self.reset()

    def reset(self, time: float = 0.0, steps: int = 0, dt: float = 0.0) -> None:
        """The clock at ``time`` after ``steps`` steps, the last of ``dt``; no failure."""
        self.clock[...] = 0.0
        self.clock[CLOCK_TIME] = time
        self.clock[CLOCK_DT] = dt
        self.clock[CLOCK_STEP] = steps
        self.clock[CLOCK_SETTLE] = 1.0
        self.status_value[...] = 0.0
        self.status[...] = 0
        self.status[STATUS_FIRST:STATUS_FIRST + CHECKED] = NO_PARTICLE


def split(buffer):
    """(clock, status_value, status) views of a StepRecord buffer (host or device)."""
    a = 8 * CLOCK_SIZE
    b = a + 8 * VALUE_SIZE
    return (buffer[:a].view(np.float64), buffer[a:b].view(np.float64),
            buffer[b:b + 4 * STATUS_SIZE].view(np.uint32))
