"""SPHScene: one SPH case as plain data (SI units), its derived quantities and its checks.

Also the choice tables every layer uses (kernels, equations of state, density methods,
integrators, precisions) and the quality presets.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ...backends.flags import FLAGS

FLUID, WALL = 0, 1
TYPE_LABELS = {FLUID: "fluid", WALL: "wall"}  # a frame's type_labels
KERNELS = {"lucy": 0, "cubic": 1, "wendland": 2}
EOSES = {"linear": 0, "tait": 1}
DENSITY_MODES = ("summation", "continuity")
# time integrators (SPHScene.integrator): DualSPHysics's symplectic predictor-corrector
# (the default) and Monaghan's Verlet with a first-order corrective step every N_s steps
# (SPHScene.corrective_every; DualSPHysics's VerletSteps = 40 is the most)
INTEGRATORS = ("symplectic", "verlet")
VERLET_CORRECTIVE_EVERY = 40
# Leapfrog amplifies a diffusion term (it is unstable for diffusion at any step), and the
# delta-SPH term is one; the corrective step resets the growth. Measured on the reference
# backend (docs/SPH.md): the dam break and the hydrostatic tank diverge once
# delta * CFL * N_s reaches 0.8 to 1.0 (DualSPHysics's 0.1 x 0.2 x 40 = 0.8 sits on that
# edge) and run at 0.6 and below, so N_s defaults to the largest with delta CFL N_s <= 0.6.
VERLET_DIFFUSION_BUDGET = 0.6
# The laminar term is a diffusion too, of number d = nu dt / h^2 per step. On a Poiseuille
# channel at 20 across (docs/SPH.md) Verlet at the symplectic scheme's limit
# 0.125 h^2 / nu diverges for every N_s from 4 up; it runs at 0.32 of that limit with
# N_s = 10, 0.5 with N_s = 5, and diverges at 0.5 with N_s = 10, 0.32 with 20, 0.8 with 5.
# So Verlet takes 0.32 of the limit (d <= 0.04) and N_s with d N_s <= 0.2: 5 at that limit.
VERLET_LAMINAR_FRACTION = 0.32
VERLET_LAMINAR_BUDGET = 0.2
# "float32": state, pair terms and neighbour sums in float; "mixed": the same with the
# neighbour sums accumulated in double (PARTICLES_SPH_ACCUM64); "float64": the state and all
# its arithmetic in double (PARTICLES_SPH_FLOAT64; the parameters stay float constants).
PRECISIONS = ("float32", "mixed", "float64")
# the SPH model flags whose default is 0 (compiled only for the scenes that use them), but
# the grid's options, which SPHSystem sets (the neighbour list: its skin)
GRID_OPTION_FLAGS = ("PARTICLES_SPH_NEIGHBOUR_LIST",)
OPT_IN_FLAGS = tuple(name for name, (default, _, _) in FLAGS.items()
                     if name.startswith("PARTICLES_SPH_") and default == 0
                     and name not in GRID_OPTION_FLAGS)
# a periodic slab spans this many grid cells in z: -1, 0, +1 must be three distinct cells
PERIODIC_CELLS_Z = 4
# the neighbour search's reach in cells (PARTICLES_SPH_STENCIL): 1, cells of the kernel
# support and 27 around; 2, cells of half of it and 125 around (the fast grid mode only)
STENCILS = (1, 2)
# the initial states: "tank" (the fluid block in a tank: hydrostatic, dam break, the thesis)
# and the cases with exact solutions (particles/exact.py, built by models/sph/cases.py)
CASES = ("tank", "taylor-green", "poiseuille", "couette", "drop")
AXES = ("x", "y", "z")


# -- scenes --------------------------------------------------------------------
@dataclass(frozen=True)
class SPHScene:
    """One SPH case, all lengths in m, densities in kg/m^3, pressures in Pa."""

    name: str
    dim: int = 2
    dx: float = 0.05               # particle spacing
    fluid_size: tuple = (1.0, 1.0, 0.0)   # fluid block (x, y, z); z unused in 2D
    tank_size: tuple = (1.0, 1.0, 0.0)    # inner tank (x, y, z); 0 = no tank (thesis)
    wall_layers: int = 3
    kernel: str = "wendland"
    h_factor: float = 2 ** 0.5     # h = h_factor * dx (DualSPHysics: coefh sqrt(d) dx)
    eos: str = "tait"
    density_mode: str = "continuity"
    rest_density: float = 1000.0
    sound_speed: float | None = None   # None: coef_sound * sqrt(g * fluid height)
    coef_sound: float = 10.0
    tait_gamma: float = 7.0
    gravity: float = 9.8
    specific_weight: float | None = None   # gamma = rho_0 g for the initial pressures
    visc_alpha: float = 0.02
    delta_sph: float = 0.1
    cfl: float = 0.2
    wall_no_slip: bool = False     # Adami's mirrored wall velocity in the viscous term
    laminar_nu: float = 0.0        # kinematic viscosity nu_0 (m^2/s) of the laminar term, 0: none
    eta2_factor: float = 0.01      # eta^2 / h^2: the pair terms' 1 / (r^2 + eta^2) regularisation
    integrator: str = "symplectic"  # one of INTEGRATORS
    settle_time: float = 0.0       # s of velocity relaxation v *= exp(-dt / settle_tau) first
    settle_tau: float = 0.0
    fixed_dt: float | None = None
    allow_unstable_dt: bool = False  # a fixed dt above stable_dt() runs (stability studies)
    t_end: float = 1.0
    centre: tuple | None = None    # thesis: the block is centred on the origin
    precision: str = "float32"     # PRECISIONS
    static: bool = False           # evaluate rho and p each step, never move (the thesis case)
    periodic_z: bool = False       # a slab periodic in z (dim 3, walls around x and y only)
    verlet_steps: int | None = None  # Verlet's N_s; None: corrective_every's measured default
    case: str = "tank"             # CASES: the initial state
    periodic: tuple = ()           # periodic axes of a case ("x", "y"): the fluid block's side
    body_force: tuple | None = None  # (m/s^2) the body force; None: gravity's (0, -g, 0)
    wall_speed: float = 0.0        # couette: the upper wall's speed along x (m/s)
    flow_speed: float = 0.0        # taylor-green: the vortex's amplitude U (m/s)
    strain_rate: float = 0.0       # drop: A0 (1/s), the initial velocity (-A0 x, A0 y)
    shifting: float = 0.0          # particle shifting's A (Lind et al. 2012; 2: Skillen et al.
                                   # 2013), dr = -A h |v| dt grad C each step; 0: none
    transport_pressure: float = 0.0  # p_b (Pa) of the transport velocity's background-
                                   # pressure shift (Adami et al. 2013); 0: none
    probes: tuple = ()             # pressure probes: (name, (x, y, z)) in m (models/sph/probes.py)
    probe_every: int = 10          # steps between two samples of the probes

    def replace(self, **changes) -> SPHScene:
        return dataclasses.replace(self, **changes)

    # derived quantities ------------------------------------------------------
    @property
    def fluid_height(self) -> float:
        return float(self.fluid_size[1])

    @property
    def h(self) -> float:
        return self.h_factor * self.dx

    @property
    def support(self) -> float:
        return self.h if self.kernel == "lucy" else 2.0 * self.h

    @property
    def c0(self) -> float:
        if self.sound_speed is not None:
            return float(self.sound_speed)
        return self.coef_sound * math.sqrt(self.gravity * self.fluid_height)

    @property
    def gamma_w(self) -> float:
        """Specific weight (N/m^3): the thesis's gamma = 9800."""
        return self.specific_weight if self.specific_weight is not None \
            else self.rest_density * self.gravity

    @property
    def period_layers(self) -> int:
        """nz, the particle layers of a periodic slab: the fewest whose period nz dx spans
        PERIODIC_CELLS_Z cells at least one kernel support wide."""
        return int(math.ceil(PERIODIC_CELLS_Z * self.support / self.dx - 1e-9))

    @property
    def period_z(self) -> float:
        """P = nz dx, the period of z (m); 0 when z is not periodic."""
        return self.period_layers * self.dx if self.periodic_z else 0.0

    @property
    def periods(self) -> tuple:
        """(Px, Py, Pz) in m, 0 on an axis that is not periodic: a case's periodic axes
        span its fluid block's side; a slab's z its period_z."""
        out = [0.0, 0.0, self.period_z]
        for axis in self.periodic:
            k = AXES.index(axis)
            out[k] = float(self.fluid_size[k])
        return tuple(out)

    @property
    def acceleration(self) -> tuple:
        """The body acceleration (m/s^2) on the fluid: body_force, else (0, -g, 0)."""
        if self.body_force is not None:
            return tuple(float(v) for v in self.body_force) + (0.0,) * (3 - len(self.body_force))
        return (0.0, -float(self.gravity), 0.0)

    @property
    def corrective_every(self) -> int:
        """N_s: Verlet takes its first-order corrective step every N_s steps; the scene's
        verlet_steps, else 40 capped where delta-SPH would grow (VERLET_DIFFUSION_BUDGET)
        and where the laminar term would (VERLET_LAMINAR_BUDGET, d = nu dt / h^2 at the
        largest step at rest)."""
        if self.verlet_steps is not None:
            return int(self.verlet_steps)
        every = VERLET_CORRECTIVE_EVERY
        delta = self.delta_sph if self.density_mode == "continuity" else 0.0
        if delta > 0 and self.cfl > 0:
            every = min(every, int(VERLET_DIFFUSION_BUDGET / (delta * self.cfl) + 1e-9))
        if self.laminar_nu > 0:
            d = self.laminar_nu * self.stable_dt() / self.smoothing_length ** 2
            every = min(every, int(VERLET_LAMINAR_BUDGET / d + 1e-9))
        return max(1, every)

    def stable_dt(self) -> float:
        """The largest stable step at rest: CFL * min(h / c0, sqrt(h / g)), and with a
        laminar viscosity also the diffusion limit 0.125 h^2 / nu_0 (Morris et al. 1997)."""
        dt = self.cfl * min(self.h / self.c0, self.force_dt())
        return min(dt, self.viscous_dt()) if self.laminar_nu > 0 else dt

    def fixed_dt_past_limit(self) -> bool:
        """A fixed step above stable_dt() that the scene did not ask to run: refused at
        set-up, clamped by a retune (allow_unstable_dt lets a stability study run it, the
        run's checks stopping it where it diverges)."""
        return self.fixed_dt is not None and self.fixed_dt > self.stable_dt() and \
            not self.allow_unstable_dt

    def force_dt(self) -> float:
        """sqrt(h / |g|) of the body acceleration (inf without one)."""
        g = math.sqrt(sum(v * v for v in self.acceleration))
        return math.sqrt(self.h / g) if g > 0 else math.inf

    @property
    def smoothing_length(self) -> float:
        """h of a support 2h: the kernel's h, but Lucy's, whose support is its h, halved."""
        return 0.5 * self.support

    def viscous_dt(self) -> float:
        """0.125 h^2 / nu_0: the explicit limit of the laminar term (inf without one), h the
        smoothing length (Morris et al. 1997; at Lucy's own h the step is four times the
        limit, and a wall-bounded flow blows up); Verlet's leapfrog takes 0.32 of it
        (VERLET_LAMINAR_FRACTION)."""
        if self.laminar_nu <= 0:
            return math.inf
        limit = 0.125 * self.smoothing_length ** 2 / self.laminar_nu
        return limit * VERLET_LAMINAR_FRACTION if self.integrator == "verlet" else limit


def state_dtype(scene: SPHScene) -> type:
    """The dtype of a scene's state arrays: np.float64 for precision "float64", else float32."""
    return np.float64 if scene.precision == "float64" else np.float32


def kernel_constant(kernel: str, dim: int, h: float) -> float:
    """alpha_d of W = alpha_d f(q): Lucy (2.25) 105/(16 pi h^3) in 3D, 5/(pi h^2) in 2D;
    cubic spline 1/(pi h^3), 10/(7 pi h^2); Wendland C2 21/(16 pi h^3), 7/(4 pi h^2)."""
    table = {("lucy", 3): 105.0 / (16.0 * math.pi), ("lucy", 2): 5.0 / math.pi,
             ("cubic", 3): 1.0 / math.pi, ("cubic", 2): 10.0 / (7.0 * math.pi),
             ("wendland", 3): 21.0 / (16.0 * math.pi), ("wendland", 2): 7.0 / (4.0 * math.pi)}
    if (kernel, dim) not in table:
        raise ValueError(f"kernel must be one of {tuple(KERNELS)} and dim 2 or 3; "
                         f"got {kernel!r}, {dim}")
    return table[(kernel, dim)] / h ** dim


# -- quality presets: the one place they are defined ---------------------------------
# Each is a set of choices applied to a scene (``apply_quality``, or ``[sph] quality`` in a
# scene file). resolution_factor divides the scene's spacing dx (the scene's own spacing is
# "balanced"). scripts/accuracy_study.py measures them next to its sweep and says whether
# each lies on the measured speed/accuracy front (docs/ACCURACY.md).
QUALITY_PRESETS: dict[str, dict] = {
    # half the resolution, twice the step: a quick look (front and profile shape); on the
    # CPU study (levels 4, 8) CFL 0.4 had the errors of CFL 0.2 on both cases at half the cost
    "fast": {"resolution_factor": 0.5, "kernel": "wendland", "density_mode": "continuity",
             "integrator": "symplectic", "cfl": 0.4, "precision": "float32"},
    # the validated scheme (docs/SPH.md) at CFL 0.2 with Verlet: one force evaluation a step
    # instead of two; on the CPU study (levels 4, 8) it had symplectic's errors on both
    # cases at about half the cost (docs/ACCURACY.md), so symplectic was off the front
    "balanced": {"resolution_factor": 1.0, "kernel": "wendland", "density_mode": "continuity",
                 "integrator": "verlet", "cfl": 0.2, "precision": "float32"},
    # twice the resolution of the validated scheme: on the exact cases every choice at one
    # resolution lost to Wendland at the next (the cubic spline, once this preset, had 1.8x
    # Wendland's Taylor-Green error and 1.3x its Poiseuille error at the same resolution and
    # cost, and its one low hydrostatic point on the GPU study did not hold at 40); float32,
    # as mixed and float64 gave the same errors to three digits on every case
    # (docs/ACCURACY_CPU.md)
    "accurate": {"resolution_factor": 2.0, "kernel": "wendland", "density_mode": "continuity",
                 "integrator": "symplectic", "cfl": 0.2, "precision": "float32"},
}
QUALITIES = tuple(QUALITY_PRESETS)
QUALITY_KEYS = ("resolution_factor", "kernel", "density_mode", "integrator", "cfl", "precision")


def apply_quality(scene: SPHScene, quality: str, keep=()) -> SPHScene:
    """``scene`` with the choices of preset ``quality``. Override rule: the SPHScene fields
    named in ``keep`` (those a scene file gives explicitly: kernel, density_mode,
    integrator, cfl, precision) stay the scene's; the preset sets the others; its
    resolution_factor always divides dx (the scene's dx is the 'balanced' resolution)."""
    if not isinstance(quality, str):
        raise TypeError(f"quality must be a string, one of {QUALITIES}; got "
                        f"{type(quality).__name__} {quality!r}")
    if quality not in QUALITY_PRESETS:
        raise ValueError(f"quality must be one of {QUALITIES}, got {quality!r}")
    preset = QUALITY_PRESETS[quality]
    changes = {"dx": scene.dx / preset["resolution_factor"]}
    for key in ("kernel", "density_mode", "cfl", "precision", "integrator"):
        if key not in keep:
            changes[key] = preset[key]
    return scene.replace(**changes)


def check_scene(scene: SPHScene) -> None:
    if scene.dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {scene.dim}")
    if scene.kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {tuple(KERNELS)}, got {scene.kernel!r}")
    if scene.eos not in EOSES:
        raise ValueError(f"eos must be one of {tuple(EOSES)}, got {scene.eos!r}")
    if scene.integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {scene.integrator!r}")
    if scene.verlet_steps is not None and (isinstance(scene.verlet_steps, bool) or
                                           not isinstance(scene.verlet_steps, (int, np.integer))
                                           or scene.verlet_steps < 1):
        raise ValueError(f"verlet_steps must be a whole number >= 1 (Verlet's corrective step "
                         f"every so many steps) or None for the measured default, got "
                         f"{scene.verlet_steps!r}")
    if scene.precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {scene.precision!r} "
                         f"('mixed': float32 with float64 sums; 'float64': a float64 state)")
    if scene.density_mode not in DENSITY_MODES:
        raise ValueError(f"density_mode must be one of {DENSITY_MODES}, "
                         f"got {scene.density_mode!r}")
    if not (math.isfinite(scene.laminar_nu) and scene.laminar_nu >= 0):
        raise ValueError(f"laminar_nu must be a finite number >= 0 (m^2/s), "
                         f"got {scene.laminar_nu!r}")
    if not (isinstance(scene.eta2_factor, (int, float)) and 0 < scene.eta2_factor <= 1):
        raise ValueError(f"eta2_factor (eta^2 / h^2) must be a number in (0, 1], "
                         f"got {scene.eta2_factor!r}")
    for name in ("dx", "h_factor", "rest_density", "cfl"):
        v = getattr(scene, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if scene.kernel != "lucy" and scene.support > scene.wall_layers * scene.dx and \
            scene.wall_layers > 0:
        raise ValueError(f"wall_layers = {scene.wall_layers} do not cover the kernel support "
                         f"{scene.support:.4g} m (dx = {scene.dx:.4g} m)")
    _check_periodic(scene)
    _check_case(scene)
    _check_probes(scene)
    if scene.settle_time > 0 and not scene.settle_tau > 0:
        raise ValueError(f"settle_tau must be > 0 when settle_time > 0, got {scene.settle_tau}")
    if not 0 < scene.cfl <= 0.5:
        raise ValueError(f"cfl must be in (0, 0.5], got {scene.cfl}")
    if not isinstance(scene.allow_unstable_dt, bool):
        raise ValueError(f"allow_unstable_dt must be true or false, got "
                         f"{scene.allow_unstable_dt!r}")
    if scene.fixed_dt is not None:
        limit = scene.stable_dt()
        if not (math.isfinite(scene.fixed_dt) and scene.fixed_dt > 0):
            raise ValueError(f"fixed_dt must be a finite number > 0, got {scene.fixed_dt!r}")
        if scene.fixed_dt_past_limit():
            share = f"{VERLET_LAMINAR_FRACTION:g} x " if scene.integrator == "verlet" else ""
            raise ValueError(
                f"fixed_dt = {scene.fixed_dt:.4g} s is above the stable limit {limit:.4g} s "
                f"(CFL {scene.cfl} x min(h / c0 = {scene.h / scene.c0:.4g} s, "
                f"sqrt(h / g) = {scene.force_dt():.4g} s)"
                + (f", laminar {share}0.125 h^2 / nu = {scene.viscous_dt():.4g} s"
                   if scene.laminar_nu > 0 else "") + "); a stability study runs it with "
                "allow_unstable_dt = true ([time] in a scene file; validate --allow-unstable-dt), "
                "the run stopped with its step, particle and quantity where it diverges")


def _check_case(scene: SPHScene) -> None:
    """A case's choice, its periodic axes (each spanning >= 4 kernel supports, in whole
    spacings) and its parameters."""
    if scene.case not in CASES:
        raise ValueError(f"case must be one of {CASES}, got {scene.case!r}")
    if not isinstance(scene.periodic, tuple) or len(set(scene.periodic)) != len(scene.periodic) \
            or any(a not in AXES[:scene.dim] for a in scene.periodic):
        raise ValueError(f"periodic must name distinct axes of {AXES[:scene.dim]}, got "
                         f"{scene.periodic!r}")
    if scene.periodic and scene.case == "tank":
        raise ValueError("periodic axes belong to the exact cases (case = 'taylor-green', "
                         "'poiseuille', 'couette'); a tank's slab uses periodic_z")
    if scene.periodic and scene.periodic_z:
        raise ValueError("periodic and periodic_z together; allowed: one of them")
    for axis in scene.periodic:
        side = float(scene.fluid_size[AXES.index(axis)])
        cells = side / scene.support
        if cells < PERIODIC_CELLS_Z:
            raise ValueError(f"periodic {axis}: the period {side:.4g} m spans {cells:.3g} kernel "
                             f"supports; allowed: at least {PERIODIC_CELLS_Z} (a smaller h_factor "
                             f"or a finer spacing)")
        if abs(side / scene.dx - round(side / scene.dx)) > 1e-6 * side / scene.dx:
            raise ValueError(f"periodic {axis}: the period {side:.6g} m is not a whole number of "
                             f"spacings dx = {scene.dx:.6g} m")
    needs = {"taylor-green": ("x", "y"), "poiseuille": ("x",), "couette": ("x",)}
    if scene.case in needs and tuple(sorted(scene.periodic)) != needs[scene.case]:
        raise ValueError(f"case {scene.case!r} is periodic in {needs[scene.case]}, got "
                         f"periodic = {scene.periodic!r}")
    if scene.case == "drop" and scene.periodic:
        raise ValueError("case 'drop' is a free drop: no periodic axes")
    if scene.case in ("poiseuille", "couette") and not (scene.wall_layers > 0 and
                                                         scene.wall_no_slip):
        raise ValueError(f"case {scene.case!r} needs no-slip walls (wall_layers > 0, "
                         f"wall_no_slip)")
    if scene.case in ("taylor-green", "drop") and scene.wall_layers > 0 and \
            scene.tank_size[0] > 0:
        raise ValueError(f"case {scene.case!r} has no walls; allowed: [walls] type = 'none'")
    if scene.body_force is not None and not all(math.isfinite(v) for v in scene.body_force):
        raise ValueError(f"body_force must be finite numbers (m/s^2), got {scene.body_force!r}")
    if not (math.isfinite(scene.shifting) and 0 <= scene.shifting <= 10):
        raise ValueError(f"shifting must be a number in [0, 10] (particle shifting's A; 2 is "
                         f"Skillen et al.'s), got {scene.shifting!r}")
    if not (math.isfinite(scene.transport_pressure) and scene.transport_pressure >= 0):
        raise ValueError(f"transport_pressure must be a number >= 0 in Pa (the transport "
                         f"velocity's background pressure), got {scene.transport_pressure!r}")
    if scene.transport_pressure > 0 and scene.shifting > 0:
        raise ValueError("shifting and transport_pressure are two forms of one shift: set one "
                         "of them, the other 0")
    for name in ("wall_speed", "flow_speed", "strain_rate"):
        if not math.isfinite(getattr(scene, name)):
            raise ValueError(f"{name} must be a finite number, got {getattr(scene, name)!r}")
    if scene.wall_speed != 0 and scene.case != "couette":
        raise ValueError("wall_speed moves the upper wall of case 'couette' only")


def _check_probes(scene: SPHScene) -> None:
    """Probes: distinct names, each a point of three finite coordinates (z = 0 in 2D)."""
    if not isinstance(scene.probes, tuple):
        raise ValueError(f"probes must be a tuple of (name, (x, y, z)), got {scene.probes!r}")
    names = [p[0] for p in scene.probes if isinstance(p, tuple) and len(p) == 2]
    if len(names) != len(scene.probes) or len(set(names)) != len(names) or \
            not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"probes must be (name, (x, y, z)) with distinct names, got "
                         f"{scene.probes!r}")
    for name, point in scene.probes:
        if len(point) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                      for v in point) or (scene.dim == 2 and point[2] != 0):
            raise ValueError(f"probe {name!r} must be 3 finite coordinates in m (z = 0 in 2D), "
                             f"got {point!r}")
    if scene.probes and (scene.periodic or scene.periodic_z):
        raise ValueError("probes read a tank's fluid; allowed: no probes in a scene with "
                         "periodic axes")
    every = scene.probe_every
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"probe_every must be a whole number >= 1 (steps), got {every!r}")


def _check_periodic(scene: SPHScene) -> None:
    """periodic_z: a 3D scene whose tank has walls around x and y only."""
    if not isinstance(scene.periodic_z, bool):
        raise ValueError(f"periodic_z must be true or false, got {scene.periodic_z!r}")
    if not scene.periodic_z:
        return
    if scene.dim != 3:
        raise ValueError(f"periodic_z needs dim = 3 (a slab periodic in z), got dim = "
                         f"{scene.dim}; allowed: dim 3 with periodic_z, or dim 2 without it")
    if scene.tank_size[0] > 0 and scene.tank_size[2] != 0:
        raise ValueError(f"periodic_z: the tank has z walls (tank z = {scene.tank_size[2]:g} m); "
                         f"allowed: tank z = 0, walls around x and y only, extruded through "
                         f"the period")
    if scene.fluid_size[2] != 0:
        raise ValueError(f"periodic_z: the fluid fills the period in z (nz dx), got fluid z = "
                         f"{scene.fluid_size[2]:g} m; allowed: fluid z = 0")
    if scene.centre is not None:
        raise ValueError("periodic_z: a slab's fluid block sits at the tank's corner; allowed: "
                         "no centre")
