"""SPH cases at the edges, shared by the CPU tests (tests/test_extremes_sph.py, small) and
the GPU tests (tests/gpu/test_extremes_gpu.py, larger): each returns what it saw, and the
tests assert on it."""
from __future__ import annotations

import math

import numpy as np

from particles.backends.reference import ReferenceBackend
from particles.models import sph
from particles.scene import cases


def run_at_dt_multiple(backend: str, multiple: float, steps: int, resolution: int = 6):
    """A hydrostatic tank (no relaxation) stepped at ``multiple`` x the stable limit.

    Returns ("stable", max speed / sqrt(gH)) or ("stopped", SPHDivergence). A step above
    the limit is refused unless the scene allows it (allow_unstable_dt, as a stability
    study does). After every step that did not stop, the whole state must be finite (no
    silent NaN).
    """
    scene = cases.hydrostatic(resolution).replace(settle_time=0.0)
    limit = scene.stable_dt()
    system = sph.SPHSystem(scene.replace(fixed_dt=multiple * limit,
                                         allow_unstable_dt=multiple > 1), backend)
    b = system.backend
    for _ in range(steps):
        try:
            system.step()
        except sph.SPHDivergence as exc:
            return "stopped", exc
        for a in (system.pos, system.vel, system.rho):
            assert bool(b.xp.isfinite(a).all()), f"silent non-finite state at step {system.steps}"
    st = system.host_state()
    f = st["type"] == sph.FLUID
    return "stable", float(np.linalg.norm(st["vel"][f, :3], axis=1).max()
                           / math.sqrt(scene.gravity * scene.fluid_height))


def run_with_state(backend: str, change, steps: int = 50, resolution: int = 6):
    """A settled-start tank whose state ``change(system)`` edits first; stepped until it
    stops (returns the SPHDivergence) or for ``steps`` (returns None), finite throughout."""
    system = sph.SPHSystem(cases.hydrostatic(resolution), backend)
    change(system)
    b = system.backend
    for _ in range(steps):
        try:
            system.step()
        except sph.SPHDivergence as exc:
            return exc
        for a in (system.pos, system.vel, system.rho):
            assert bool(b.xp.isfinite(a).all()), f"silent non-finite state at step {system.steps}"
    return None


def fluid_index(system, k: int = 0) -> int:
    return int(np.nonzero(system.particles.ptype == sph.FLUID)[0][k])


def lattice_state(kind: str = "faces", offset: float = 0.0, n_side: int = 12, dim: int = 3,
                  seed: int = 0, kernel: str = "wendland"):
    """Sorted SPH arrays of particles placed at the edges of the grid's cells:

    "faces": every particle exactly on cell faces (coordinates multiples of the cell size
    from the grid origin, with the grid's far sides among them); "one cell": all in one
    cell; "random": at random. ``offset`` moves everything (large float32 coordinates).
    """
    rng = np.random.default_rng(seed)
    scene = sph.SPHScene(name=kind, dim=dim, dx=0.05, kernel=kernel,
                         h_factor=1.3, eos="tait", sound_speed=30.0, visc_alpha=0.05,
                         delta_sph=0.1, wall_layers=0, tank_size=(0.0, 0.0, 0.0))
    cell = scene.support
    n = n_side ** dim if kind == "faces" else 400
    pos = np.zeros((n, 4), dtype=np.float64)
    if kind == "faces":
        # half-cell steps: every second particle on a face, the others at cell centres
        ax = np.arange(n_side) * (0.5 * cell)
        grids = np.meshgrid(*([ax] * dim), indexing="ij")
        for k in range(dim):
            pos[:, k] = grids[k].ravel()
    elif kind == "one cell":
        pos[:, :dim] = rng.uniform(0.05 * cell, 0.45 * cell, (n, dim))
        pos[: n // 4, :dim] = 0.25 * cell   # a quarter of them on one point
    else:
        pos[:, :dim] = rng.uniform(0.0, 4 * cell, (n, dim))
    pos[:, :dim] += offset
    pos[:, 3] = 1.0
    pos = pos.astype(np.float32)
    origin, _cell, sides = sph.grid_for(scene, pos)
    if kind == "faces":  # an origin on the lattice: particles sit exactly on cell faces
        origin = np.floor(np.asarray(origin, dtype=np.float64) / cell) * cell
        origin[2] = origin[2] if dim == 3 else -0.5 * cell
    params = sph.sim_params(scene, n, origin, cell, sides)
    ref = ReferenceBackend()
    ref.set_parameters(params)
    num_cells = sides[0] * sides[1] * sides[2]
    vel = np.zeros((n, 4), np.float32)
    vel[:, :dim] = rng.normal(0, 0.5, (n, dim))
    rho = rng.uniform(990.0, 1010.0, n).astype(np.float32)
    mass = np.full(n, 1000.0 * scene.dx ** dim, np.float32)
    ptype = np.zeros(n, np.uint32)
    h, idx = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.calc_hash(h, idx, pos, n)
    h, idx = ref.sort_particles(h, idx, n)
    cs, ce = np.full(num_cells, 0xFFFFFFFF, np.uint32), np.zeros(num_cells, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(cs, ce, spos, svel, h, idx, pos, vel, n, num_cells)
    srho, smass, stype = np.empty_like(rho), np.empty_like(mass), np.empty_like(ptype)
    spress = np.empty_like(rho)
    ref.sph_reorder(srho, smass, stype, spress, idx, rho, mass, ptype, n)
    return {"scene": scene, "params": params, "ref": ref, "n": n, "num_cells": num_cells,
            "pos": pos, "vel": vel, "rho": rho, "mass": mass, "ptype": ptype, "index": idx,
            "cell_start": cs, "cell_end": ce, "sorted_pos": spos, "sorted_vel": svel,
            "sorted_rho": srho, "sorted_mass": smass, "sorted_type": stype,
            "sorted_press": ref.sph_pressure(srho), "origin": origin, "cell": cell}


def brute_density(st) -> np.ndarray:
    """sum_j m_j W(|r_ij|) over all pairs in float64 positions, per unsorted slot."""
    ref = st["ref"]
    p = st["pos"][:, :3].astype(np.float64)
    d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))
    w = ref.sph_w(d.astype(np.float32)).astype(np.float64)
    return (w * st["mass"][None, :].astype(np.float64)).sum(1)


def settled_tank(backend: str, resolution: int, steps: int, samples: int = 50) -> dict:
    """A hydrostatic tank stepped ``steps`` times at its stable fixed step (relaxation for
    the scene's settle time, then free). Returns the conservation numbers: total fluid mass
    before/after, the mean fluid density at the end of settling and at the end, the
    mechanical energy sum m (v^2 / 2 + g y) sampled along the run, particles outside."""
    scene = cases.hydrostatic(resolution)
    scene = scene.replace(fixed_dt=scene.stable_dt())
    system = sph.SPHSystem(scene, backend, check_every=max(1, steps // samples))
    b = system.backend
    fluid = system.particles.ptype == sph.FLUID
    mass = system.particles.mass.astype(np.float64)
    m_fluid = mass[fluid]
    settle_steps = int(math.ceil(scene.settle_time / scene.fixed_dt))
    if steps <= settle_steps:
        raise ValueError(f"steps must exceed the {settle_steps} steps of relaxation, got {steps}")
    every = max(1, steps // samples)
    out = {"mass_before": float(b.to_host(system.mass)[fluid].astype(np.float64).sum()),
           "energy": [], "settle_steps": settle_steps, "dt": scene.fixed_dt}
    g, H = scene.gravity, scene.fluid_height
    for k in range(1, steps + 1):
        system.step()
        if k == settle_steps or k % every == 0 or k == steps:
            pos, vel = b.to_host(system.pos), b.to_host(system.vel)
            rho = b.to_host(system.rho)
            e = float(np.sum(m_fluid * (0.5 * (vel[fluid, :3].astype(np.float64) ** 2).sum(1)
                                       + g * pos[fluid, 1])))
            if k >= settle_steps:
                out["energy"].append((k, e))
            if k == settle_steps:
                out["rho_settled"] = float(rho[fluid].astype(np.float64).mean())
    st = system.host_state()
    p = st["pos"][fluid]
    inside = (p[:, 0] > 0) & (p[:, 0] < scene.tank_size[0]) & (p[:, 1] > 0) & \
        (p[:, 1] < scene.tank_size[1])
    out.update(rho_end=float(st["rho"][fluid].astype(np.float64).mean()),
               mass_after=float(b.to_host(system.mass)[fluid].astype(np.float64).sum()),
               outside=int((~inside).sum()), num_fluid=int(fluid.sum()),
               finite=bool(np.isfinite(st["pos"]).all() and np.isfinite(st["vel"]).all()),
               MgH=float(m_fluid.sum() * g * H), steps=system.steps, time=system.time)
    e = np.array([v for _k, v in out["energy"]])
    out["energy_growth_over_MgH"] = float((e.max() - e[0]) / out["MgH"])
    out["energy_range_over_MgH"] = float((e.max() - e.min()) / out["MgH"])
    out["density_drift"] = out["rho_end"] / out["rho_settled"] - 1.0
    return out
