"""The built-in SPH cases as functions of their resolution.

Each case is its scene file, particles/scenes/NAME.toml, the one source of its numbers:
the function loads the file and changes only what its arguments change (the spacing dx,
the lengths that scale with the case's size, the times that follow from that size), by
the formulas the file's comments give. At the file's own resolution and size it returns
the file's scene (tests/test_scene.py checks both).
"""
from __future__ import annotations

import inspect
import math

import numpy as np

from ..models.sph import SPHScene
from .loader import load_scene

# the dam break runs to T = t sqrt(2 g / L) = 2.6, just past the last of the experiment's
# front points that the validation compares (T <= 2.5)
DAMBREAK_END_T = 2.6


def thesis_tank() -> SPHScene:
    """The thesis's static case (thesis-tank.toml): 1000 particles (10 per axis) in the 2 m
    cube, Lucy at h = 2 dx, P = Cs^2 (rho - rho_0) with Cs = 100, gamma = 9800, g = 9.8."""
    return load_scene("thesis-tank").sph


def hydrostatic(resolution: int = 20, height: float = 1.0) -> SPHScene:
    """Water at rest in an open tank (hydrostatic.toml: 2D, width = depth H, the tank 1.2 H
    high), ``resolution`` particles deep: dx = H / resolution. ``height`` H scales the block
    and the tank. The run lasts 3 sqrt(H / g): first 2 sqrt(H / g) of velocity relaxation
    with tau = H / c0 (the start's acoustic transient, whose velocity of 0.2 % sqrt(gH)
    already means 2 % of rho0 g H in pressure), then the water runs free.

    The file's h = 1.5 dx: the lattice's gradient consistency
    sum_j V_j (r_j - r_i) grad_i W_ij is 0.9974 of the identity there (0.9922 at
    sqrt(2) dx), which sets the settled dp/dz."""
    resolution = _check_resolution(resolution)
    scene = _rescaled(load_scene("hydrostatic").sph, height, resolution, axis=1)
    g = scene.gravity
    return scene.replace(t_end=3.0 * math.sqrt(height / g),
                         settle_time=2.0 * math.sqrt(height / g), settle_tau=height / scene.c0)


def dambreak(resolution: int = 20, length: float | None = None,
             slab: bool = False) -> SPHScene:
    """A column L wide and 2L high at the left end of a tank 4L long (dambreak.toml: 2D,
    Koshizuka & Oka); ``resolution`` particles across L: dx = L / resolution. The
    experiment's scale and fluid: L = 0.146 m (``length``, default the file's, scales the
    column and the tank), water (laminar viscosity nu = 1e-6 m^2/s) on no-slip walls
    (Adami's mirrored velocities). c0 = 10 sqrt(2 g H), H = 2L (Monaghan's rule c0 = 10
    v_ref with v_ref = sqrt(2 g H), the free-fall speed from the column's top: Mach <= 0.1)
    and Monaghan alpha = 0.1, as PySPH's WCSPH dam_break_2d example that compares with the
    same data (docs/SPH.md). The run lasts T = t sqrt(2 g / L) = 2.6.

    ``slab``: the same in 3D (dambreak-slab.toml), quasi-2D: a thin slab periodic in z
    (``period_layers`` layers, the period four kernel supports), walls around x and y
    only, the same h."""
    resolution = _check_resolution(resolution)
    if not isinstance(slab, bool):
        raise TypeError(f"slab must be True or False, got {slab!r}")
    scene = load_scene("dambreak-slab" if slab else "dambreak").sph
    length = scene.fluid_size[0] if length is None else length
    scene = _rescaled(scene, length, resolution, axis=0)
    return scene.replace(t_end=DAMBREAK_END_T / math.sqrt(2.0 * scene.gravity / length))


def dambreak_slab(resolution: int = 20, length: float | None = None) -> SPHScene:
    """``dambreak`` as a quasi-2D slab periodic in z (``dambreak(..., slab=True)``)."""
    return dambreak(resolution, length, slab=True)


def dambreak_lobovsky(resolution: int = 30) -> SPHScene:
    """Lobovsky et al.'s dam break (dambreak-lobovsky.toml: 2D, a column 0.6 m long and H =
    0.3 m high in a tank 1.61 m long, probes on the downstream wall), ``resolution``
    particles across H: dx = H / resolution. The tank holds round(1.61 m / dx) spacings; a
    probe on the file's wall (x = 1.61 m) stays on the built wall where that rounds (a
    resolution that is not a multiple of 30)."""
    resolution = _check_resolution(resolution)
    scene = load_scene("dambreak-lobovsky").sph
    dx = scene.fluid_height / resolution
    wall, built = scene.tank_size[0], round(scene.tank_size[0] / dx) * dx
    probes = tuple((name, (built if x == wall else x, y, z))
                   for name, (x, y, z) in scene.probes)
    return scene.replace(dx=dx, probes=probes)


def taylor_green(resolution: int = 32, reynolds: float | None = None) -> SPHScene:
    """The Taylor-Green vortex (taylor-green.toml: the unit box periodic in x and y, U = 1,
    Re = 100), ``resolution`` particles per side: dx = L / resolution. ``reynolds`` sets
    nu = U L / Re."""
    resolution = _check_resolution(resolution)
    scene = load_scene("taylor-green").sph
    side = scene.fluid_size[0]
    scene = scene.replace(dx=side / resolution)
    if reynolds is not None:
        if not (isinstance(reynolds, (int, float)) and math.isfinite(reynolds) and reynolds > 0):
            raise ValueError(f"reynolds must be a number > 0, got {reynolds!r}")
        scene = scene.replace(laminar_nu=scene.flow_speed * side / reynolds)
    return scene


def poiseuille(resolution: int = 20) -> SPHScene:
    """Poiseuille flow (poiseuille.toml: plates L = 1 mm apart, periodic in x over L, body
    force 2e-4 m/s^2), ``resolution`` particles across L: dx = L / resolution."""
    return _channel("poiseuille", resolution)


def couette(resolution: int = 20) -> SPHScene:
    """Couette flow (couette.toml: plates L = 1 mm apart, the upper one at 2.5e-5 m/s),
    ``resolution`` particles across L: dx = L / resolution."""
    return _channel("couette", resolution)


def drop(resolution: int = 20) -> SPHScene:
    """Monaghan's elliptical drop (drop.toml: R = 1 m, A0 = 100 1/s, to t = 0.0076 s),
    ``resolution`` particles across R: dx = R / resolution."""
    resolution = _check_resolution(resolution)
    scene = load_scene("drop").sph
    return scene.replace(dx=0.5 * scene.fluid_size[0] / resolution)


def _channel(name: str, resolution: int) -> SPHScene:
    resolution = _check_resolution(resolution)
    scene = load_scene(name).sph
    return scene.replace(dx=scene.fluid_size[1] / resolution)


SCENES = {"thesis-tank": thesis_tank, "hydrostatic": hydrostatic, "dambreak": dambreak,
          "dambreak-slab": dambreak_slab, "dambreak-lobovsky": dambreak_lobovsky,
          "taylor-green": taylor_green,
          "poiseuille": poiseuille, "couette": couette, "drop": drop}


def default_resolution(name: str) -> int:
    """The resolution case ``name``'s scene file has (its function's default), the one that
    `particles validate NAME` runs when no --resolution is given."""
    if name not in SCENES or name == "thesis-tank":
        raise ValueError(f"case must be one of {sorted(set(SCENES) - {'thesis-tank'})}, "
                         f"got {name!r}")
    return inspect.signature(SCENES[name]).parameters["resolution"].default


def _rescaled(scene: SPHScene, size: float, resolution: int, axis: int) -> SPHScene:
    """``scene`` with the fluid block's side along ``axis`` made ``size``, the block's other
    sides and the tank's in proportion (as multiples of that side: 4 L is 4.0 * L exactly),
    and dx = size / resolution."""
    side = scene.fluid_size[axis]
    return scene.replace(dx=size / resolution,
                         fluid_size=tuple(v / side * size for v in scene.fluid_size),
                         tank_size=tuple(v / side * size for v in scene.tank_size))


def _check_resolution(resolution) -> int:
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)):
        raise TypeError(f"resolution must be an integer, got {resolution!r}")
    if not 4 <= resolution <= 2000:
        raise ValueError(f"resolution must be in [4, 2000] particles, got {resolution}")
    return int(resolution)
