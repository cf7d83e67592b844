"""The initial states of the cases with exact solutions (particles/exact.py): the
Taylor-Green vortex, Poiseuille and Couette flow between no-slip walls, Monaghan's
elliptical drop. Each is a square lattice of spacing dx, points at (k + 1/2) dx, with the
exact velocity and pressure at t = 0 (the density from the inverse equation of state,
the mass rho dx^d)."""
from __future__ import annotations

import numpy as np

from ... import exact
from .particles import Particles
from .scene import WALL, SPHScene, state_dtype


def _density_of(scene: SPHScene, p: np.ndarray) -> np.ndarray:
    """The inverse EOS in float64: the density whose pressure is p."""
    if scene.eos == "linear":
        return scene.rest_density + p / scene.c0 ** 2
    b = scene.c0 ** 2 * scene.rest_density / scene.tait_gamma
    return scene.rest_density * (p / b + 1.0) ** (1.0 / scene.tait_gamma)


def _grid(nx: int, ny: int, dx: float, x0: float = 0.0, y0: float = 0.0) -> np.ndarray:
    x = x0 + (np.arange(nx) + 0.5) * dx
    y = y0 + (np.arange(ny) + 0.5) * dx
    gx, gy = np.meshgrid(x, y, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def build_case(scene: SPHScene):
    """Particles of ``scene.case`` (2D, the x-y plane)."""
    dx, d = scene.dx, scene.dim
    if d != 2:
        raise ValueError(f"case {scene.case!r} is built in 2D (dim = 2), got dim = {d}")
    nx = int(round(scene.fluid_size[0] / dx))
    ny = int(round(scene.fluid_size[1] / dx))
    walls = np.zeros((0, 2))
    wall_vel = np.zeros((0, 2))
    if scene.case == "taylor-green":
        fluid = _grid(nx, ny, dx)
        u, v = exact.taylor_green_velocity(fluid[:, 0], fluid[:, 1], 0.0, scene.flow_speed,
                                           scene.laminar_nu, scene.fluid_size[0])
        vel = np.stack([u, v], axis=1)
        press = exact.taylor_green_pressure(fluid[:, 0], fluid[:, 1], 0.0, scene.flow_speed,
                                            scene.laminar_nu, scene.rest_density,
                                            scene.fluid_size[0])
    elif scene.case in ("poiseuille", "couette"):
        fluid = _grid(nx, ny, dx)
        vel = np.zeros_like(fluid)
        press = np.zeros(len(fluid))
        nl = scene.wall_layers
        below = _grid(nx, nl, dx, 0.0, -nl * dx)
        above = _grid(nx, nl, dx, 0.0, ny * dx)
        walls = np.concatenate([below, above])
        wall_vel = np.zeros_like(walls)
        wall_vel[len(below):, 0] = scene.wall_speed
    elif scene.case == "drop":
        radius = 0.5 * scene.fluid_size[0]
        lattice = _grid(nx, nx, dx, -radius, -radius)
        fluid = lattice[np.hypot(lattice[:, 0], lattice[:, 1]) < radius]
        a0 = scene.strain_rate
        vel = np.stack([-a0 * fluid[:, 0], a0 * fluid[:, 1]], axis=1)
        press = exact.elliptical_drop_pressure(fluid[:, 0], fluid[:, 1], a0,
                                               scene.rest_density, radius)
    else:
        raise ValueError(f"no initial state for case {scene.case!r}")
    real = state_dtype(scene)
    n_f, n_w = len(fluid), len(walls)
    pos = np.zeros((n_f + n_w, 4), dtype=real)
    pos[:n_f, :2] = fluid
    pos[n_f:, :2] = walls
    pos[:, 3] = 1.0
    velocity = np.zeros((n_f + n_w, 4), dtype=real)
    velocity[:n_f, :2] = vel
    velocity[n_f:, :2] = wall_vel  # a wall's own velocity (PARTICLES_SPH_MOVING_WALLS)
    rho = np.full(n_f + n_w, scene.rest_density, dtype=real)
    rho[:n_f] = _density_of(scene, press)
    mass = np.full(n_f + n_w, scene.rest_density * dx ** d, dtype=real)
    mass[:n_f] = _density_of(scene, press) * dx ** d
    ptype = np.zeros(n_f + n_w, dtype=np.uint32)
    ptype[n_f:] = WALL
    layer = np.full(n_f + n_w, -1, dtype=np.int32)
    layer[:n_f] = 0
    info = {"num_fluid": n_f, "num_wall": n_w, "counts": [nx, ny], "case": scene.case,
            "origin": [0.0, 0.0, 0.0], "period_z": 0.0}
    return Particles(pos, velocity, rho, mass, ptype, layer, info)


def case_counts(scene: SPHScene) -> tuple[int, int]:
    """(fluid, wall) particles of a case, without building it (a scene file's checks)."""
    dx = scene.dx
    nx = int(round(scene.fluid_size[0] / dx))
    ny = int(round(scene.fluid_size[1] / dx))
    if scene.case == "drop":
        radius = 0.5 * scene.fluid_size[0]
        c = -radius + (np.arange(nx) + 0.5) * dx
        # per lattice row, the columns inside the circle (O(n) memory at any resolution)
        inside = np.searchsorted(c, 0.0) - np.searchsorted(
            c, -np.sqrt(np.maximum(radius ** 2 - c * c, 0.0)), side="right")
        return int(2 * inside[np.abs(c) < radius].sum()), 0
    walls = 2 * scene.wall_layers * nx if scene.case in ("poiseuille", "couette") else 0
    return nx * ny, walls


def case_extent(scene: SPHScene) -> np.ndarray:
    """Two corner points (2, 4) of a case's particles at t = 0, for grid_for."""
    size, nl = scene.fluid_size, scene.wall_layers * scene.dx
    if scene.case == "drop":
        r = 0.5 * size[0]
        return np.array([[-r, -r, 0.0, 1.0], [r, r, 0.0, 1.0]])
    if scene.case in ("poiseuille", "couette"):
        return np.array([[0.0, -nl, 0.0, 1.0], [size[0], size[1] + nl, 0.0, 1.0]])
    return np.array([[0.0, 0.0, 0.0, 1.0], [size[0], size[1], 0.0, 1.0]])
