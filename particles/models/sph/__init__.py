"""SPH set-up and time stepping (SI units): scenes, hydrostatic masses, h, alpha_d, c0, dt.

The seed thesis (../shared/reference/thesis-sph.md) computed the density and
pressure of a static water column with the Lucy kernel at h = 2 dx and the
linear equation of state (2.8); ``thesis_tank`` is that case. ``hydrostatic``
and ``dambreak`` run the weakly compressible scheme DualSPHysics uses by
default: Wendland C2, continuity density with delta-SPH diffusion, Tait's
equation, Monaghan viscosity, a symplectic predictor-corrector and a variable
time step; walls are fixed boundary particles whose pressure is extrapolated
from the fluid (Adami, Hu & Adams 2012).

Scenes are plain data (``SPHScene``); ``build_particles`` turns one into arrays
and ``SPHSystem`` runs it on a backend. 2D scenes live in the x-y plane
(z = 0, gravity along -y) with 2D kernel constants. A periodic slab
(``periodic_z``, ``dambreak(slab=True)``) is 3D with z periodic over [0, P):
the quasi-2D limit of a thin slab without side walls.
"""
from __future__ import annotations

from .flags import check_flags, model_flags
from .scene import (
                    CASES,
                    DENSITY_MODES,
                    EOSES,
                    FLUID,
                    INTEGRATORS,
                    KERNELS,
                    OPT_IN_FLAGS,
                    PERIODIC_CELLS_Z,
                    PRECISIONS,
                    QUALITIES,
                    QUALITY_KEYS,
                    QUALITY_PRESETS,
                    STENCILS,
                    VERLET_CORRECTIVE_EVERY,
                    VERLET_DIFFUSION_BUDGET,
                    WALL,
                    SPHScene,
                    apply_quality,
                    check_scene,
                    kernel_constant,
                    state_dtype,
)
from .setup import (
                    DEFAULT_SKIN,
                    Particles,
                    build_particles,
                    check_skin,
                    check_stencil,
                    grid_for,
                    hydrostatic_density,
                    hydrostatic_depth,
                    hydrostatic_mass,
                    hydrostatic_pressure,
                    sim_params,
)
from .system import (
                    CHECK_EVERY,
                    SPH_BYTES_PER_PARTICLE,
                    SPHDivergence,
                    SPHSystem,
                    sph_bytes_per_particle,
)

__all__ = [name for name in dir() if not name.startswith("_") and name != "annotations"]
