"""The scenes the program and snapshots can show, by name (for now: the sample's).

A scene says how many particles, which grid, which time step and which
initial state; ``create_system`` builds its ParticleSystem. The desktop
program and ``particles snapshot`` take any object with these attributes, so
scene files (a later issue) can hand theirs in.
"""
from __future__ import annotations

from dataclasses import dataclass

from .system import ParticleSystem


@dataclass(frozen=True)
class SampleScene:
    """The CUDA sample's start: 16384 particles in a block, grid 64^3, time step 0.5."""
    name: str = "default"
    num_particles: int = 16384
    grid_size: int = 64
    timestep: float = 0.5
    initial_config: str = "grid"  # ParticleSystem.reset's "grid" (key 1) or "random" (key 2)

    def create_system(self, backend: str = "auto") -> ParticleSystem:
        system = ParticleSystem(self.num_particles, self.grid_size, backend=backend)
        system.reset(self.initial_config)
        return system


SCENES = {"default": SampleScene()}


def get_scene(name: str) -> SampleScene:
    if not isinstance(name, str) or name not in SCENES:
        raise ValueError(f"scene must be one of {tuple(SCENES)}; got {name!r}")
    return SCENES[name]
