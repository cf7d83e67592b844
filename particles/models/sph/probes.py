"""Pressure probes: the SPH pressure at fixed points, as DualSPHysics's MeasureTool gives it.

At a point x the probe reads the Shepard interpolation of the fluid particles within a
kernel support:

    p(x) = sum_j p_j W(x - x_j) V_j / sum_j W(x - x_j) V_j,    V_j = m_j / rho_j,

where the point is wet, else 0. Wet: the fluid's kernel sum fills at least WET_FRACTION of
the support's room outside the walls, sum_fluid W V >= WET_FRACTION (1 - sum_walls W V):
a point on a wall's face in still water is wet (fluid 1/2, walls 1/2), so is a point in
the corner of the floor and a wall (1/4 and 3/4), while a film or a drop that fills a small
part of the support is not. Walls are not interpolated: the probe reads the fluid's
pressure, as a sensor in the wall does.

Where it runs: the backend finds the candidates (particles inside the probes' box widened
by a support: a few comparisons over the particles and one compaction, on the device with
the cuda backend), and only those few rows are copied to the host, where the sums use the
reference twins of the kernel function (sph_w) and of the equation of state, in float64.
A sample therefore copies a few hundred rows, not the state, and there is no kernel of its
own to keep in step with a twin.
"""
from __future__ import annotations

import numpy as np

from .scene import FLUID

# the share of the support's room outside the walls that fluid must fill at a wet point
# (DualSPHysics's MeasureTool asks sum W V >= 1/2 of points inside the fluid)
WET_FRACTION = 0.5


def _reference(params):
    from ...backends.reference import ReferenceBackend
    ref = ReferenceBackend({"PARTICLES_SPH_FLOAT64": 1})
    ref.set_parameters(params)
    return ref


def probe_pressures(system, points) -> np.ndarray:
    """The pressure (Pa, float64) at each of ``points`` ((k, 3) in m) from ``system``'s
    fluid now (see the module docstring)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(len(points))
    if not len(points):
        return out
    scene, b = system.scene, system._backend
    xp, d, support = b.xp, scene.dim, scene.support
    lo, hi = points.min(axis=0) - support, points.max(axis=0) + support
    pos = system.pos
    near = (pos[:, 0] > lo[0]) & (pos[:, 0] < hi[0])
    for k in range(1, d):
        near &= (pos[:, k] > lo[k]) & (pos[:, k] < hi[k])
    rows = xp.nonzero(near)[0]
    if len(rows) == 0:
        return out
    x = b.to_host(pos[rows])[:, :3].astype(np.float64)
    rho = b.to_host(system.rho[rows]).astype(np.float64)
    mass = b.to_host(system.mass[rows]).astype(np.float64)
    fluid = b.to_host(system.ptype[rows]) == FLUID  # the rows' own (the fast mode permutes)
    ref = _reference(system.params)
    press = ref.sph_pressure(rho)
    vol = mass / rho
    for i, point in enumerate(points):
        r = np.sqrt(((x[:, :d] - point[:d]) ** 2).sum(axis=1))
        wv = ref.sph_w(r) * vol
        wet, walls = wv[fluid].sum(), wv[~fluid].sum()
        if wet > 0 and wet >= WET_FRACTION * max(1.0 - walls, 0.0):
            out[i] = (press[fluid] * wv[fluid]).sum() / wet
    return out
