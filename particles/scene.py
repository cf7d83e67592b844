"""Scene files (TOML) -> a validated Scene -> Model flags and a running system.

A scene file says what a case is made of: the domain and its units, the
particle blocks, the walls, the physics it uses and the time step, and how
often to write output. ``load_scene`` reads a built-in name (the TOML files
of particles/scenes/) or a path, and checks every key: an error names the
table, the key, the value it got and what is allowed (``SceneError``, a
ValueError, which the command prints as one line and exits with status 2).

The physics choices decide the kernels: ``Scene.model_flags()`` are the -D
options of the RawModule (backends/flags.py), so a scene pays only for the
terms it uses, and the NumPy reference follows the same flags.

A DEM file (the sample's dimensionless box [-1, 1]^3)::

    [scene]
    name = "default"
    description = "the CUDA sample's start"
    model = "dem"

    [domain]
    units = "dimensionless"
    grid_size = 64            # cells per side (or [x, y, z]), powers of two
    particle_radius = 0.015625

    [time]
    dt = 0.5
    steps = 200               # the length of `particles run` without --steps/--time

    [[block]]                 # blocks fill particle slots in order
    type = "grid"             # grid | random | box | sphere
    count = 16384

    [dem]
    spring = 0.5
    gravity = [0.0, -0.0003, 0.0]

    [collider]
    enabled = true

    [output]
    every = 10
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import numbers
import os
import sys
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .system import BYTES_PER_PARTICLE, MAX_GRID_CELLS, MAX_PARTICLES, sphere_offsets

MODELS = ("dem", "sph")
BLOCK_TYPES = {"dem": ("grid", "random", "box", "sphere"), "sph": ("box",)}
DEM_INTEGRATORS = ("euler",)        # the sample's explicit Euler with wall clamping
PRECISIONS = ("float32",)
DOMAIN_UNITS = {"dem": "dimensionless", "sph": "SI"}
# host bytes per particle: the reference backend's arrays plus the host copies
# that initial states and outputs are built from
HOST_BYTES_PER_PARTICLE = 2 * BYTES_PER_PARTICLE
# SPH holds about 196 B of state per particle (two states for the predictor-corrector,
# sorted copies, densities, masses, types) and builds its lattice in float64
SPH_HOST_BYTES_PER_PARTICLE = 512


def sph_host_bytes_per_particle(precision: str) -> int:
    """Host bytes per SPH particle: 512, and for a float64 state twice (reference arrays
    and host copies) the extra of its 8-byte reals."""
    if precision != "float64":
        return SPH_HOST_BYTES_PER_PARTICLE
    from .sph import sph_bytes_per_particle
    return SPH_HOST_BYTES_PER_PARTICLE + 2 * (sph_bytes_per_particle(8) - sph_bytes_per_particle(4))


class SceneError(ValueError):
    """A scene file that cannot be run; the message names the key, the value, what is allowed."""


_MISSING = object()


def _show(value) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    return repr(value)


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


class _Table:
    """One TOML table being read: typed getters that raise SceneError, unknown keys refused."""

    def __init__(self, data, title: str, source: str):
        self.title, self.source = title, source
        if not isinstance(data, dict):
            raise SceneError(f"{source}: {title} must be a table, got {_type_name(data)} "
                             f"{_show(data)}")
        self.data = data
        self.used: set[str] = set()

    def error(self, key: str, problem: str, allowed: str) -> SceneError:
        value = self.data.get(key, _MISSING)
        shown = "" if value is _MISSING else f" = {_show(value)}"
        return SceneError(f"{self.source}: {self.title} {key}{shown}: {problem}; "
                          f"allowed: {allowed}")

    def has(self, key: str) -> bool:
        return key in self.data

    def _get(self, key, default, allowed):
        self.used.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise self.error(key, "missing", allowed)
        return default

    def number(self, key, default=_MISSING, low=None, high=None, low_open=False,
               allowed=None) -> float:
        allowed = allowed or _range_text("a number", low, high, low_open)
        value = self._get(key, default, allowed)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.error(key, f"must be a number, got {_type_name(value)}", allowed)
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, "must be finite", allowed)
        if low is not None and (value < low or (low_open and value == low)):
            raise self.error(key, "out of range", allowed)
        if high is not None and value > high:
            raise self.error(key, "out of range", allowed)
        return value

    def integer(self, key, default=_MISSING, low=None, high=None, allowed=None) -> int:
        allowed = allowed or _range_text("an integer", low, high)
        value = self._get(key, default, allowed)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise self.error(key, f"must be an integer, got {_type_name(value)}", allowed)
        value = int(value)
        if (low is not None and value < low) or (high is not None and value > high):
            raise self.error(key, "out of range", allowed)
        return value

    def boolean(self, key, default=_MISSING) -> bool:
        value = self._get(key, default, "true or false")
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {_type_name(value)}",
                             "true or false")
        return value

    def string(self, key, default=_MISSING, allowed_text="a string") -> str:
        value = self._get(key, default, allowed_text)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_type_name(value)}", allowed_text)
        return value

    def choice(self, key, choices, default=_MISSING, what="name") -> str:
        allowed = ", ".join(repr(c) for c in choices)
        value = self._get(key, default, allowed)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_type_name(value)}", allowed)
        if value not in choices:
            raise self.error(key, f"unknown {what}", allowed)
        return value

    def vector(self, key, length, default=_MISSING, allowed=None) -> tuple[float, ...]:
        allowed = allowed or f"an array of {length} numbers"
        value = self._get(key, default, allowed)
        if value is None and default is None:
            return None
        if not isinstance(value, (list, tuple)) or len(value) != length or any(
                isinstance(v, bool) or not isinstance(v, numbers.Real) for v in value):
            raise self.error(key, f"must be {length} numbers, got {_type_name(value)}", allowed)
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            raise self.error(key, "must be finite", allowed)
        return out

    def table(self, key, default=_MISSING) -> "_Table":
        value = self._get(key, default, "a table")
        return _Table(value, f"[{key}]", self.source)

    def finish(self) -> None:
        unknown = [k for k in self.data if k not in self.used]
        if unknown and self.title == "file":  # a table of the file's top level
            key = unknown[0]
            known = ", ".join(f"[{k}]" for k in sorted(self.used))
            raise SceneError(f"{self.source}: [{key}]: unknown table for this model; "
                             f"allowed: {known}")
        if unknown:
            key = unknown[0]
            known = ", ".join(sorted(self.used)) or "none"
            raise SceneError(f"{self.source}: {self.title} {key} = {_show(self.data[key])}: "
                             f"unknown key; allowed: {known}")


def _range_text(what, low, high, low_open=False) -> str:
    if low is not None and high is not None:
        return f"{what} in {'(' if low_open else '['}{low:g}, {high:g}]"
    if low is not None:
        return f"{what} {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{what} <= {high:g}"
    return what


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


@dataclass(frozen=True)
class Scene:
    """A validated scene: what to build, how to step it, what to write."""
    name: str
    description: str
    model: str                       # "dem" or "sph"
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
    sph: object | None = None        # particles.sph.SPHScene
    overrides: tuple = ()            # (key, value) pairs applied after loading (-n, --grid)
    seed: int = 1973                 # srand(seed) before the blocks are written

    @property
    def fingerprint(self) -> str:
        """The scene's identity for checkpoints: hash of its text and overrides."""
        h = hashlib.sha256(self.text.encode())
        h.update(repr(self.overrides).encode())
        return h.hexdigest()[:16]

    @property
    def show_collider(self) -> bool:
        """Whether views draw the collider sphere (only where the scene has one)."""
        return self.model == "dem" and self.dem.collider

    def model_flags(self) -> dict[str, int]:
        """The -D options this scene's kernels are built with (backends/flags.py)."""
        if self.model == "dem":
            return {"PARTICLES_COLLIDER": int(self.dem.collider), "PARTICLES_SPH": 0}
        return sph_model_flags(self.sph)

    def with_overrides(self, num_particles: int | None = None, grid_size=None) -> "Scene":
        """The sample's -n and -grid on a scene of one grid or random block."""
        changes, overrides = {}, list(self.overrides)
        if num_particles is not None:
            whole = self.model == "dem" and all(
                b.type in ("grid", "random") and b.start == 0 for b in self.blocks)
            if not whole:
                raise SceneError(f"{self.source}: -n applies to a DEM scene of one grid or "
                                 f"random block (or such blocks over each other); scene "
                                 f"{self.name!r} has other blocks")
            count = _check_count(num_particles, f"{self.source}: -n")
            changes["blocks"] = tuple(dataclasses.replace(b, count=count) for b in self.blocks)
            changes["num_particles"] = count
            overrides.append(("num_particles", count))
        if grid_size is not None:
            if self.model != "dem":
                raise SceneError(f"{self.source}: --grid applies to DEM scenes; an SPH scene's "
                                 f"grid follows its kernel support")
            changes["grid_size"] = _check_grid(grid_size, f"{self.source}: --grid")
            overrides.append(("grid_size", changes["grid_size"]))
        if not changes:
            return self
        return dataclasses.replace(self, overrides=tuple(overrides), **changes)

    # -- building ---------------------------------------------------------------
    def create_system(self, backend: str = "auto", cuda_graph: bool = False):
        """The scene's system in its initial state: a ParticleSystem (DEM) or an SPHSystem."""
        if self.model == "sph":
            from .sph import SPHSystem
            return SPHSystem(self.sph, backend, defines=self.model_flags())
        from .system import ParticleSystem
        d = self.dem
        system = ParticleSystem(self.num_particles, self.grid_size, backend=backend,
                                particle_radius=self.particle_radius, cuda_graph=cuda_graph,
                                defines=self.model_flags())
        system.set_collide_spring(d.spring)
        system.set_collide_damping(d.damping)
        system.set_collide_shear(d.shear)
        system.set_collide_attraction(d.attraction)
        system.set_damping(d.global_damping)
        system.set_gravity(d.gravity)
        system.set_boundary_damping(d.boundary_damping)
        system.set_collider_pos(d.collider_pos)
        system.set_collider_radius(d.collider_radius if d.collider else 0.0)
        system.set_iterations(self.iterations)
        self.initial_state(system)
        return system

    def create_view(self, backend: str = "auto"):
        """What the desktop program and snapshots draw: the DEM system, or an SPHView."""
        if self.model == "sph":
            from .sph_view import SPHView
            return SPHView(self, backend)
        return self.create_system(backend)

    def initial_state(self, system) -> None:
        """Write the blocks into a DEM system, in order (later blocks overwrite slots)."""
        from . import rng
        from .system import grid_positions, random_positions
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
                pos = box_positions(b, system.params.particleRadius, rng)
            vel = np.zeros((b.count, 4), dtype=np.float32)
            vel[:, :3] = b.velocity
            system.set_array("position", pos, b.start)
            system.set_array("velocity", vel, b.start)

    def summary(self) -> str:
        """One line for `particles scenes`."""
        return f"{self.name:<13} {self.model.upper():<4} {self.num_particles:>8} particles  " \
               f"{self.description}"


def box_lattice(lo, hi, spacing: float, radius: float) -> np.ndarray:
    """Centres (k, 3) float32 of a lattice filling [lo, hi] (a radius from each face), x inner."""
    f = np.float32
    axes = []
    for a, b in zip(lo, hi):
        n = int(math.floor((b - a - 2.0 * radius) / spacing + 1e-6)) + 1
        axes.append(f(a) + f(radius) + f(spacing) * np.arange(max(n, 0), dtype=f))
    zz, yy, xx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    return np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1).astype(f)


def box_positions(block: Block, particle_radius: float, rng_module) -> np.ndarray:
    """A box block's rows (count, 4): the lattice, jittered with frand() as the sample's grid."""
    f = np.float32
    pts = box_lattice(block.lo, block.hi, block.spacing, particle_radius)[:block.count]
    u = rng_module.frand_array(3 * len(pts)).reshape(len(pts), 3)
    jitter = f(particle_radius) * f(block.jitter)
    pos = np.empty((len(pts), 4), dtype=f)
    pos[:, :3] = pts + (u * f(2.0) - f(1.0)) * jitter
    pos[:, 3] = f(1.0)
    return pos


# -- checks shared by the loader and the overrides ------------------------------------------
def _available_host_memory() -> int:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return sys.maxsize


def _check_count(count, where: str) -> int:
    if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 1:
        raise SceneError(f"{where} = {_show(count)}: must be an integer >= 1; allowed: "
                         f"1 .. {MAX_PARTICLES}")
    if count > MAX_PARTICLES:
        raise SceneError(f"{where} = {count}: too many particles (indices are 32-bit); "
                         f"allowed: 1 .. {MAX_PARTICLES}")
    return int(count)


def check_memory(num_particles: int, where: str,
                 bytes_per_particle: int = HOST_BYTES_PER_PARTICLE) -> None:
    """Refuse a particle count whose arrays cannot fit the host's free memory."""
    need = num_particles * bytes_per_particle
    have = _available_host_memory()
    if need > have:
        raise SceneError(f"{where}: {num_particles} particles need {need / 2**30:.1f} GiB of "
                         f"host memory ({bytes_per_particle} B per particle); only "
                         f"{have / 2**30:.1f} GiB are free; allowed: at most "
                         f"{have // bytes_per_particle} particles on this machine")


def _check_grid(value, where: str) -> tuple[int, int, int]:
    allowed = "a power of two per side (1, 2, 4, ..., 1024), one side or [x, y, z], " \
              f"at most {MAX_GRID_CELLS} cells"
    sides = [value] * 3 if not isinstance(value, (list, tuple)) else list(value)
    if len(sides) != 3 or any(isinstance(s, bool) or not isinstance(s, numbers.Integral)
                              for s in sides):
        raise SceneError(f"{where} = {_show(value)}: must be an integer or 3 integers; "
                         f"allowed: {allowed}")
    for s in sides:
        if s < 1 or s & (s - 1):
            raise SceneError(f"{where} = {_show(value)}: {s} is not a power of two (the hash "
                             f"wraps with & (side - 1)); allowed: {allowed}")
    if sides[0] * sides[1] * sides[2] > MAX_GRID_CELLS:
        raise SceneError(f"{where} = {_show(value)}: {sides[0] * sides[1] * sides[2]} cells; "
                         f"allowed: {allowed}")
    return tuple(int(s) for s in sides)


# -- loading -----------------------------------------------------------------------------
def builtin_names() -> list[str]:
    files = resources.files("particles.scenes")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    return resources.files("particles.scenes").joinpath(f"{name}.toml").read_text()


def list_scenes() -> list[Scene]:
    """The built-in scenes: the sample's default first, then DEM, then SPH, by name."""
    scenes = [load_scene(name) for name in builtin_names()]
    return sorted(scenes, key=lambda s: (s.name != "default", s.model != "dem", s.name))


def load_scene(name_or_path: str | os.PathLike) -> Scene:
    """A built-in scene by name, or a .toml file by path; SceneError when it is not valid."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name in builtin_names():
        return parse_scene(builtin_text(text_name), f"built-in {text_name}.toml")
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text()
        except OSError as exc:
            raise SceneError(f"scene file {text_name}: cannot be read ({exc.strerror}); "
                             f"allowed: a built-in name ({', '.join(builtin_names())}) or a "
                             f"readable .toml file") from None
        return parse_scene(text, text_name)
    raise SceneError(f"scene {text_name!r}: not a built-in scene nor a .toml file; allowed: "
                     f"{', '.join(builtin_names())} or a path to FILE.toml")


def parse_scene(text: str, source: str = "<scene>") -> Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{source}: not valid TOML ({exc}); allowed: a TOML file as in "
                         f"particles/scenes/default.toml") from None
    root = _Table(data, "file", source)
    head = root.table("scene")
    name = head.string("name", allowed_text="a short name, e.g. 'default'")
    if not name.strip():
        raise head.error("name", "empty", "a short name, e.g. 'default'")
    description = head.string("description", "")
    model = head.choice("model", MODELS, what="model")
    seed = head.integer("seed", 1973, low=0, high=2**32 - 1,
                        allowed="an integer in [0, 2^32 - 1]: srand() before the blocks "
                                "(the sample's 1973)")
    head.finish()
    if model == "dem":
        scene = _parse_dem(root, name, description, source, text)
    else:
        scene = _parse_sph(root, name, description, source, text)
    root.finish()
    scene = dataclasses.replace(scene, seed=seed)
    check_memory(scene.num_particles, f"{source}: the scene's particles",
                 HOST_BYTES_PER_PARTICLE if model == "dem" else
                 sph_host_bytes_per_particle(scene.sph.precision))
    return scene


def _parse_output(root: _Table) -> tuple[int, int]:
    out = root.table("output", {})
    every = out.integer("every", 10, low=1)
    checkpoint_every = out.integer("checkpoint_every", 0, low=0,
                                   allowed="an integer >= 0 (0: only at the end and on Ctrl-C)")
    out.finish()
    return every, checkpoint_every


def _parse_time(root: _Table, model: str):
    t = root.table("time")
    if model == "dem":
        dt = t.number("dt", low=0.0, high=1.0, low_open=True,
                      allowed="a number in (0, 1] (the sample's 0.5)")
    else:
        dt_value = t.data.get("dt", "cfl")
        if dt_value == "cfl":
            t.used.add("dt")
            dt = 0.0
        else:
            dt = t.number("dt", low=0.0, low_open=True,
                          allowed="'cfl' (variable, the CFL rule) or a fixed step > 0 in s")
    steps = t.integer("steps", 0, low=0, allowed="an integer >= 0 (0: run to end_time)")
    t_end = t.number("end_time", 0.0, low=0.0)
    if steps == 0 and t_end == 0.0:
        raise t.error("steps", "neither steps nor end_time given",
                      "steps >= 1 or end_time > 0 (the default run length)")
    iterations = t.integer("iterations", 1, low=1, high=1000) if model == "dem" else 1
    return dt, steps, t_end, iterations, t


def _parse_dem(root: _Table, name, description, source, text) -> Scene:
    dom = root.table("domain")
    dom.choice("units", ("dimensionless",), "dimensionless", what="units for a DEM scene")
    grid = _check_grid(dom._get("grid_size", 64, ""), f"{source}: [domain] grid_size")
    radius = dom.number("particle_radius", 1.0 / 64.0, low=0.0, high=1.0, low_open=True)
    dom.finish()
    dt, steps, t_end, iterations, t = _parse_time(root, "dem")
    t.finish()

    d = root.table("dem", {})
    dem_kw = dict(
        spring=d.number("spring", 0.5, low=0.0),
        damping=d.number("damping", 0.02, low=0.0),
        shear=d.number("shear", 0.1, low=0.0),
        attraction=d.number("attraction", 0.0, low=0.0),
        global_damping=d.number("global_damping", 1.0, low=0.0, high=1.0),
        gravity=d.vector("gravity", 3, (0.0, -0.0003, 0.0)),
        integrator=d.choice("integrator", DEM_INTEGRATORS, "euler", what="integrator"),
        precision=d.choice("precision", PRECISIONS, "float32", what="precision"),
    )
    d.finish()
    w = root.table("walls", {})
    dem_kw["boundary_damping"] = w.number("boundary_damping", -0.5, low=-1.0, high=0.0)
    w.choice("type", ("box",), "box", what="wall type for a DEM scene")
    w.finish()
    c = root.table("collider", {})
    dem_kw["collider"] = c.boolean("enabled", True)
    dem_kw["collider_pos"] = c.vector("position", 3, (-1.2, -0.8, 0.8))
    dem_kw["collider_radius"] = c.number("radius", 0.2, low=0.0, low_open=True)
    c.finish()
    every, checkpoint_every = _parse_output(root)

    blocks = _parse_dem_blocks(root, source, radius)
    n = max(b.start + b.count for b in blocks)
    return Scene(name=name, description=description, model="dem", source=source, text=text,
                 num_particles=n, timestep=dt, steps=steps, t_end=t_end,
                 output_every=every, checkpoint_every=checkpoint_every, grid_size=grid,
                 particle_radius=radius, iterations=iterations, blocks=tuple(blocks),
                 dem=DEMPhysics(**dem_kw))


def _inside_box(tbl: _Table, key: str, points, radius: float) -> None:
    """Every point a radius inside the DEM box [-1, 1]^3."""
    lo, hi = -1.0 + radius, 1.0 - radius
    for p in points:
        if any(not (lo - 1e-9 <= v <= hi + 1e-9) for v in p):
            where = "the box [-1, 1]^3" if radius == 0 else \
                "the box [-1, 1]^3 less a particle radius"
            raise tbl.error(key, "the block lies (partly) outside the domain",
                            f"{'corners' if radius == 0 else 'particle centres'} within "
                            f"[{lo:g}, {hi:g}] on each axis ({where})")


def _parse_dem_blocks(root: _Table, source: str, radius: float) -> list[Block]:
    raw = root._get("block", _MISSING, "one or more [[block]] tables")
    if not isinstance(raw, list) or not raw:
        raise root.error("block", "must be one or more [[block]] tables", "[[block]] tables")
    blocks, next_start = [], 0
    for k, entry in enumerate(raw):
        b = _Table(entry, f"[[block]] {k + 1}", source)
        kind = b.choice("type", BLOCK_TYPES["dem"], what="block type")
        start = b.integer("start", next_start, low=0, high=next_start,
                          allowed=f"an integer in [0, {next_start}] (a block may overwrite "
                                  f"earlier slots, as the sample's addSphere, but leave no gap)")
        velocity = b.vector("velocity", 3, (0.0, 0.0, 0.0))
        if kind in ("grid", "random"):
            count = _check_count(b._get("count", _MISSING, "an integer >= 1"),
                                 f"{source}: [[block]] {k + 1} count")
            blk = Block(kind, start, count, velocity)
        elif kind == "box":
            lo = b.vector("min", 3)
            hi = b.vector("max", 3)
            for a, c in zip(lo, hi):
                if c - a < 2.0 * radius:
                    raise b.error("max", "must exceed min by a particle diameter on each axis",
                                  f"max - min >= {2 * radius:g} per axis")
            _inside_box(b, "min", [lo], 0.0)
            _inside_box(b, "max", [hi], 0.0)
            jitter = b.number("jitter", 0.01, low=0.0, high=0.5,
                              allowed="a fraction of the radius in [0, 0.5] (the sample's 0.01)")
            if b.has("spacing") and b.has("count"):
                raise b.error("count", "both spacing and count given", "spacing or count")
            if b.has("count"):
                count = _check_count(b.data["count"], f"{source}: [[block]] {k + 1} count")
                b.used.add("count")
                vol = np.prod([c - a for a, c in zip(lo, hi)])
                spacing = float((vol / count) ** (1.0 / 3.0))
                while len(box_lattice(lo, hi, spacing, radius)) < count and spacing > 1e-6:
                    spacing *= 0.99
            else:
                spacing = b.number("spacing", 2.0 * radius, low=0.0, low_open=True,
                                   allowed="a number > 0 (default: one particle diameter)")
            pts = box_lattice(lo, hi, spacing, radius)
            count = int(b.data["count"]) if b.has("count") else len(pts)
            if count < 1:
                raise b.error("spacing", "no particle fits", "a spacing smaller than the box")
            blk = Block(kind, start, count, velocity, lo=lo, hi=hi, spacing=spacing,
                        jitter=jitter)
        else:  # sphere: the sample's addSphere
            centre = b.vector("centre", 3)
            r = b.integer("r", 10, low=1, high=64,
                          allowed="an integer in [1, 64]: the ball's radius in particle "
                                  "diameters (the sample's ball radius slider, 10)")
            spacing = b.number("spacing", 2.0 * radius, low=0.0, low_open=True,
                               allowed="a number > 0 (default: one particle diameter)")
            offsets = sphere_offsets(r, spacing, radius)
            extent = float(np.abs(offsets).max(initial=0.0))
            corners = [tuple(c + s * extent for c, s in zip(centre, signs))
                       for signs in ((-1, -1, -1), (1, 1, 1))]
            _inside_box(b, "centre", corners, radius)
            blk = Block(kind, start, len(offsets), velocity, centre=centre, r=r, spacing=spacing)
        b.finish()
        blocks.append(blk)
        next_start = max(next_start, blk.start + blk.count)
        _check_count(next_start, f"{source}: [[block]] {k + 1} (total particles)")
        check_memory(next_start, f"{source}: [[block]] {k + 1} count = {blk.count}"
                                 + (f" (total {next_start})" if next_start != blk.count else ""))
    return blocks


# -- SPH scenes (particles.sph) ----------------------------------------------------------------
SPH_KERNELS = ("lucy", "cubic", "wendland")
SPH_EOSES = ("linear", "tait")
SPH_DENSITY = ("summation", "continuity")
SPH_VISCOSITY = ("monaghan", "none")
SPH_WALLS = ("adami", "none")
SPH_INTEGRATORS = ("symplectic", "verlet")  # particles.sph.INTEGRATORS


def _parse_sph(root: _Table, name, description, source, text) -> Scene:
    from . import sph as sphmod
    dom = root.table("domain")
    dom.choice("units", ("SI",), "SI", what="units for an SPH scene (metres, seconds, kg/m^3)")
    dim = dom.integer("dim", 2, low=2, high=3,
                      allowed="2 (the x-y plane, gravity along -y) or 3")
    dom.finish()
    ph = root.table("sph")
    # a slab periodic in z: the block and the tank give x and y; z is the period, nz dx
    periodic = ph.boolean("periodic_z", False)
    if periodic and dim != 3:
        raise ph.error("periodic_z", f"a slab periodic in z needs [domain] dim = 3, got {dim}",
                       "periodic_z = true with dim = 3, or false")
    sides = 2 if periodic else dim  # lengths given for the block and the tank
    side_text = "2 lengths > 0 in m (x, y: a periodic slab's z is its period)" if periodic \
        else f"{dim} lengths > 0 in m"
    # quality preset (particles.sph.QUALITY_PRESETS): defaults for the keys the file leaves out
    quality = ph.choice("quality", sphmod.QUALITIES, what="quality preset") \
        if ph.has("quality") else None
    preset = sphmod.QUALITY_PRESETS[quality] if quality else {}
    dt, steps, t_end, _iterations, t = _parse_time(root, "sph")
    cfl = t.number("cfl", preset.get("cfl", 0.2), low=0.0, high=0.5, low_open=True)
    settle_time = t.number("settle_time", 0.0, low=0.0,
                           allowed="a number >= 0 (s of velocity relaxation at the start)")
    settle_tau = t.number("settle_tau", 0.0, low=0.0,
                          allowed="a number > 0 when settle_time > 0 (relaxation time, s)")
    if settle_time > 0 and settle_tau <= 0:
        raise t.error("settle_tau", "must be > 0 when settle_time > 0", "a number > 0 (s)")
    static = t.boolean("static", False)  # evaluate rho and p, never move (the thesis case)
    t.finish()

    raw = root._get("block", _MISSING, "one [[block]] table: the fluid box")
    if not isinstance(raw, list) or len(raw) != 1:
        raise root.error("block", "an SPH scene has one fluid block",
                         "exactly one [[block]] of type 'box'")
    b = _Table(raw[0], "[[block]] 1", source)
    b.choice("type", BLOCK_TYPES["sph"], what="block type for an SPH scene")
    size = b.vector("size", sides, allowed=f"{side_text} (the fluid box)")
    dx = b.number("spacing", low=0.0, low_open=True,
                  allowed="a number > 0 in m: the particle spacing dx (a quality preset "
                          "divides it by its resolution_factor)")
    dx /= preset.get("resolution_factor", 1.0)
    if any(v <= 0 for v in size):
        raise b.error("size", "lengths must be > 0", side_text)
    counts = [int(round(v / dx)) for v in size]
    if min(counts) < 1:
        raise b.error("spacing", "larger than the block", "a spacing smaller than the block")
    centre = b.vector("centre", dim, None, allowed=f"{dim} numbers in m (default: the block "
                                                   f"sits in the tank's bottom-left corner)")
    b.finish()

    w = root.table("walls", {})
    wall_type = w.choice("type", SPH_WALLS, "adami", what="wall treatment")
    if wall_type == "none":
        layers, tank = 0, (0.0,) * sides
    else:
        layers = w.integer("layers", 3, low=1, high=10)
        tank = w.vector("tank", sides, allowed=f"{side_text}: the tank's inside")
        if centre is not None:
            raise b.error("centre", "a block in a tank sits in its corner",
                          "no centre with walls (only with [walls] type = 'none')")
        for k, (a, c) in enumerate(zip(size, tank)):
            if a > c + 1e-9:
                raise b.error("size", f"the block lies outside the domain: {'xyz'[k]} = {a:g} m "
                              f"is wider than the tank's {c:g} m",
                              f"at most the [walls] tank {list(tank)}")
    no_slip = w.boolean("no_slip", False) if wall_type != "none" else False
    w.finish()

    kernel = ph.choice("kernel", SPH_KERNELS, preset.get("kernel", _MISSING), what="SPH kernel")
    h_factor = ph.number("h_factor", 2 ** 0.5, low=0.0, low_open=True,
                         allowed="a number > 0: h = h_factor dx")
    density = ph.choice("density", SPH_DENSITY, preset.get("density_mode", _MISSING),
                        what="density method")
    delta = ph.number("delta_sph", 0.1 if density == "continuity" else 0.0, low=0.0, high=1.0)
    eos = ph.choice("eos", SPH_EOSES, what="equation of state")
    gamma = ph.number("tait_gamma", 7.0, low=1.0)
    rho0 = ph.number("rest_density", 1000.0, low=0.0, low_open=True)
    c_value = ph.data.get("sound_speed", "auto")
    if c_value == "auto":
        ph.used.add("sound_speed")
        sound_speed = None
    else:
        sound_speed = ph.number("sound_speed", low=0.0, low_open=True,
                                allowed="'auto' (coef_sound sqrt(g H)) or a speed > 0 in m/s")
    coef_sound = ph.number("coef_sound", 10.0, low=0.0, low_open=True)
    viscosity = ph.choice("viscosity", SPH_VISCOSITY, what="viscosity")
    alpha = ph.number("visc_alpha", 0.0 if viscosity == "none" else 0.01, low=0.0, high=10.0)
    if viscosity == "none" and alpha != 0:
        raise ph.error("visc_alpha", "viscosity = 'none' takes no alpha", "0 or leave it out")
    if viscosity == "monaghan" and alpha <= 0:
        raise ph.error("visc_alpha", "Monaghan viscosity needs alpha > 0",
                       "a number in (0, 10] (or viscosity = 'none')")
    laminar = ph.number("laminar_viscosity", 0.0, low=0.0,
                        allowed="a kinematic viscosity >= 0 in m^2/s (water: 1e-6; 0: no "
                                "laminar term)")
    gravity = ph.number("gravity", 9.8, low=0.0,
                        allowed="a number >= 0 in m/s^2, along -y")
    weight = ph.number("specific_weight", None, low=0.0, low_open=True,
                       allowed="a number > 0 in N/m^3 (default rho_0 g)") \
        if ph.has("specific_weight") else None
    integrator = ph.choice("integrator", sphmod.INTEGRATORS,
                           preset.get("integrator", sphmod.INTEGRATORS[0]), what="integrator")
    verlet_steps = ph.integer("verlet_steps", None, low=1,
                              allowed="a whole number >= 1: Verlet's corrective step every so "
                                      "many steps (default: the measured stable N_s, "
                                      "docs/SPH.md)") if ph.has("verlet_steps") else None
    precision = ph.choice("precision", sphmod.PRECISIONS, preset.get("precision", "float32"),
                          what="precision ('mixed': float32 with float64 sums; 'float64': "
                               "a float64 state)")
    ph.finish()
    every, checkpoint_every = _parse_output(root)

    pad = lambda v: tuple(v) + (0.0,) * (3 - len(v))  # noqa: E731
    try:
        scene_sph = sphmod.SPHScene(
            name=name, kind="block" if wall_type == "none" else "tank", dim=dim, dx=dx,
            fluid_size=pad(size), tank_size=pad(tank), wall_layers=layers, kernel=kernel,
            h_factor=h_factor, eos=eos, density_mode=density, rest_density=rho0,
            sound_speed=sound_speed, coef_sound=coef_sound, tait_gamma=gamma, gravity=gravity,
            specific_weight=weight, visc_alpha=alpha, delta_sph=delta, cfl=cfl,
            wall_no_slip=no_slip, settle_time=settle_time, settle_tau=settle_tau,
            integrator=integrator, laminar_nu=laminar, periodic_z=periodic,
            verlet_steps=verlet_steps,
            fixed_dt=dt if dt > 0 else None, t_end=t_end,
            centre=pad(centre) if centre is not None else None, precision=precision,
            static=static)
        sphmod.check_scene(scene_sph)
    except ValueError as exc:
        raise SceneError(f"{source}: {exc}; allowed: see particles/scenes/dambreak.toml") \
            from None
    # a periodic slab repeats the x-y lattices on nz layers
    repeat_z = scene_sph.period_layers if periodic else 1
    n_fluid = int(np.prod(counts)) * repeat_z
    n_wall = 0
    if layers:
        tc = [int(round(v / dx)) for v in tank]
        outer = np.prod([c + 2 * layers for c in tc])
        inner = np.prod([c if k != 1 else c + layers for k, c in enumerate(tc)])
        n_wall = int(outer - inner) * repeat_z
    n = n_fluid + n_wall
    _check_count(n, f"{source}: [[block]] 1 (fluid and wall particles)")
    check_memory(n, f"{source}: [[block]] 1 spacing = {dx:g} ({n} particles)",
                 sph_host_bytes_per_particle(precision))
    try:
        sphmod.grid_for(scene_sph, np.array([[0.0, 0.0, 0.0, 1.0],
                                            [*[v + layers * dx for v in pad(tank if layers
                                                                             else size)], 1.0]]))
    except ValueError as exc:
        raise SceneError(f"{source}: [[block]] 1 spacing = {dx:g}: {exc}; allowed: a coarser "
                         f"spacing") from None
    return Scene(name=name, description=description, model="sph", source=source, text=text,
                 num_particles=n, timestep=dt, steps=steps, t_end=t_end, output_every=every,
                 checkpoint_every=checkpoint_every, grid_size=(0, 0, 0), particle_radius=dx / 2,
                 sph=scene_sph)


def sph_model_flags(sph_scene) -> dict[str, int]:
    from .sph import model_flags
    return model_flags(sph_scene)


__all__ = ["Scene", "SceneError", "Block", "DEMPhysics", "load_scene", "parse_scene",
           "list_scenes", "builtin_names", "check_memory"]
