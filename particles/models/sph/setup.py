"""From an SPHScene to arrays and parameters: the thesis's hydrostatic initial state
(eqs. 3.3-3.6), the particle lattice and walls, the grid, and SimParams."""
from __future__ import annotations

import math

import numpy as np

from ...grid import MAX_DOMAIN_CELLS, MAX_GRID_CELLS
from ...params import Float3, SimParams, Uint3
from .cases import build_case
from .particles import Particles
from .scene import (
    EOSES,
    KERNELS,
    PERIODIC_CELLS_Z,
    STENCILS,
    WALL,
    SPHScene,
    kernel_constant,
    state_dtype,
)

# the drop stretches along y to about 1.95 R by t = 0.0076 s (A0 = 100 1/s): room for 2.5 R
DROP_ROOM = 2.5


# -- the thesis's hydrostatic initial state (eqs. 3.3-3.6) ---------------------------
def hydrostatic_depth(y: np.ndarray, y_top: float, dx: float) -> np.ndarray:
    """dZ = y_top + dx/2 - y: the free surface lies half a spacing above the top layer."""
    return y_top + 0.5 * dx - np.asarray(y, dtype=np.float64)


def hydrostatic_pressure(depth, gamma_w: float) -> np.ndarray:
    """(3.3) P = gamma dZ."""
    return gamma_w * np.asarray(depth, dtype=np.float64)


def hydrostatic_density(depth, scene: SPHScene) -> np.ndarray:
    """(3.4-3.5) the density whose EOS pressure is gamma dZ: linear (rho = (gamma dZ +
    Cs^2 rho_0) / Cs^2) or Tait's inverse."""
    p = hydrostatic_pressure(depth, scene.gamma_w)
    if scene.eos == "linear":
        return (p + scene.c0 ** 2 * scene.rest_density) / scene.c0 ** 2
    b = scene.c0 ** 2 * scene.rest_density / scene.tait_gamma
    return scene.rest_density * (p / b + 1.0) ** (1.0 / scene.tait_gamma)


def hydrostatic_mass(depth, scene: SPHScene) -> np.ndarray:
    """(3.6) m = dx^d rho."""
    return scene.dx ** scene.dim * hydrostatic_density(depth, scene)


# -- particles: Particles (particles.py) ------------------------------------------
def _lattice(counts, dx, origin, dim):
    axes = [origin[k] + (np.arange(counts[k]) + 0.5) * dx for k in range(dim)]
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([m.ravel() for m in mesh], axis=1)
    if dim == 2:
        pts = np.concatenate([pts, np.zeros((len(pts), 1))], axis=1)
    return pts


def _extrude_z(points: np.ndarray, layers: int, dx: float) -> np.ndarray:
    """x-y points (z = 0) repeated on ``layers`` layers z = (k + 1/2) dx, z fastest."""
    out = np.repeat(points, layers, axis=0)
    out[:, 2] = np.tile((np.arange(layers) + 0.5) * dx, len(points))
    return out


def _lattice_part(counts, dx, origin, dim, lo: int, hi: int) -> np.ndarray:
    """Points lo..hi-1 of _lattice(counts, dx, origin, dim), computed alone (the same
    floats: each coordinate is its axis's value)."""
    i = np.arange(lo, hi, dtype=np.int64)
    pts = np.zeros((hi - lo, 3))
    stride = 1
    for k in reversed(range(dim)):  # "ij" order: the last axis fastest
        axis = origin[k] + (np.arange(counts[k]) + 0.5) * dx
        pts[:, k] = axis[(i // stride) % counts[k]]
        stride *= counts[k]
    return pts


# the outer lattice of the walls is filtered in pieces of this many points
WALL_CHUNK = 1 << 22


def _tank_walls(scene: SPHScene, dw: int) -> np.ndarray:
    """The wall particles' centres (k, 3): the outer lattice of the tank and its layers less
    the inside (open at the top), in lattice order, filtered piece by piece."""
    nl, dx = scene.wall_layers, scene.dx
    tc = [int(round(scene.tank_size[k] / dx)) for k in range(dw)]
    counts = [c + 2 * nl for c in tc]
    origin = [-nl * dx] * dw
    total = int(np.prod(counts))
    pieces = []
    for a in range(0, total, WALL_CHUNK):
        outer = _lattice_part(counts, dx, origin, dw, a, min(total, a + WALL_CHUNK))
        inside = np.ones(len(outer), dtype=bool)
        for k in range(dw):
            inside &= outer[:, k] > 0.0
            if k != 1:  # open top
                inside &= outer[:, k] < tc[k] * dx
        pieces.append(outer[~inside])
    walls = np.concatenate(pieces) if pieces else np.zeros((0, 3))
    if scene.periodic_z:
        walls = _extrude_z(walls, scene.period_layers, dx)
    return walls


def build_particles(scene: SPHScene, part=None) -> Particles:
    """Fluid block at the tank's left end (or centred, for the thesis) and wall layers.
    A periodic slab: the x-y lattices repeated on ``period_layers`` layers in z (the fluid
    fills the period), walls around x and y only. The exact cases: models/sph/cases.py.
    ``part`` (lo, hi): the particles lo..hi-1 alone (fluid first, then walls), the bits the
    whole gives them; ``info["bounds"]`` holds the whole set's corners either way."""
    if scene.case != "tank":
        whole = build_case(scene)
        whole.info["bounds"] = _bounds(whole.pos)
        return whole if part is None else _rows(whole, *part)
    d, dx = scene.dim, scene.dx
    # the axes that have a size and walls: x, y in a periodic slab
    dw = 2 if scene.periodic_z else d
    counts = [int(round(scene.fluid_size[k] / dx)) for k in range(dw)]
    if scene.periodic_z:
        counts.append(scene.period_layers)
    origin = [0.0] * 3
    if scene.centre is not None:
        origin = [scene.centre[k] - 0.5 * counts[k] * dx for k in range(3)]
    n_f = int(np.prod(counts[:d]))
    walls = np.zeros((0, 3))
    if scene.wall_layers > 0 and scene.tank_size[0] > 0:
        walls = _tank_walls(scene, dw)
    n_w = len(walls)
    lo, hi = part or (0, n_f + n_w)
    fa, fb = min(lo, n_f), min(hi, n_f)  # the part's fluid and wall rows
    fluid = _lattice_part(counts, dx, origin, d, fa, fb)
    y_top = origin[1] + (counts[1] - 0.5) * dx
    depth = hydrostatic_depth(fluid[:, 1], y_top, dx)
    rho_f = hydrostatic_density(depth, scene)
    mass_f = hydrostatic_mass(depth, scene)
    layer_f = np.rint((y_top - fluid[:, 1]) / dx).astype(np.int32)
    mine_w = walls[max(lo, n_f) - n_f:max(hi, n_f) - n_f]
    k_f, k_w = len(fluid), len(mine_w)
    real = state_dtype(scene)  # a float64 state starts from the float64 lattice, unrounded
    pos = np.zeros((k_f + k_w, 4), dtype=real)
    pos[:k_f, :3] = fluid
    pos[k_f:, :3] = mine_w
    pos[:, 3] = 1.0
    rho = np.empty(k_f + k_w, dtype=real)
    rho[:k_f] = rho_f
    rho[k_f:] = scene.rest_density
    mass = np.empty(k_f + k_w, dtype=real)
    mass[:k_f] = mass_f
    mass[k_f:] = scene.rest_density * dx ** d
    ptype = np.zeros(k_f + k_w, dtype=np.uint32)
    ptype[k_f:] = WALL
    layer = np.full(k_f + k_w, -1, dtype=np.int32)
    layer[:k_f] = layer_f
    # the whole set's corners, as pos[:, :3].min / max of the whole would give them
    corners = [np.zeros((0, 3)) if not len(walls) else walls.astype(real)]
    for k in range(3):
        if n_f == 0:
            break
        axis = (origin[k] + (np.arange(counts[k]) + 0.5) * dx) if k < d else np.zeros(1)
        ends = np.zeros((2, 3), dtype=real)
        ends[:, k] = [axis.astype(real).min(), axis.astype(real).max()]
        ends[:, [j for j in range(3) if j != k]] = np.nan
        corners.append(ends)
    both = np.concatenate(corners)
    bounds = (np.nanmin(both, axis=0).astype(np.float64),
              np.nanmax(both, axis=0).astype(np.float64))
    info = {"num_fluid": n_f, "num_wall": n_w, "counts": counts, "y_top": y_top,
            "origin": origin, "period_z": scene.period_z, "bounds": bounds}
    return Particles(pos, np.zeros_like(pos), rho, mass, ptype, layer, info)


def _bounds(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (pos[:, :3].min(axis=0).astype(np.float64), pos[:, :3].max(axis=0).astype(np.float64))


def _rows(parts: Particles, lo: int, hi: int) -> Particles:
    return Particles(parts.pos[lo:hi], parts.vel[lo:hi], parts.rho[lo:hi], parts.mass[lo:hi],
                     parts.ptype[lo:hi], parts.layer[lo:hi], parts.info)


def _pow2(k: int) -> int:
    return 1 << max(0, int(k - 1).bit_length())


def periodic_cell(periods, support: float, what: str = "",
                  min_side: int = PERIODIC_CELLS_Z) -> tuple[float, dict]:
    """The one cell size of a grid with periodic axes, and each such axis's side: the
    largest cell >= ``support`` (the kernel support over the stencil's reach) that divides
    every period into a power of two of cells (>= ``min_side``), so that the hash's wrap is
    the periodic image on each."""
    axes = {k: float(p) for k, p in enumerate(periods) if p > 0}
    cell = None
    for p in axes.values():
        side = 1 << max(0, int(math.floor(math.log2(p / support) + 1e-9)))
        c = p / side
        cell = c if cell is None else min(cell, c)
    sides = {}
    for k, p in axes.items():
        side = p / cell
        whole = int(round(side))
        if abs(side - whole) > 1e-6 * side or whole & (whole - 1) or whole < min_side:
            raise ValueError(f"{what}periods {[axes[a] for a in sorted(axes)]} m cannot share "
                             f"one cell >= {support:.6g} m in a power of two >= "
                             f"{min_side} of cells each; allowed: periods in a ratio "
                             f"of a power of two, each >= {min_side} cells of "
                             f"{support:.6g} m")
        sides[k] = whole
    return cell, sides


def periodic_cells(stencil: int = 1) -> int:
    """The fewest cells a periodic axis spans: the 2 R + 1 cells a particle's stencil of
    reach R visits distinct, as a power of two (4 for R = 1, 8 for R = 2)."""
    return PERIODIC_CELLS_Z * check_stencil(stencil)


def check_stencil(stencil) -> int:
    """The neighbour search's reach in cells (PARTICLES_SPH_STENCIL): 1 (cells of the kernel
    support, 27 around) or 2 (cells of half the support, 125 around)."""
    if isinstance(stencil, bool) or stencil not in STENCILS:
        raise ValueError(f"stencil must be one of {STENCILS} (1: cells of the kernel support, "
                         f"27 visited; 2: cells of half of it, 125 visited), got {stencil!r}")
    return int(stencil)


# the neighbour list's skin, a fraction of the support 2h: at most this (the list's
# candidates grow as (1 + skin)^3: 3.4 times the support's pairs at 0.5)
MAX_SKIN = 0.5
# the default: 1.33 times the support's pairs in the list (1.21 in 2D), while a particle may
# move 0.05 2h = 0.1 h before a rebuild: at the CFL step 0.2 h / c0 and speeds up to
# 0.1 c0 (weakly compressible), at least 4 steps on one list
DEFAULT_SKIN = 0.1


def check_skin(skin) -> float:
    """The neighbour list's skin: a fraction of the support 2h in (0, MAX_SKIN]."""
    if isinstance(skin, bool) or not isinstance(skin, (int, float)) or \
            not math.isfinite(skin) or not 0 < skin <= MAX_SKIN:
        raise ValueError(f"skin must be a fraction of the kernel support 2h in (0, {MAX_SKIN}] "
                         f"(the neighbour list's radius is (1 + skin) 2h), got {skin!r}")
    return float(skin)


def grid_for(scene: SPHScene, pos: np.ndarray, bounds=None, limit: int = MAX_DOMAIN_CELLS,
             stencil: int = 1, radius: float | None = None):
    """(worldOrigin, cellSize, gridSize): cells of the kernel support (over ``stencil``, the
    search's reach in cells), power-of-two sides covering the particles with room to move
    (a support of margin, and the tank's height).
    A periodic slab [0, P) in z: PERIODIC_CELLS_Z cells of P / 4 span it, so that the
    hash's wrap in z is the periodic image. A case's periodic axes [0, P): cells of one
    size (periodic_cell) spanning each period. ``bounds`` (lo, hi): the particles'
    corners, where ``pos`` is not the whole set. ``limit``: the cells allowed (the
    domain's by default, as the scene loader checks, and one process's in the 32-bit hash).
    ``radius``: the search's radius where it is more than the support (a neighbour list's,
    with its skin): cells of at least that."""
    reach = check_stencil(stencil)
    search = scene.support if radius is None else float(radius)
    cell = search / reach
    periodic_sides = {}
    if scene.periodic_z:
        # one cell size serves every axis (SPHSystem, the checks): P / 4 on all three,
        # which is >= the support by the choice of nz, so one cell around still suffices
        # (P / 8 and two around with stencil 2)
        cell = scene.period_z / periodic_cells(reach)
        periodic_sides = {2: periodic_cells(reach)}
        if cell * reach < search * (1 - 1e-9):
            raise ValueError(f"scene {scene.name!r}: the periodic z of {scene.period_z:.6g} m "
                             f"holds {periodic_cells(reach)} cells of {cell:.6g} m, less than "
                             f"the search radius {search:.6g} m: allowed a skin of at most "
                             f"{cell * reach / scene.support - 1:.4g}")
    elif scene.periodic:
        cell, periodic_sides = periodic_cell(scene.periods, search / reach,
                                             f"scene {scene.name!r}: ", periodic_cells(reach))
    lo, hi = (np.array(b, dtype=np.float64) for b in (bounds or _bounds(pos)))
    if scene.tank_size[0] > 0 and scene.case == "tank":
        hi[1] = max(hi[1], scene.tank_size[1] + scene.wall_layers * scene.dx)
    if scene.case == "drop":
        reach = DROP_ROOM * 0.5 * scene.fluid_size[0]
        lo[1], hi[1] = min(lo[1], -reach), max(hi[1], reach)
    margin = cell * reach  # the margin of the exact mode's grid, whatever the stencil
    origin = lo - margin
    sides = []
    for k in range(3):
        if k == 2 and scene.dim == 2:
            sides.append(1)
            origin[2] = -0.5 * cell
            continue
        if k in periodic_sides:
            sides.append(periodic_sides[k])
            origin[k] = 0.0  # the lattices' layers lie at (k + 1/2) dx in [0, P)
            continue
        need = int(math.ceil((hi[k] + margin - origin[k]) / cell)) + reach
        sides.append(max(4 * reach, _pow2(need)))
    cells = sides[0] * sides[1] * sides[2]
    if cells > limit:
        why = " in the 24-bit hash (2^24): lower the resolution" if limit == MAX_GRID_CELLS \
            else " (2^31, the 32-bit hash's and a domain's): lower the resolution"
        raise ValueError(f"scene {scene.name!r} needs a grid of {sides} = {cells} cells; at most "
                         f"{limit} are allowed{why}")
    return origin, cell, tuple(sides)


def sim_params(scene: SPHScene, n: int, origin, cell: float, sides,
               stencil: int = 1) -> SimParams:
    """The kernels' SimParams for a scene on the grid (origin, cell, sides) whose pair
    kernels look ``stencil`` cells around (PARTICLES_SPH_STENCIL)."""
    reach = check_stencil(stencil)
    if not (isinstance(cell, (int, float)) and math.isfinite(cell)) or \
            cell * reach < scene.support * (1 - 1e-6):
        what = "the kernel support" if reach == 1 else f"1/{reach} of the kernel support"
        raise ValueError(f"cell size must be at least {what} {scene.support / reach:.6g} m "
                         f"(the neighbour search looks {reach} cell(s) around), got {cell!r}")
    for axis, side in zip("xyz", sides):
        if isinstance(side, bool) or not isinstance(side, (int, np.integer)) or side < 1 or \
                side & (side - 1):
            raise ValueError(f"grid side {axis} must be a power of two >= 1 (the hash wraps "
                             f"with & (side - 1)), got {side!r}")
    p = SimParams.defaults(n, sides)
    p.worldOrigin = Float3(*[float(v) for v in origin])
    p.cellSize = Float3(cell, cell, cell)
    p.gridSize = Uint3(*sides)
    p.numCells = sides[0] * sides[1] * sides[2]
    p.gravity = Float3(*scene.acceleration)
    p.colliderRadius = 0.0
    p.sphDim = scene.dim
    p.sphKernel = KERNELS[scene.kernel]
    p.sphEos = EOSES[scene.eos]
    p.sphH = scene.h
    p.sphSupport = scene.support
    p.sphKernelConst = kernel_constant(scene.kernel, scene.dim, scene.h)
    p.restDensity = scene.rest_density
    p.soundSpeed = scene.c0
    p.taitGamma = scene.tait_gamma
    p.taitB = scene.c0 ** 2 * scene.rest_density / scene.tait_gamma
    p.viscAlpha = scene.visc_alpha
    p.deltaSPH = scene.delta_sph if scene.density_mode == "continuity" else 0.0
    p.sphEta2 = scene.eta2_factor * scene.h ** 2
    p.sphWallNoSlip = 1 if scene.wall_no_slip else 0
    p.sphLaminarNu = scene.laminar_nu
    periods = scene.periods
    for k, period in enumerate(periods):
        if period <= 0:
            continue
        # the kernels find the cells across the seam through the hash's wrap: the grid must
        # span exactly one period on the axis, in at least 4 cells (-1, 0, +1 distinct; 8
        # for -2 .. 2)
        least = periodic_cells(reach)
        if sides[k] < least or abs(sides[k] * cell - period) > 1e-6 * period:
            axis = "xyz"[k]
            raise ValueError(f"a periodic {axis} needs grid side {axis} >= {least} "
                             f"with side {axis} x cell = the period {period:.6g} m; got side "
                             f"{axis} {sides[k]}, cell {cell:.6g} m")
    p.sphPeriodX, p.sphPeriodY, p.sphPeriodZ = periods
    return p
