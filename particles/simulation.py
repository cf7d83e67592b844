"""A scene's system with its clock: one step, the output fields, diagnostics, checkpoints.

``Simulation(scene, backend)`` builds the scene's system (a DEM
ParticleSystem or an SPHSystem) and gives both the same face for
``particles run``:

- ``step()`` advances one time step and returns it; ``steps`` and ``time``
  count what has been done;
- ``fields()`` is what a frame holds: points (N, 3) and the point arrays
  ``velocity`` (N, 3), ``density`` and ``pressure`` (N,) (a DEM scene has no
  density or pressure: zero arrays, so every frame has the same arrays), in
  the state's dtype (float64 for an SPH scene of precision "float64");
- ``diagnostics()`` is one CSV row: time, dt, kinetic energy, largest speed,
  density min/mean/max, particles lost (outside the domain or not finite);
- ``save_checkpoint`` / ``load_checkpoint``: an .npz with everything the
  state needs (arrays, SimParams bytes, the C rand() stream, step and time)
  so that a restarted run continues bit for bit.
"""
from __future__ import annotations

import ctypes
import math
import os
from pathlib import Path

import numpy as np

from . import rng
from .params import SimParams

CHECKPOINT_FORMAT = 1


class CheckpointError(ValueError):
    """A checkpoint that does not belong to this scene or cannot be read."""


def _rng_state() -> np.ndarray:
    return np.array(rng._global_stream._state, dtype=np.uint32)


def _set_rng_state(words: np.ndarray) -> None:
    rng._global_stream._state = [int(w) for w in np.asarray(words, dtype=np.uint32)]


def _params_bytes(params: SimParams) -> np.ndarray:
    return np.frombuffer(params.to_bytes(), dtype=np.uint8).copy()


def _params_from_bytes(data: np.ndarray) -> SimParams:
    p = SimParams()  # zeros: a field added since the checkpoint reads 0, its "off" value
    raw = np.ascontiguousarray(data, dtype=np.uint8).tobytes()
    older = ctypes.sizeof(SimParams) - SimParams.sphPeriodZ.size  # before sphPeriodZ
    if len(raw) not in (ctypes.sizeof(SimParams), older):
        raise CheckpointError(f"checkpoint SimParams has {len(raw)} bytes; this build reads "
                              f"{ctypes.sizeof(SimParams)} (or {older}, written before "
                              f"sphPeriodZ)")
    ctypes.memmove(ctypes.addressof(p), raw, len(raw))
    return p


class Simulation:
    """One scene's system and clock (see the module docstring)."""

    def __init__(self, scene, backend: str = "auto", cuda_graph: bool = False):
        self.scene = scene
        self.system = scene.create_system(backend, cuda_graph=cuda_graph) \
            if scene.model == "dem" else scene.create_system(backend)
        self.steps = 0
        self._dem_time = 0.0
        self.last_dt = scene.timestep if scene.model == "dem" else 0.0

    # -- description -----------------------------------------------------------------
    @property
    def num_particles(self) -> int:
        return self.system.num_particles if self.scene.model == "dem" else self.system.n

    @property
    def backend_note(self) -> str:
        return self.system.backend_note

    @property
    def model_options(self) -> tuple[str, ...]:
        return tuple(self.system.backend.options)

    @property
    def time(self) -> float:
        if self.scene.model == "dem":
            return self.steps * self.scene.timestep
        return float(self.system.time)

    # -- stepping ---------------------------------------------------------------------
    def step(self) -> float:
        if self.scene.model == "dem":
            self.system.update(self.scene.timestep)
            self.steps += 1
            return self.scene.timestep
        dt = self.system.step()
        self.steps = self.system.steps
        self.last_dt = dt
        return dt

    def synchronize(self) -> None:
        self.system.backend.synchronize()

    # -- outputs ----------------------------------------------------------------------
    def fields(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(points (N, 3), {velocity, density, pressure[, type]}) on the host."""
        if self.scene.model == "dem":
            pos = self.system.get_array("position")
            vel = self.system.get_array("velocity")
            zero = np.zeros(len(pos), dtype=np.float32)
            return pos[:, :3].copy(), {"velocity": vel[:, :3].copy(), "density": zero,
                                       "pressure": zero.copy()}
        st = self.system.host_state()  # in the state's dtype: a float64 state gives float64 frames
        return st["pos"][:, :3].copy(), {
            "velocity": st["vel"][:, :3].copy(), "density": st["rho"].copy(),
            "pressure": np.asarray(st["press"], dtype=st["rho"].dtype),
            "type": np.asarray(st["type"], dtype=np.int32)}

    def lost(self, points: np.ndarray) -> int:
        """Particles that left the domain (or whose position is not finite)."""
        finite = np.isfinite(points).all(axis=1)
        if self.scene.model == "dem":
            inside = (np.abs(points) <= 1.0 + 1e-6).all(axis=1)
            return int((~(finite & inside)).sum())
        s = self.system
        lo = np.asarray(s.origin, dtype=np.float64)
        hi = lo + np.asarray(s.sides, dtype=np.float64) * s.cell
        fluid = np.asarray(s.particles.ptype) == 0
        inside = ((points >= lo) & (points <= hi)).all(axis=1)
        return int((fluid & ~(finite & inside)).sum())

    def diagnostics(self, points=None, data=None) -> dict:
        if points is None:
            points, data = self.fields()
        vel = data["velocity"].astype(np.float64)
        speed2 = (vel * vel).sum(axis=1)
        if self.scene.model == "dem":
            mass = np.ones(len(vel))
            use = np.ones(len(vel), dtype=bool)
        else:
            mass = np.asarray(self.system.particles.mass, dtype=np.float64)
            use = data["type"] == 0
        rho = data["density"][use].astype(np.float64)
        return {
            "step": self.steps, "time": self.time, "dt": float(self.last_dt),
            "kinetic_energy": float(0.5 * (mass[use] * speed2[use]).sum()),
            "max_speed": float(math.sqrt(speed2[use].max(initial=0.0))),
            "density_min": float(rho.min()) if rho.size else 0.0,
            "density_mean": float(rho.mean()) if rho.size else 0.0,
            "density_max": float(rho.max()) if rho.size else 0.0,
            "particles_lost": self.lost(points),
        }

    # -- checkpoints --------------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """Everything the state needs, as host arrays."""
        out = {"format": np.array(CHECKPOINT_FORMAT), "model": np.array(self.scene.model),
               "scene_name": np.array(self.scene.name),
               "fingerprint": np.array(self.scene.fingerprint),
               "step": np.array(self.steps, dtype=np.int64),
               "time": np.array(self.time, dtype=np.float64),
               "last_dt": np.array(self.last_dt, dtype=np.float64),
               "rng_state": _rng_state(), "params": _params_bytes(self.system.params)}
        s = self.system
        if self.scene.model == "dem":
            out.update(position=s.get_array("position"), velocity=s.get_array("velocity"),
                       iterations=np.array(s.get_iterations(), dtype=np.int64))
        else:
            b = s.backend
            out.update(position=b.to_host(s.pos), velocity=b.to_host(s.vel),
                       density=b.to_host(s.rho), mass=b.to_host(s.mass),
                       ptype=b.to_host(s.ptype))
            if s.scene.integrator == "verlet":  # v^{n-1}, rho^{n-1} of the two-step update
                out.update(velocity_prev=b.to_host(s.vel_h), density_prev=b.to_host(s.rho_h))
        return out

    def save_checkpoint(self, path) -> Path:
        """Write atomically (a temporary file renamed), so a reader never sees half of it."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, **self.state_arrays())
        os.replace(tmp, path)
        return path

    def load_checkpoint(self, path) -> None:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise CheckpointError(f"checkpoint {path}: cannot be read ({exc})") from None
        if int(data.get("format", -1)) != CHECKPOINT_FORMAT:
            raise CheckpointError(f"checkpoint {path}: format {data.get('format')}, this "
                                  f"program reads format {CHECKPOINT_FORMAT}")
        if str(data["fingerprint"]) != self.scene.fingerprint:
            raise CheckpointError(
                f"checkpoint {path} was written by scene {str(data['scene_name'])!r} "
                f"({str(data['fingerprint'])}), not by this scene {self.scene.name!r} "
                f"({self.scene.fingerprint}); restart with the scene file it came from")
        s = self.system
        self.steps = int(data["step"])
        self.last_dt = float(data["last_dt"])
        params = _params_from_bytes(data["params"])
        if self.scene.model == "dem":
            s.set_array("position", data["position"])
            s.set_array("velocity", data["velocity"])
            s.set_iterations(int(data["iterations"]))
            s.params = params
            s._params_dirty = True
        else:
            b, xp = s.backend, s.backend.xp
            for name, key in (("pos", "position"), ("vel", "velocity"), ("rho", "density"),
                              ("mass", "mass"), ("ptype", "ptype")):
                if data[key].dtype != getattr(s, name).dtype:  # stored bits, restored as they are
                    raise CheckpointError(f"checkpoint {path}: {key} is {data[key].dtype}, this "
                                          f"run's state is {getattr(s, name).dtype}")
                getattr(s, name)[...] = xp.asarray(data[key])
            if s.scene.integrator == "verlet":
                s.vel_h[...] = xp.asarray(data["velocity_prev"])
                s.rho_h[...] = xp.asarray(data["density_prev"])
            s.params = params
            b.set_parameters(params)
            s.time = float(data["time"])
            s.steps = self.steps
            s.last_dt = self.last_dt
        _set_rng_state(data["rng_state"])
