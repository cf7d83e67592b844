"""Model flags: the ``-D`` options that decide which terms the kernels contain.

A scene names the physics it uses (particles/scene.py); those choices become
RawModule options (one compiled module per option set, cached) and the NumPy
reference reads the same dictionary, so both backends leave out the same
terms. A flag that is not given takes its default here, which is also the
default in the CUDA headers: with no flags at all the kernels are today's.
"""
from __future__ import annotations

import numpy as np

# name -> (default, allowed values, what it switches)
FLAGS: dict[str, tuple[int, tuple[int, ...], str]] = {
    "PARTICLES_COLLIDER": (1, (0, 1), "collideD adds the collider sphere's force"),
    "PARTICLES_SPH": (1, (0, 1), "the SPH kernels are in the module (kernels/sph_*.cuh)"),
    "PARTICLES_SPH_KERNEL": (-1, (-1, 0, 1, 2),
                             "SPH kernel function: -1 cudaParams.sphKernel, 0 Lucy, 1 cubic "
                             "spline, 2 Wendland C2"),
    "PARTICLES_SPH_EOS": (-1, (-1, 0, 1), "equation of state: -1 cudaParams.sphEos, 0 linear, "
                                          "1 Tait"),
    "PARTICLES_SPH_VISCOSITY": (1, (0, 1), "Monaghan's artificial viscosity in collideSPH"),
    "PARTICLES_SPH_DELTA": (1, (0, 1), "delta-SPH density diffusion in collideSPH"),
    "PARTICLES_SPH_WALLS": (1, (0, 1), "wall particles: Adami pressures, wall mass, velocity"),
    "PARTICLES_SPH_LAMINAR": (0, (0, 1), "the laminar viscous term (Lo & Shao) in collideSPH "
                                         "(scenes with laminar_viscosity > 0)"),
    "PARTICLES_SPH_VERLET": (0, (0, 1), "the Verlet integrator's kernel sphVerletD is in the "
                                        "module (scenes with integrator = 'verlet')"),
    "PARTICLES_SPH_ACCUM64": (0, (0, 1), "SPH neighbour sums accumulated in double (precision "
                                         "'mixed'); 0: in float"),
    "PARTICLES_SPH_FLOAT64": (0, (0, 1), "the SPH state and all its arithmetic in double "
                                         "(precision 'float64'; SimParams stays float); 0: float"),
    "PARTICLES_SPH_PERIODIC": (0, (0, 1), "the axes with a period sphPeriodX/Y/Z > 0 are "
                                          "periodic: the minimum image in pair separations, "
                                          "the integrators wrap them (scenes with periodic "
                                          "axes)"),
    "PARTICLES_SPH_MOVING_WALLS": (0, (0, 1), "a wall's vel is its own tangential velocity: "
                                              "the no-slip mirror 2 v_w - v~ (scenes with a "
                                              "moving wall)"),
    "PARTICLES_SPH_SHIFTING": (0, (0, 1), "particle shifting (Lind et al. 2012): sphShiftGradD "
                                          "and sphShiftD are in the module (scenes with "
                                          "shifting > 0)"),
    "PARTICLES_SPH_TRANSPORT": (0, (0, 1), "the background-pressure shift of the transport-"
                                           "velocity formulation (Adami et al. 2013): "
                                           "sphShiftGradD and sphShiftD in that form, and "
                                           "sphVelGradD, sphShiftVelD: the velocity carried "
                                           "along (scenes with transport_pressure > 0)"),
    "PARTICLES_SPH_STENCIL": (1, (1, 2), "the SPH pair kernels' reach in cells: 1, the 27 "
                                         "cells (9 in 2D) of the support around; 2, the 125 "
                                         "(25 in 2D) of half the support (grid mode fast, "
                                         "stencil 2)"),
    "PARTICLES_SPH_NEIGHBOUR_LIST": (0, (0, 1), "the SPH pair kernels walk a per-particle list "
                                                "of candidates within the support and a "
                                                "skin, kept over several steps (grid mode "
                                                "fast, skin); 0: they walk the cells"),
    "PARTICLES_DEM_PERIODIC": (0, (0, 1), "the DEM box's axes with a period sphPeriodX/Y/Z "
                                          "> 0 are periodic: integrateD wraps them, collideD "
                                          "takes the minimum image (DEM scenes with [domain] "
                                          "periodic)"),
    "PARTICLES_WIDE_HASH": (0, (0, 1), "calcGridHash multiplies in 32 bits, not 24: the "
                                       "same keys, grids beyond 2^24 cells (set where one "
                                       "process's grid or a decomposed domain holds more)"),
}


def resolve(defines: dict[str, object] | None) -> dict[str, int]:
    """Every flag with its value: the given ones checked, the others at their defaults."""
    defines = dict(defines or {})
    out = {}
    for name, (default, allowed, _what) in FLAGS.items():
        value = defines.pop(name, default)
        if isinstance(value, bool):
            value = int(value)
        if value not in allowed:
            raise ValueError(f"model flag {name} must be one of {allowed}, got {value!r}")
        out[name] = int(value)
    if defines:
        raise ValueError(f"unknown model flag(s) {sorted(defines)}; known: {sorted(FLAGS)}")
    return out


def options(defines: dict[str, object] | None) -> tuple[str, ...]:
    """The -D options of a flag set, sorted (only the flags that were given)."""
    return tuple(f"-D{k}={int(v)}" for k, v in sorted((defines or {}).items()))


def real_dtype(flags: dict[str, int]) -> type:
    """The kernels' ``real`` for resolved flags: the SPH state's dtype on either backend."""
    return np.float64 if flags["PARTICLES_SPH_FLOAT64"] else np.float32
