"""Random SPH states for twin tests: sorted arrays and cell lists built by the reference."""
from __future__ import annotations

import numpy as np

from particles.backends.reference import ReferenceBackend
from particles.models import sph


def hydrostatic_text(*sph_lines: str) -> str:
    """The built-in hydrostatic scene file with ``sph_lines`` added to its [sph] table."""
    from particles.scene import builtin_text
    return builtin_text("hydrostatic").replace(
        'kernel = "wendland"', "\n".join(('kernel = "wendland"',) + sph_lines))


def random_state(kernel: str = "wendland", dim: int = 3, eos: str = "tait", n: int = 3000,
                 seed: int = 0, wall_fraction: float = 0.2, viscosity: float = 0.05,
                 delta: float = 0.1, periodic: bool = False, real=np.float32,
                 stencil: int = 1):
    """A scene's parameters with particles at random in a box a few supports wide.
    ``periodic``: a 3D slab periodic in z, z at random over the whole period [0, P) (so
    about half the neighbours lie across the seam); ``ref`` then has the periodic flag.
    ``real``: the state's dtype; np.float64 draws it in float64 (not float32 values) and
    gives ``ref`` the flag PARTICLES_SPH_FLOAT64. ``stencil`` 2: the grid of half the support
    and the flag PARTICLES_SPH_STENCIL=2 (``flags`` holds the flags given)."""
    rng = np.random.default_rng(seed)
    scene = sph.SPHScene(name="random", dim=3 if periodic else dim, dx=0.05,
                         kernel=kernel, h_factor=1.3 if kernel != "lucy" else 2.0, eos=eos,
                         sound_speed=30.0, visc_alpha=viscosity, delta_sph=delta,
                         wall_layers=0, tank_size=(0.0, 0.0, 0.0), periodic_z=periodic)
    dim = scene.dim
    side = 6 * scene.support
    pos = np.zeros((n, 4), dtype=real)
    pos[:, :dim] = rng.uniform(0.0, side, size=(n, dim))
    if periodic:
        pos[:, 2] = rng.uniform(0.0, scene.period_z, size=n)
        pos[:4, 2] = [0.0, 0.0, np.nextafter(real(scene.period_z), real(0)), 1e-7]
    pos[:, 3] = 1.0
    vel = np.zeros((n, 4), dtype=real)
    vel[:, :dim] = rng.normal(0.0, 1.0, size=(n, dim))
    rho = rng.uniform(950.0, 1050.0, n).astype(real)
    mass = (rng.uniform(0.9, 1.1, n) * 1000.0 * scene.dx ** dim).astype(real)
    ptype = (rng.uniform(size=n) < wall_fraction).astype(np.uint32)
    origin, cell, sides = sph.grid_for(scene, pos, stencil=stencil)
    params = sph.sim_params(scene, n, origin, cell, sides, stencil)
    flags = {"PARTICLES_SPH_PERIODIC": 1} if periodic else {}
    if real == np.float64:
        flags["PARTICLES_SPH_FLOAT64"] = 1
    if stencil != 1:
        flags["PARTICLES_SPH_STENCIL"] = stencil
    ref = ReferenceBackend(flags or None)
    ref.set_parameters(params)
    return {"scene": scene, "params": params, "ref": ref, "flags": flags,
            **sorted_state(ref, sides, pos, vel, rho, mass, ptype)}


def sorted_state(ref: ReferenceBackend, sides, pos, vel, rho, mass, ptype) -> dict:
    """The unsorted arrays with their hash, sort, reorder and cell lists on the reference's
    grid (``sides``), and the EOS pressures in sorted order."""
    n = len(pos)
    num_cells = sides[0] * sides[1] * sides[2]
    h = np.empty(n, np.uint32)
    idx = np.empty(n, np.uint32)
    ref.calc_hash(h, idx, pos, n)
    h, idx = ref.sort_particles(h, idx, n)
    cs = np.full(num_cells, 0xFFFFFFFF, np.uint32)
    ce = np.zeros(num_cells, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(cs, ce, spos, svel, h, idx, pos, vel, n, num_cells)
    srho, smass, stype = np.empty_like(rho), np.empty_like(mass), np.empty_like(ptype)
    spress = np.empty_like(rho)
    ref.sph_reorder(srho, smass, stype, spress, idx, rho, mass, ptype, n)
    return {"n": n, "num_cells": num_cells, "sides": tuple(sides),
            "pos": pos, "vel": vel, "rho": rho, "mass": mass, "ptype": ptype,
            "index": idx, "cell_start": cs, "cell_end": ce, "sorted_pos": spos,
            "sorted_vel": svel, "sorted_rho": srho, "sorted_mass": smass,
            "sorted_type": stype, "sorted_press": spress}


def periodic_xy_state(kernel: str = "wendland", dim: int = 2, eos: str = "tait",
                      n: int = 1500, seed: int = 0, wall_fraction: float = 0.2,
                      moving_walls: bool = False, nu: float = 0.05, stencil: int = 1):
    """Particles at random in a box periodic in x and y (period P = 4 kernel supports, so
    about half the neighbours lie across a seam; z, in 3D, not periodic), the grid and
    SimParams the scene code gives such a case, no-slip walls and the laminar term on;
    ``moving_walls``: the wall particles' velocities are their own (the flag
    PARTICLES_SPH_MOVING_WALLS), else 0. ``ref`` has the same flags. ``stencil`` 2: cells
    of half the support (8 per period) and PARTICLES_SPH_STENCIL=2."""
    rng = np.random.default_rng(seed)
    h_factor = 1.3 if kernel != "lucy" else 2.0
    dx = 0.05
    support = h_factor * dx * (1.0 if kernel == "lucy" else 2.0)
    period = round(4 * support / dx + 0.5) * dx
    scene = sph.SPHScene(name="random-periodic", dim=dim, dx=dx, kernel=kernel,
                         h_factor=h_factor, eos=eos, sound_speed=30.0, visc_alpha=0.05,
                         delta_sph=0.1, wall_layers=0, tank_size=(0.0, 0.0, 0.0),
                         fluid_size=(period, period, 0.0), case="taylor-green",
                         periodic=("x", "y"), laminar_nu=nu, wall_no_slip=True,
                         body_force=(0.3, -9.8, 0.1 if dim == 3 else 0.0))
    pos = np.zeros((n, 4), dtype=np.float32)
    pos[:, :2] = rng.uniform(0.0, period, size=(n, 2))
    if dim == 3:
        pos[:, 2] = rng.uniform(0.0, 3 * support, size=n)
    pos[:4, :2] = [[0.0, 0.0], [np.nextafter(np.float32(period), np.float32(0)), 0.0],
                   [0.0, np.nextafter(np.float32(period), np.float32(0))], [1e-7, 1e-7]]
    pos[:, 3] = 1.0
    vel = np.zeros((n, 4), dtype=np.float32)
    vel[:, :dim] = rng.normal(0.0, 1.0, size=(n, dim))
    rho = rng.uniform(950.0, 1050.0, n).astype(np.float32)
    mass = (rng.uniform(0.9, 1.1, n) * 1000.0 * dx ** dim).astype(np.float32)
    ptype = (rng.uniform(size=n) < wall_fraction).astype(np.uint32)
    if not moving_walls:
        vel[ptype == 1] = 0.0
    origin, cell, sides = sph.grid_for(scene, pos, stencil=stencil)
    params = sph.sim_params(scene, n, origin, cell, sides, stencil)
    params.sphWallNoSlip = 1
    flags = {"PARTICLES_SPH_PERIODIC": 1, "PARTICLES_SPH_LAMINAR": 1,
             "PARTICLES_SPH_MOVING_WALLS": int(moving_walls)}
    if stencil != 1:
        flags["PARTICLES_SPH_STENCIL"] = stencil
    ref = ReferenceBackend(flags)
    ref.set_parameters(params)
    return {"scene": scene, "params": params, "ref": ref, "flags": flags, "period": period,
            **sorted_state(ref, sides, pos, vel, rho, mass, ptype)}


LIST = "PARTICLES_SPH_NEIGHBOUR_LIST"


def listed_state(periodic: str | None, dim: int, skin: float, n: int = 500, seed: int = 0,
                 **kw):
    """A random state on the grid of a neighbour list's radius (cells of (1 + skin) 2h), its
    cell ranges, and two references with particle shifting: ``cells`` (the cell walk) and
    ``listed`` (the list's flag). ``periodic``: None, "z" (a slab periodic in z) or "xy" (a
    box periodic in x, y); ``kw`` go to random_state or periodic_xy_state. Returns (scene,
    radius, refs, state); state["flags"]: the cell walk's flags."""
    if periodic == "xy":
        st = periodic_xy_state(dim=dim, n=n, seed=seed, **kw)
    else:
        st = random_state(dim=dim, n=n, seed=seed, periodic=periodic == "z", **kw)
    scene = st["scene"]
    radius = scene.support * (1 + skin)
    origin, cell, sides = sph.grid_for(scene, st["pos"], radius=radius)
    assert cell >= radius * (1 - 1e-9)
    params = sph.sim_params(scene, n, origin, cell, sides)
    params.sphWallNoSlip = st["params"].sphWallNoSlip
    refs = {}
    flags = dict(st["flags"], PARTICLES_SPH_SHIFTING=1)
    for name, extra in (("cells", {}), ("listed", {LIST: 1})):
        refs[name] = ReferenceBackend(dict(flags, **extra))
        refs[name].set_parameters(params)
    state = sorted_state(refs["cells"], sides, st["pos"], st["vel"], st["rho"], st["mass"],
                         st["ptype"])
    state.update(params=params, flags=flags)
    return scene, radius, refs, state


def build_list(ref, state, radius):
    """The list's three passes on the twin: counts, offsets, slots (poisoned first)."""
    n = state["n"]
    count = np.full(n + 1, 0xDEADBEEF, np.uint32)
    count[n] = 0  # as the system holds it: the scan's last entry becomes the total
    offsets = np.full(n + 1, 0xDEADBEEF, np.uint32)
    ref.sph_list_count(count, state["sorted_pos"], state["cell_start"], state["cell_end"],
                       radius, n)
    ref.sph_list_offsets(offsets, count, None, n)
    entries = np.full(int(offsets[n]) + 7, 0xDEADBEEF, np.uint32)
    ref.sph_list_fill(entries, offsets, state["sorted_pos"], state["cell_start"],
                      state["cell_end"], radius, n)
    return count, offsets, entries
