"""An SPH system as the desktop program and snapshots see a ParticleSystem.

The views draw the sample's box [-1, 1]^3 with its camera; an SPH scene is
in metres, so ``SPHView`` fits the scene's particles (fluid and walls) into
the box, centred, and hands out positions in those view coordinates. Each
``update()`` is one SPH step (its own time step: the time-step slider does
not apply). Particles are coloured by speed, density or pressure (key c);
wall particles are drawn grey. Positions reach OpenGL through a host copy
(no interop), the DEM sliders and the collider do not apply.
"""
from __future__ import annotations

import sys

import numpy as np

VIEW_HALF_SIZE = 0.9   # the scene fills [-0.9, 0.9] along its longest side


class SPHView:
    color_fields = ("speed", "density", "pressure")
    field_units = {"speed": "m/s", "density": "kg/m^3", "pressure": "Pa"}
    supports_interop = False
    show_collider = False

    def __init__(self, scene, backend: str = "auto"):
        self.scene = scene
        self._backend_choice = backend
        self.sph = scene.create_system(backend)
        self.params = self.sph.params
        pos = self.sph.backend.to_host(self.sph.pos)[:, :3].astype(np.float64)
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        self.centre = 0.5 * (lo + hi)
        self.scale = 2.0 * VIEW_HALF_SIZE / max(float((hi - lo).max()), 1e-12)

    # -- what the views ask -----------------------------------------------------------
    @property
    def num_particles(self) -> int:
        return self.sph.n

    @property
    def backend(self):
        return self.sph.backend

    @property
    def backend_name(self) -> str:
        return self.sph.backend_name

    @property
    def backend_note(self) -> str:
        return self.sph.backend_note

    def get_particle_radius(self) -> float:
        return 0.5 * self.sph.scene.dx * self.scale

    def update(self, _delta_time: float = 0.0) -> None:
        """One SPH step with the scene's own time step."""
        self.sph.step()

    def synchronize(self) -> None:
        self.sph.backend.synchronize()

    def get_array(self, name: str) -> np.ndarray:
        """"position" in view coordinates (the box), "velocity" in m/s; (N, 4) float32
        whatever the state's precision (what OpenGL draws; host_state keeps float64)."""
        b = self.sph.backend
        if name == "position":
            pos = b.to_host(self.sph.pos).astype(np.float64)
            out = np.ones((len(pos), 4), dtype=np.float32)
            out[:, :3] = (pos[:, :3] - self.centre) * self.scale
            return out
        if name == "velocity":
            return b.to_host(self.sph.vel).astype(np.float32)
        raise ValueError(f"array name must be 'position' or 'velocity'; got {name!r}")

    def field_values(self, name: str) -> np.ndarray:
        """Speed, density or pressure per particle; NaN for walls (drawn grey)."""
        state = self.sph.host_state()
        if name == "speed":
            v = state["vel"][:, :3].astype(np.float64)
            values = np.sqrt((v * v).sum(axis=1))
        elif name == "density":
            values = state["rho"].astype(np.float64)
        elif name == "pressure":
            values = np.asarray(state["press"], dtype=np.float64)
        else:
            raise ValueError(f"colour field must be one of {self.color_fields}; got {name!r}")
        return np.where(np.asarray(state["type"]) == 0, values, np.nan)

    # -- the sample's keys ------------------------------------------------------------
    def reset(self, _config: str = "grid") -> None:
        """Keys 1 and 2: the scene's initial state again."""
        self.sph = self.scene.create_system(self._backend_choice)
        self.params = self.sph.params

    def add_sphere(self, *_args, **_kw) -> int:
        print("an SPH scene takes no balls (keys 3 and 4 are DEM's)", file=sys.stderr)
        return 0

    def dump_grid(self) -> int:
        b = self.sph.backend
        start, end = b.to_host(self.sph.cell_start), b.to_host(self.sph.cell_end)
        used = start != 0xFFFFFFFF
        return int((end[used].astype(np.int64) - start[used]).max()) if used.any() else 0

    def dump_particles(self, start: int = 0, count: int | None = None, file=sys.stdout):
        pos = self.get_array("position")[start:None if count is None else start + count]
        vel = self.get_array("velocity")[start:None if count is None else start + count]
        if file is not None:
            for p, v in zip(pos, vel):
                print("pos: (%.4f, %.4f, %.4f, %.4f)" % tuple(p), file=file)
                print("vel: (%.4f, %.4f, %.4f, %.4f)" % tuple(v), file=file)
        return pos, vel

    # DEM's collider and sliders do not apply to a fluid
    def get_collider_pos(self) -> np.ndarray:
        return np.zeros(3, dtype=np.float32)

    def get_collider_radius(self) -> float:
        return 0.0

    def set_collider_pos(self, _pos) -> None:
        pass

    def _ignore(self, _value) -> None:
        pass

    set_damping = set_gravity = set_collide_spring = set_collide_damping = _ignore
    set_collide_shear = set_collide_attraction = _ignore
