"""Scene: a validated scene file, what to build, how to step it, what to write; and how it
becomes its model (``create_model``), the DEM blocks written in order."""
from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass

import numpy as np

from .. import rng
from ..grid import MODES as GRID_MODES
from ..models.dem import (
    CONFIGS,
    ParticleSystem,
    grid_positions,
    part_draw,
    random_positions,
    sphere_rows,
)
from ..models.sph import SPHScene, SPHSystem, model_flags
from .tables import SceneError, check_count, check_grid


# -- what a scene holds ----------------------------------------------------------------
@dataclass(frozen=True)
class Block:
    """One particle block. ``start`` is its first particle slot; ``count`` how many."""
    type: str
    start: int
    count: int
    velocity: tuple = (0.0, 0.0, 0.0)
    # box: lo, hi, spacing, jitter; sphere: centre, r (diameters), spacing
    lo: tuple = ()
    hi: tuple = ()
    centre: tuple = ()
    r: int = 0
    spacing: float = 0.0
    jitter: float = 0.01


@dataclass(frozen=True)
class DEMPhysics:
    """The sample's constants (SimParams) and which terms exist."""
    spring: float = 0.5
    damping: float = 0.02
    shear: float = 0.1
    attraction: float = 0.0
    global_damping: float = 1.0
    gravity: tuple = (0.0, -0.0003, 0.0)
    boundary_damping: float = -0.5
    collider: bool = True
    collider_pos: tuple = (-1.2, -0.8, 0.8)
    collider_radius: float = 0.2
    integrator: str = "euler"
    precision: str = "float32"
    periodic: tuple = ()             # axes of the box that are periodic instead of walled


@dataclass(frozen=True)
class Scene:
    """A validated scene: what to build, how to step it, what to write."""
    name: str
    description: str
    model: str                       # one of MODELS: "dem" or "sph"
    source: str                      # the file it came from ("built-in default.toml", a path)
    text: str                        # the file's text (checkpoints carry its hash)
    num_particles: int
    timestep: float                  # DEM: the step; SPH: the fixed step, or 0 for CFL
    steps: int                       # default run length (steps), 0: use t_end
    t_end: float                     # default run length (simulated time), 0: use steps
    output_every: int
    checkpoint_every: int
    grid_size: tuple = (64, 64, 64)
    particle_radius: float = 1.0 / 64.0
    iterations: int = 1
    blocks: tuple = ()
    dem: DEMPhysics | None = None
    sph: SPHScene | None = None
    overrides: tuple = ()            # (key, value) pairs applied after loading (-n, --grid)
    seed: int = 1973                 # srand(seed) before the blocks are written
    grid_mode: str = "exact"         # [grid] mode: "exact" (the sample's bits) or "fast"
    grid_stencil: int = 1            # [grid] stencil: SPH's reach in cells (2: cells of h)
    grid_skin: float | None = None   # [grid] neighbour_list's skin (of 2h); None: no list

    @property
    def fingerprint(self) -> str:
        """The scene's identity for checkpoints: hash of its text and overrides."""
        h = hashlib.sha256(self.text.encode())
        h.update(repr(self.overrides).encode())
        return h.hexdigest()[:16]

    def model_flags(self) -> dict[str, int]:
        """The -D options this scene's kernels are built with (backends/flags.py)."""
        if self.model == "dem":
            flags = {"PARTICLES_COLLIDER": int(self.dem.collider), "PARTICLES_SPH": 0}
            if self.dem.periodic:
                flags["PARTICLES_DEM_PERIODIC"] = 1
            return flags
        return model_flags(self.sph)

    def with_overrides(self, num_particles: int | None = None, grid_size=None) -> Scene:
        """The sample's -n and -grid on a scene of one grid or random block."""
        changes, overrides = {}, list(self.overrides)
        if num_particles is not None:
            whole = self.model == "dem" and all(
                b.type in CONFIGS and b.start == 0 for b in self.blocks)
            if not whole:
                raise SceneError(f"{self.source}: -n applies to a DEM scene of one grid or "
                                 f"random block (or such blocks over each other); scene "
                                 f"{self.name!r} has other blocks")
            count = check_count(num_particles, f"{self.source}: -n")
            changes["blocks"] = tuple(dataclasses.replace(b, count=count) for b in self.blocks)
            changes["num_particles"] = count
            overrides.append(("num_particles", count))
        if grid_size is not None:
            if self.model != "dem":
                raise SceneError(f"{self.source}: --grid applies to DEM scenes; an SPH scene's "
                                 f"grid follows its kernel support")
            changes["grid_size"] = check_grid(grid_size, f"{self.source}: --grid")
            overrides.append(("grid_size", changes["grid_size"]))
        if not changes:
            return self
        return dataclasses.replace(self, overrides=tuple(overrides), **changes)

    def with_grid_mode(self, mode: str, stencil: int | None = None) -> Scene:
        """The scene with its grid in ``mode`` (GRID_MODES), as ``[grid] mode`` sets it
        (the command line's --fast), and SPH's ``stencil`` (``[grid] stencil``, --stencil;
        None: the scene's); the checkpoints' fingerprint stays: both modes write the
        particles in their own order."""
        if mode not in GRID_MODES:
            raise SceneError(f"{self.source}: grid mode {mode!r}: unknown; allowed: "
                             f"{', '.join(repr(m) for m in GRID_MODES)}")
        stencil = self.grid_stencil if stencil is None else stencil
        if stencil not in (1, 2) or isinstance(stencil, bool) or \
                (stencil == 2 and (mode != "fast" or self.model != "sph")):
            raise SceneError(f"{self.source}: stencil {stencil!r}: allowed: 1, or 2 in grid "
                             f"mode 'fast' of an SPH scene (cells of half the support)")
        return dataclasses.replace(self, grid_mode=mode, grid_stencil=stencil)

    def with_skin(self, skin: float | None) -> Scene:
        """The scene with SPH's neighbour list of this skin (a fraction of the support 2h;
        ``[grid] neighbour_list = true`` and ``skin``, --skin), None: without a list; the
        fast mode's, stencil 1, only."""
        if skin is not None:
            if self.model != "sph" or self.grid_mode != "fast" or self.grid_stencil != 1:
                raise SceneError(f"{self.source}: skin {skin!r}: a neighbour list needs grid "
                                 f"mode 'fast' of an SPH scene with stencil 1; allowed "
                                 f"otherwise: no skin")
            from ..models.sph.setup import check_skin
            try:
                skin = check_skin(skin)
            except ValueError as exc:
                raise SceneError(f"{self.source}: {exc}") from None
        return dataclasses.replace(self, grid_skin=skin)

    def summary(self, name_width: int = 13) -> str:
        """One line for `particles scenes` (the name padded to ``name_width``, the longest
        listed, so that the columns line up)."""
        return f"{self.name:<{name_width}} {self.model.upper():<4} {self.num_particles:>8} " \
               f"particles  {self.description}"

    @property
    def color_fields(self) -> tuple[str, ...]:
        """The fields its particles can be coloured by (the model's)."""
        return tuple(MODEL_CLASSES[self.model].color_fields)

    def check_color_field(self, name: str) -> str:
        if name not in self.color_fields:
            raise SceneError(f"scene {self.name!r} ({self.model.upper()}) has no field {name!r} "
                             f"to colour by; it has {', '.join(self.color_fields)}")
        return name

    # -- building ---------------------------------------------------------------
    def create_model(self, backend: str = "auto", cuda_graph: bool = True, part=None,
                     **options):
        """The scene's model in its initial state (models/base.py): a ParticleSystem for
        DEM, an SPHSystem for SPH. ``part`` (lo, hi): the particles of global ids lo..hi-1
        alone, the bits the whole scene gives them (a process of a decomposed run builds
        its share and nothing more). ``options`` go to the model (e.g. DEM's sort)."""
        if part is not None:
            lo, hi = (int(v) for v in part)
            if not 0 <= lo < hi <= self.num_particles:
                raise ValueError(f"part must be ids lo..hi-1 within the scene's "
                                 f"{self.num_particles} particles, got {part!r}")
            part = None if (lo, hi) == (0, self.num_particles) else (lo, hi)
        options.setdefault("fast", self.grid_mode == "fast")
        if self.model == "sph":
            options.setdefault("stencil", self.grid_stencil)
            options.setdefault("skin", self.grid_skin)
        return MODEL_BUILDERS[self.model](self, backend, cuda_graph, part=part, **options)

    def initial_rows(self, particle_radius: float, part) -> tuple[np.ndarray, np.ndarray]:
        """Rows lo..hi-1 (``part``) of the positions and velocities ``initial_state`` writes,
        computed for those rows alone: each block's draws are jumped to (rng's skip), so
        the rows and the stream after them are those of the whole scene's writing."""
        lo, hi = part
        pos = np.zeros((hi - lo, 4), dtype=np.float32)
        vel = np.zeros((hi - lo, 4), dtype=np.float32)
        stream = rng.stream()
        stream.srand(self.seed)
        radius = particle_radius

        def put(target, start, rows_of, count):
            a, b = max(lo, start), min(hi, start + count)  # the block's slots in the part
            if a < b:
                target[a - lo:b - lo] = rows_of(a - start, b - start)

        for b in self.blocks:
            velocity = np.zeros(4, dtype=np.float32)
            velocity[:3] = b.velocity
            if b.type == "sphere":  # a ball is small: drawn whole, its part kept
                rows, vels = sphere_rows((*b.centre, 1.0), velocity, b.r, b.spacing, radius,
                                         self.num_particles - b.start, stream)
                put(pos, b.start, lambda a, e, rows=rows: rows[a:e], len(rows))
                put(vel, b.start, lambda a, e, vels=vels: vels[a:e], len(rows))
                continue
            a, e = max(lo, b.start) - b.start, min(hi, b.start + b.count) - b.start
            inside = (a, e) if a < e else (0, 0)
            if b.type == "grid":
                rows = grid_positions(b.count, radius, inside, stream)
            elif b.type == "random":
                rows = random_positions(b.count, inside, stream)
            else:
                placed = min(b.count, box_lattice_count(b.lo, b.hi, b.spacing, radius))
                inside = (min(a, placed), min(e, placed)) if a < e else (0, 0)
                rows = box_positions(b, radius, inside, stream)
            if len(rows):
                pos[inside[0] + b.start - lo:inside[1] + b.start - lo] = rows
            put(vel, b.start, lambda a, e, v=velocity: np.tile(v, (e - a, 1)), b.count)
        return pos, vel

    def initial_state(self, system) -> None:
        """Write the blocks into a DEM system, in order (later blocks overwrite slots)."""
        rng.srand(self.seed)  # a known stream for random and box blocks (grid reseeds itself)
        for b in self.blocks:
            if b.type == "sphere":
                system.add_sphere(b.start, (*b.centre, 1.0), (*b.velocity, 0.0), b.r, b.spacing)
                continue
            if b.type == "grid":
                pos = grid_positions(b.count, system.params.particleRadius)
            elif b.type == "random":
                pos = random_positions(b.count)
            else:
                pos = box_positions(b, system.params.particleRadius)
            vel = np.zeros((b.count, 4), dtype=np.float32)
            vel[:, :3] = b.velocity
            system.set_array("position", pos, b.start)
            system.set_array("velocity", vel, b.start)


def _box_axes(lo, hi, spacing: float, radius: float) -> list[np.ndarray]:
    f = np.float32
    axes = []
    for a, b in zip(lo, hi):
        n = math.floor((b - a - 2.0 * radius) / spacing + 1e-6) + 1
        axes.append(f(a) + f(radius) + f(spacing) * np.arange(max(n, 0), dtype=f))
    return axes


def box_lattice_count(lo, hi, spacing: float, radius: float) -> int:
    return int(np.prod([len(a) for a in _box_axes(lo, hi, spacing, radius)]))


def box_lattice(lo, hi, spacing: float, radius: float, part=None) -> np.ndarray:
    """Centres (k, 3) float32 of a lattice filling [lo, hi] (a radius from each face), x inner;
    ``part`` (a, b): the centres a..b-1 alone."""
    ax, ay, az = _box_axes(lo, hi, spacing, radius)
    a, b = part or (0, len(ax) * len(ay) * len(az))
    i = np.arange(a, b, dtype=np.int64)
    nx, ny = max(len(ax), 1), max(len(ay), 1)
    return np.stack([ax[i % nx], ay[(i // nx) % ny], az[i // (nx * ny)]], axis=1)


def box_positions(block: Block, particle_radius: float, part=None, stream=None) -> np.ndarray:
    """A box block's rows (count, 4): the lattice, jittered with frand() as the sample's grid;
    ``part`` (a, b): the rows a..b-1 alone, the stream left as the whole leaves it."""
    f = np.float32
    placed = min(block.count, box_lattice_count(block.lo, block.hi, block.spacing,
                                                particle_radius))
    part = part or (0, placed)
    pts = box_lattice(block.lo, block.hi, block.spacing, particle_radius, part)
    u = part_draw(stream or rng.stream(), 3, part, placed)
    jitter = f(particle_radius) * f(block.jitter)
    pos = np.empty((len(pts), 4), dtype=f)
    pos[:, :3] = pts + (u * f(2.0) - f(1.0)) * jitter
    pos[:, 3] = f(1.0)
    return pos


def _build_dem(scene: Scene, backend: str, cuda_graph: bool, part=None,
               **options) -> ParticleSystem:
    d = scene.dem
    n = scene.num_particles if part is None else part[1] - part[0]
    system = ParticleSystem(n, scene.grid_size, backend=backend,
                            particle_radius=scene.particle_radius, cuda_graph=cuda_graph,
                            defines=scene.model_flags(), periodic=d.periodic, **options)
    system.set_collide_spring(d.spring)
    system.set_collide_damping(d.damping)
    system.set_collide_shear(d.shear)
    system.set_collide_attraction(d.attraction)
    system.set_damping(d.global_damping)
    system.set_gravity(d.gravity)
    system.set_boundary_damping(d.boundary_damping)
    system.set_collider_pos(d.collider_pos)
    system.set_collider_radius(d.collider_radius if d.collider else 0.0)
    if not d.collider:
        system.collider = None
    system.set_iterations(scene.iterations)
    system.timestep = scene.timestep
    if part is None:
        scene.initial_state(system)
    else:
        pos, vel = scene.initial_rows(system.params.particleRadius, part)
        system.set_array("position", pos)
        system.set_array("velocity", vel)
    return system


def _build_sph(scene: Scene, backend: str, cuda_graph: bool, part=None,
               **options) -> SPHSystem:
    return SPHSystem(scene.sph, backend, defines=scene.model_flags(), cuda_graph=cuda_graph,
                     part=part, **options)


MODEL_BUILDERS = {"dem": _build_dem, "sph": _build_sph}
MODEL_CLASSES = {"dem": ParticleSystem, "sph": SPHSystem}
MODELS = tuple(MODEL_BUILDERS)  # [scene] model
