"""The protocol every model offers: what Simulation, the runner, the views and the
benchmarks talk to, so that none of them needs to know which model it holds.

A model stands on one NeighbourGrid (``grid``) and a backend, and gives:

- ``advance(count)`` steps without reading anything back; ``step()`` one step, returning
  the dt it took; ``steps``, ``time``, ``last_dt``; ``max_dt()`` bounds every dt it takes;
- ``fields()``: a frame on the host, points (N, 3) and the point arrays the model has
  (``velocity`` and ``id`` always; DEM ``radius``; SPH ``density``, ``pressure``, ``type``,
  ``mass``, ``smoothing_length``); ``frame_metadata()``: the frame's field data (model,
  units, labels); ``diagnostics()``: one row of the run's diagnostics;
- ``state()`` / ``load(state)``: host arrays from which a run continues bit for bit;
- ``params`` (SimParams), ``parameters()``: the settings a user may change while it runs
  (``parameter_format``, ``parameter_units``: how they are shown); ``field_range(name)``: the
  span a colour scale of a field may be fixed in;
- for the views: ``positions()``, ``extent()``, ``box()``, ``particle_radius``, ``color_fields``,
  ``field_units``, ``field_values(name)``, ``supports_interop``, the collider (``None``
  where there is none), ``reset(config)``, ``add_sphere(...)``, ``dump_grid()``,
  ``dump_particles()``;
- for a run decomposed over processes (distributed.py): ``particle_arrays()`` /
  ``set_particle_arrays(arrays)`` (the per-particle state, any count), ``halo_stages()``
  (what one step reads of its neighbours), ``periodic_axes``, ``owned`` and
  ``allreduce_max`` (global maxima over owned particles only), ``reduction_stand_ins()``
  (what a process that failed before them gives its step's reductions),
  ``fields_of(arrays)``, and ``lost_of(points, arrays)``.
"""
from __future__ import annotations

import math
import sys
from contextlib import contextmanager

import numpy as np

from ..backends import OnBackend
from ..checks import require_int


class ModelDivergence(RuntimeError):
    """A run stopped because the state left the allowed range; the message names the step,
    the particle and the value (SPH's SPHDivergence)."""


class ModelStateError(ValueError):
    """A saved state that does not fit this model (a key missing, a shape or dtype off)."""


class Model(OnBackend):
    """Shared parts of the models (see the module docstring)."""

    kind = "model"
    color_fields: tuple[str, ...] = ("speed",)
    field_units: dict[str, str] = {}
    supports_interop = False
    takes_spheres = False  # add_sphere (keys 3 and 4)
    collider = None
    timestep = None  # a fixed step the model takes (DEM's), or None: it chooses each step
    grid = None
    grid_mode = "exact"  # the grid's mode (particles/grid.py MODES): "exact" or "fast"
    periodic_axes: tuple[bool, bool, bool] = (False, False, False)
    # a decomposed run: a backend bool array, True for the particles this process owns
    # (the others are a halo whose neighbourhoods are incomplete), and the reduction of a
    # step's maxima over the processes (in place, on ordered bits); None: one process
    owned = None
    allreduce_max = None

    def reduction_stand_ins(self) -> list:
        """One array per ``allreduce_max`` a step makes, in order, holding the maximum's
        neutral value: what a process that failed before them contributes, so that its
        peers' reductions complete and they meet it at the step's agreement."""
        return []
    # True where a particle's step reads nothing but its neighbours (no reduction over
    # all particles in its middle): a decomposed run may step its interior ahead of the
    # halo (DistributedSimulation's overlap)
    interior_first = False

    # -- description ------------------------------------------------------------------------
    @property
    def model_options(self) -> tuple[str, ...]:
        """The compiler options of the kernels this model runs (base options and -D flags)."""
        return tuple(self._backend.options)

    def synchronize(self) -> None:
        """Wait for the queued steps (only timing code needs this)."""
        self._backend.synchronize()

    def device_arrays(self) -> list:
        """Every array this model and its grid hold on the backend (the sort's scratch too)."""
        raise NotImplementedError

    def replace_backend(self, backend) -> None:
        """Run on ``backend`` from now on (this model's and its grid's): a module of other
        flags or sources (scripts/bench_model_flags.py), or a stand-in that times each
        launch (perf.KernelRecorder). The parameters are uploaded to it at the next step."""
        self._backend = self.grid.backend = backend

    @contextmanager
    def backend_swapped(self, backend):
        """``replace_backend`` for the duration of a with block."""
        old = self._backend
        self.replace_backend(backend)
        try:
            yield
        finally:
            self.replace_backend(old)

    def step_launches(self) -> None:
        """One step launched kernel by kernel, never as a captured graph (kernel timing)."""
        raise NotImplementedError

    # -- stepping -------------------------------------------------------------------------
    def advance(self, count: int = 1) -> None:
        for _ in range(int(count)):
            self.step()

    def safe_steps(self, time_left: float) -> int:
        """How many steps surely end before ``time_left`` more seconds (at least 1): the
        runner steps that far between reads of the clock."""
        bound = self.max_dt()
        if not (bound > 0 and math.isfinite(bound)):
            return 1
        return max(1, int(time_left / bound * (1.0 - 1e-9)) - 1)

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostic_masses(self, data) -> tuple[np.ndarray, np.ndarray]:
        """(mass per particle, which particles count) for the diagnostics."""
        n = len(data["velocity"])
        return np.ones(n), np.ones(n, dtype=bool)

    def diagnostics(self, points=None, data=None) -> dict:
        """One CSV row: step, time, dt, kinetic energy, largest speed, density min/mean/max,
        particles lost (outside the domain or not finite)."""
        if points is None:
            points, data = self.fields()
        vel = data["velocity"].astype(np.float64)
        speed2 = (vel * vel).sum(axis=1)
        mass, use = self.diagnostic_masses(data)
        row = {"step": self.steps, "time": self.time, "dt": float(self.last_dt),
               "kinetic_energy": float(0.5 * (mass[use] * speed2[use]).sum()),
               "max_speed": float(math.sqrt(speed2[use].max(initial=0.0)))}
        if "density" in data:  # a model without density (DEM) gets no density columns
            rho = data["density"][use].astype(np.float64)
            row.update(density_min=float(rho.min()) if rho.size else 0.0,
                       density_mean=float(rho.mean()) if rho.size else 0.0,
                       density_max=float(rho.max()) if rho.size else 0.0)
        row["particles_lost"] = self.lost(points)
        return row

    # probes (SPH's pressure probes): sampled every probe_every steps, 0: the model has none
    probe_every = 0

    def probe_values(self) -> dict[str, float]:
        """The scene's probes now, name -> value (none by default)."""
        return {}

    def frame_metadata(self) -> dict:
        """What every frame carries as field data besides its time: the model, the units
        (and, where particles have a ``type``, the names of its values)."""
        return {"model": self.kind.upper()}

    # -- views --------------------------------------------------------------------------
    def field_values(self, name: str) -> np.ndarray:
        """A colouring's value per particle (float64); NaN draws grey."""
        if name not in self.color_fields or name == "index":
            raise ValueError(f"colour field must be one of {self.color_fields}; got {name!r}")
        if name == "speed":
            v = self.fields()[1]["velocity"].astype(np.float64)
            return np.sqrt((v * v).sum(axis=1))
        return np.asarray(self.fields()[1][name], dtype=np.float64)

    def dump_grid(self) -> int:
        """The largest number of particles in one cell (after the last step)."""
        return self.grid.max_cell_occupancy()

    def dump_particles(self, start: int = 0, count: int | None = None, file=sys.stdout):
        """Print particles start .. start + count - 1 as the sample does; return (pos, vel)."""
        n = self.num_particles
        start = require_int("start", start, 0, n - 1)
        count = n - start if count is None else require_int("count", count, 0, n - start)
        pos = self.positions()[start:start + count]
        vel = self.velocities()[start:start + count]
        if file is not None:
            for p, v in zip(pos, vel):
                print("pos: ({:.4f}, {:.4f}, {:.4f}, {:.4f})".format(*p), file=file)
                print("vel: ({:.4f}, {:.4f}, {:.4f}, {:.4f})".format(*v), file=file)
        return pos, vel

    def add_sphere(self, *_args, **_kw) -> int:
        print(f"a {self.kind.upper()} scene takes no balls (keys 3 and 4 are DEM's)",
              file=sys.stderr)
        return 0

    # how the desktop program shows the values of parameters(), and their units
    parameter_format = ".4f"
    parameter_units: dict[str, str] = {}

    def parameters(self) -> dict:
        """name -> (value, low, high, step, setter) of the settings a user may change.

        A setter returns None when it took the value as given, or a note (str) when it
        changed it or another setting (a step clamped to its stable limit): the caller then
        reads parameters() again. It raises ValueError for a value it refuses."""
        return {}

    # -- a decomposed run (distributed.py) ------------------------------------------------
    def particle_arrays(self) -> dict:
        """name -> backend array of the per-particle state (first axis: the particle),
        named as in ``state()``; everything else a step needs is rebuilt from these."""
        raise NotImplementedError

    def set_particle_arrays(self, arrays: dict) -> None:
        """Hold these particles from now on (any count >= 1; the clock and the parameters
        stay): what a process of a decomposed run steps, its own and its halo."""
        raise NotImplementedError

    def halo_stages(self) -> tuple[bool, ...]:
        """One entry per stage of a step that reads neighbours' values, in order: True
        where the positions it searches with may have moved since the step began. A
        stage's results are right one stencil of cells less deep than its inputs', so
        the halo is as deep as the stages together (distributed.halo_depth)."""
        raise NotImplementedError

    def grid_geometry(self) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]]:
        """(worldOrigin, cellSize, gridSize) of the grid: what every process shares."""
        p = self.params
        return (p.worldOrigin.as_array().astype(np.float64),
                p.cellSize.as_array().astype(np.float64), tuple(self.domain_sides))

    @property
    def domain_sides(self) -> tuple[int, int, int]:
        """The grid sides of the whole domain (a decomposed run's process hashes into a
        window of them)."""
        return tuple(self.grid.sides)

    def fields_of(self, arrays: dict) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``fields()`` of host particle arrays (``particle_arrays()`` on the host)."""
        raise NotImplementedError

    def lost_of(self, points: np.ndarray, arrays: dict) -> int:
        """``lost`` of these particles."""
        return self.lost(points)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) world corners of the box the views draw: the model's domain (its
        extent, unless a model knows better: an SPH tank)."""
        return self.extent()

    def field_range(self, name: str) -> tuple[float, float] | None:
        """The span a colour scale of field ``name`` may be fixed in (the desktop program's
        colour range sliders), or None where the model offers none."""
        return None


def require_state(state: dict, key: str, like, what: str = "state") -> np.ndarray:
    """``state[key]`` as a host array of ``like``'s shape and dtype, or ModelStateError."""
    if key not in state:
        raise ModelStateError(f"{what} has no {key!r} array")
    value = np.asarray(state[key])
    shape, dtype = tuple(like.shape), np.dtype(like.dtype)
    if value.dtype != dtype:
        raise ModelStateError(f"{key} is {value.dtype}, this run's state is {dtype}")
    if tuple(value.shape) != shape:
        raise ModelStateError(f"{key} has shape {tuple(value.shape)}, this run's state has "
                              f"{shape}")
    return value
