"""The SPH sections of a scene file: domain, time, the fluid block, [walls], [sph]."""
from __future__ import annotations

import numpy as np

from ..models.sph import (
    CASES,
    DENSITY_MODES,
    EOSES,
    INTEGRATORS,
    KERNELS,
    PRECISIONS,
    QUALITIES,
    QUALITY_PRESETS,
    SPHScene,
    check_scene,
    grid_for,
)
from .scene import Scene
from .tables import (
    MISSING,
    SceneError,
    Table,
    check_count,
    check_memory,
    parse_output,
    parse_time,
    sph_host_bytes_per_particle,
)

# spellings of the file alone: the model has a viscosity alpha (0: none) and walls or none
SPH_VISCOSITY = ("monaghan", "none")
SPH_WALLS = ("adami", "none")
BLOCK_TYPES = ("box",)


def parse_sph(root: Table, name, description, source, text) -> Scene:
    """An SPH scene from the file's tables (``root``), [scene] already read."""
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
    # quality preset (QUALITY_PRESETS): defaults for the keys the file leaves out
    quality = ph.choice("quality", QUALITIES, what="quality preset") \
        if ph.has("quality") else None
    preset = QUALITY_PRESETS[quality] if quality else {}
    dt, steps, t_end, _iterations, t = parse_time(root, "sph")
    cfl = t.number("cfl", preset.get("cfl", 0.2), low=0.0, high=0.5, low_open=True)
    settle_time = t.number("settle_time", 0.0, low=0.0,
                           allowed="a number >= 0 (s of velocity relaxation at the start)")
    settle_tau = t.number("settle_tau", 0.0, low=0.0,
                          allowed="a number > 0 when settle_time > 0 (relaxation time, s)")
    if settle_time > 0 and settle_tau <= 0:
        raise t.error("settle_tau", "must be > 0 when settle_time > 0", "a number > 0 (s)")
    static = t.boolean("static", False)  # evaluate rho and p, never move (the thesis case)
    unstable_dt = t.boolean("allow_unstable_dt", False)  # a fixed dt past the limit runs
    t.finish()

    raw = root.raw("block", MISSING, "one [[block]] table: the fluid box")
    if not isinstance(raw, list) or len(raw) != 1:
        raise root.error("block", "an SPH scene has one fluid block",
                         "exactly one [[block]] of type 'box'")
    b = Table(raw[0], "[[block]] 1", source)
    b.choice("type", BLOCK_TYPES, what="block type for an SPH scene")
    size = b.vector("size", sides, allowed=f"{side_text} (the fluid box)")
    dx = b.number("spacing", low=0.0, low_open=True,
                  allowed="a number > 0 in m: the particle spacing dx (a quality preset "
                          "divides it by its resolution_factor)")
    dx /= preset.get("resolution_factor", 1.0)
    if any(v <= 0 for v in size):
        raise b.error("size", "lengths must be > 0", side_text)
    counts = [round(v / dx) for v in size]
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

    kernel = ph.choice("kernel", KERNELS, preset.get("kernel", MISSING), what="SPH kernel")
    h_factor = ph.number("h_factor", 2 ** 0.5, low=0.0, low_open=True,
                         allowed="a number > 0: h = h_factor dx")
    density = ph.choice("density", DENSITY_MODES, preset.get("density_mode", MISSING),
                        what="density method")
    delta = ph.number("delta_sph", 0.1 if density == "continuity" else 0.0, low=0.0, high=1.0)
    eos = ph.choice("eos", EOSES, what="equation of state")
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
    eta2 = ph.number("eta2", 0.01, low=0.0, high=1.0, low_open=True,
                     allowed="a number in (0, 1]: eta^2 / h^2, the pair terms' 1 / (r^2 + "
                             "eta^2) regularisation (0.01; Poiseuille's 1e-4: docs/SPH.md)")
    laminar = ph.number("laminar_viscosity", 0.0, low=0.0,
                        allowed="a kinematic viscosity >= 0 in m^2/s (water: 1e-6; 0: no "
                                "laminar term)")
    gravity = ph.number("gravity", 9.8, low=0.0,
                        allowed="a number >= 0 in m/s^2, along -y")
    weight = ph.number("specific_weight", None, low=0.0, low_open=True,
                       allowed="a number > 0 in N/m^3 (default rho_0 g)") \
        if ph.has("specific_weight") else None
    integrator = ph.choice("integrator", INTEGRATORS, preset.get("integrator", INTEGRATORS[0]),
                           what="integrator")
    verlet_steps = ph.integer("verlet_steps", None, low=1,
                              allowed="a whole number >= 1: Verlet's corrective step every so "
                                      "many steps (default: the measured stable N_s, "
                                      "docs/SPH.md)") if ph.has("verlet_steps") else None
    shifting = ph.number("shifting", 0.0, low=0.0, high=10.0,
                         allowed="a number in [0, 10]: particle shifting's A (Lind et al. "
                                 "2012; 2 as Skillen et al. 2013), 0: none")
    transport = ph.number("transport_pressure", 0.0, low=0.0,
                          allowed="a pressure >= 0 in Pa: the transport velocity's background "
                                  "pressure p_b (Adami et al. 2013), 0: none")
    precision = ph.choice("precision", PRECISIONS, preset.get("precision", "float32"),
                          what="precision ('mixed': float32 with float64 sums; 'float64': "
                               "a float64 state)")
    ph.finish()
    every, checkpoint_every = parse_output(root)
    case = _parse_case(root, dim)
    probes, probe_every = _parse_probes(root, dim)

    try:
        scene_sph = SPHScene(
            name=name, dim=dim, dx=dx, fluid_size=_xyz(size), tank_size=_xyz(tank),
            wall_layers=layers, kernel=kernel, h_factor=h_factor, eos=eos, density_mode=density,
            rest_density=rho0, sound_speed=sound_speed, coef_sound=coef_sound, tait_gamma=gamma,
            gravity=gravity, specific_weight=weight, visc_alpha=alpha, delta_sph=delta, cfl=cfl,
            wall_no_slip=no_slip, settle_time=settle_time, settle_tau=settle_tau,
            integrator=integrator, laminar_nu=laminar, eta2_factor=eta2, periodic_z=periodic,
            verlet_steps=verlet_steps, fixed_dt=dt if dt > 0 else None,
            allow_unstable_dt=unstable_dt, t_end=t_end,
            centre=_xyz(centre) if centre is not None else None, precision=precision,
            static=static, shifting=shifting,
            transport_pressure=transport, probes=probes, probe_every=probe_every, **case)
        check_scene(scene_sph)
    except ValueError as exc:
        raise SceneError(f"{source}: {exc}; allowed: see particles/scenes/dambreak.toml") \
            from None
    if scene_sph.case != "tank":
        return _case_scene(scene_sph, name, description, source, text, dt, steps, t_end,
                           every, checkpoint_every, dx, precision)
    # a periodic slab repeats the x-y lattices on nz layers
    repeat_z = scene_sph.period_layers if periodic else 1
    n_fluid = int(np.prod(counts)) * repeat_z
    n_wall = 0
    if layers:
        tc = [round(v / dx) for v in tank]
        outer = np.prod([c + 2 * layers for c in tc])
        inner = np.prod([c if k != 1 else c + layers for k, c in enumerate(tc)])
        n_wall = int(outer - inner) * repeat_z
    n = n_fluid + n_wall
    check_count(n, f"{source}: [[block]] 1 (fluid and wall particles)")
    check_memory(n, f"{source}: [[block]] 1 spacing = {dx:g} ({n} particles)",
                 sph_host_bytes_per_particle(precision))
    # the extent the grid must hold: the walls' outside (or the block without walls)
    corner = [v + layers * dx for v in _xyz(tank if layers else size)]
    return _scene_on_grid(scene_sph, np.array([[0.0, 0.0, 0.0, 1.0], [*corner, 1.0]]), n, dx,
                          name=name, description=description, source=source, text=text,
                          timestep=dt, steps=steps, t_end=t_end, output_every=every,
                          checkpoint_every=checkpoint_every)


def _scene_on_grid(scene_sph, extent, n: int, dx: float, source, **fields) -> Scene:
    """The Scene, once the grid is known to hold ``extent`` (refused in one line if not)."""
    try:
        grid_for(scene_sph, extent)
    except ValueError as exc:
        raise SceneError(f"{source}: [[block]] 1 spacing = {dx:g}: {exc}; allowed: a coarser "
                         f"spacing") from None
    return Scene(model="sph", source=source, num_particles=n, grid_size=(0, 0, 0),
                 particle_radius=dx / 2, sph=scene_sph, **fields)


def _parse_probes(root: Table, dim: int) -> tuple[tuple, int]:
    """[probes]: ``every`` (steps between samples) and NAME = a point ([x, y] in 2D) or a list
    of points (named NAME_1, NAME_2, ...): the pressure probes, in file order."""
    p = root.table("probes", {})
    every = p.integer("every", 10, low=1, allowed="an integer >= 1 (steps between samples)")
    allowed = f"a point of {dim} numbers in m, or a list of such points"
    probes = []
    for name in [k for k in p.data if k != "every"]:
        value = p.raw(name, MISSING, allowed)
        points = value if isinstance(value, list) and value and \
            all(isinstance(v, list) for v in value) else [value]
        for v in points:
            if not isinstance(v, list) or len(v) != dim or any(
                    isinstance(c, bool) or not isinstance(c, (int, float)) for c in v) or \
                    not all(np.isfinite(v)):
                raise p.error(name, f"must be {dim} finite numbers or a list of such", allowed)
        names = [name] if len(points) == 1 and points[0] is value else \
            [f"{name}_{k + 1}" for k in range(len(points))]
        probes += [(n, _xyz(tuple(float(c) for c in v))) for n, v in zip(names, points)]
    p.finish()
    return tuple(probes), every


def _parse_case(root: Table, dim: int) -> dict:
    """[case]: the initial state (CASES; 'tank' without the table) and its parameters, as
    SPHScene fields."""
    c = root.table("case", {})
    case = c.choice("type", CASES, "tank", what="case")
    raw = c.raw("periodic", [], "a list of axis names, e.g. ['x', 'y']")
    axes = ("x", "y", "z")[:dim]
    if not isinstance(raw, list) or any(a not in axes for a in raw) or len(set(raw)) != len(raw):
        raise c.error("periodic", "must list distinct axes", f"a list of {list(axes)}")
    out = {"case": case, "periodic": tuple(raw)}
    if c.has("body_force"):
        out["body_force"] = _xyz(c.vector("body_force", dim,
                                          allowed=f"{dim} numbers in m/s^2 (replaces gravity)"))
    out["flow_speed"] = c.number("speed", 0.0, allowed="a number in m/s (taylor-green's U)")
    out["strain_rate"] = c.number("rate", 0.0, allowed="a number in 1/s (drop's A0)")
    out["wall_speed"] = c.number("wall_speed", 0.0,
                                 allowed="a number in m/s (couette's upper wall along x)")
    c.finish()
    if case == "tank" and any(out[k] for k in ("flow_speed", "strain_rate", "wall_speed")):
        raise c.error("type", "speed, rate and wall_speed belong to a case",
                      ", ".join(repr(k) for k in CASES[1:]))
    return out


def _case_scene(scene_sph, name, description, source, text, dt, steps, t_end, every,
                checkpoint_every, dx, precision) -> Scene:
    """The Scene of an exact case ([case] type), its counts and grid checked."""
    from ..models.sph.cases import case_counts, case_extent
    n_fluid, n_wall = case_counts(scene_sph)
    n = n_fluid + n_wall
    check_count(n, f"{source}: [case] {scene_sph.case} (fluid and wall particles)")
    check_memory(n, f"{source}: [[block]] 1 spacing = {dx:g} ({n} particles)",
                 sph_host_bytes_per_particle(precision))
    return _scene_on_grid(scene_sph, case_extent(scene_sph), n, dx, name=name,
                          description=description, source=source, text=text, timestep=dt,
                          steps=steps, t_end=t_end, output_every=every,
                          checkpoint_every=checkpoint_every)


def _xyz(v) -> tuple:
    """x, y (and z) lengths as three, z = 0 where the file gives two."""
    return tuple(v) + (0.0,) * (3 - len(v))
