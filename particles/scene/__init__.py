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

The built-in SPH cases at any resolution (``cases.hydrostatic(40)``, ...) are their
files with the spacing and the sizes changed (cases.py).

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

from .loader import builtin_names, builtin_text, list_scenes, load_scene, parse_scene
from .scene import Block, DEMPhysics, Scene
from .tables import SceneError, check_memory

__all__ = ["Block", "DEMPhysics", "Scene", "SceneError", "builtin_names", "builtin_text",
           "check_memory", "list_scenes", "load_scene", "parse_scene"]
