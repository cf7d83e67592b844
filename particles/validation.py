"""Validation of the SPH code against the thesis, hydrostatics and Koshizuka & Oka.

``validate_thesis``      Table 3-4 of the seed thesis: the hydrostatic masses, and the
                         density and pressure computed statically (no motion) with the
                         thesis's kernel (Lucy, h = 2 dx) and EOS (2.8).
``validate_hydrostatic`` an open tank settles under gravity; the pressure of each
                         layer against rho_0 g z.
``validate_dambreak``    the surge front Z = x / L against T = t sqrt(2 g / L).
``validate_exact``       Taylor-Green, Poiseuille, Couette, the elliptical drop against
                         their exact solutions (particles/exact.py).

Each returns a JSON-ready dict with ``passed`` and the numbers, and can plot.

Density correction for the thesis case. Plain summation rho_i = sum_j m_j W_ij
on the cubic lattice with the Lucy kernel at h = 2 dx gives 1.45 % too much in
the interior (the lattice kernel sum sum_j dx^3 W_ij is 1.0145, not 1), which
with Cs = 100 is 150 kPa of spurious pressure. We use the Shepard (kernel-sum)
normalisation rho_i = sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij, with the volumes
m_j / rho_j = dx^3 of the thesis's particles (2.21); both numbers are reported.
"""
from __future__ import annotations

import json
import math

import numpy as np

from . import exact
from .models import sph
from .scene import cases

# Table 3-4 of the thesis: depth (m), P (Pa), rho (kg/m^3), m (kg); the level at
# Z = 1.000 m is missing from the thesis's table and is filled in from (3.3)-(3.6).
THESIS_TABLE = [
    (0.111, 1088.889, 1000.109, 10.975), (0.333, 3266.667, 1000.327, 10.978),
    (0.556, 5444.444, 1000.544, 10.980), (0.778, 7622.222, 1000.762, 10.982),
    (1.000, 9800.000, 1000.980, 10.985), (1.222, 11977.778, 1001.198, 10.987),
    (1.444, 14155.556, 1001.416, 10.989), (1.667, 16333.333, 1001.633, 10.992),
    (1.889, 18511.111, 1001.851, 10.994), (2.111, 20688.889, 1002.069, 10.997),
]
THESIS_PROGRAM_LEVEL4 = {"density": 262.365, "pressure": 73763.51, "mass": 10.977}

# Koshizuka & Oka (1996) surge front, T = t sqrt(2 g / L), Z = x / L
KOSHIZUKA_OKA = [(0.000, 1.000), (0.381, 1.111), (0.769, 1.252), (1.153, 1.505),
                 (1.537, 1.892), (1.935, 2.241), (2.323, 2.615), (2.719, 3.003),
                 (3.096, 3.624)]
# The same experiment as digitised a second time, rescaled to L = 1 m (time s, front m;
# ../shared/reference/sph-validation.md). Context only: the acceptance is the table above.
# At T = 2.3 it lies about 7 % ahead of the table: the spread of the experimental data.
KOSHIZUKA_OKA_RESCALED_1M = [(0.0920, 1.128), (0.1907, 1.244), (0.2663, 1.464),
                             (0.3221, 1.695), (0.3681, 1.903), (0.4140, 2.123),
                             (0.4466, 2.365), (0.4958, 2.584), (0.5219, 2.804),
                             (0.5646, 3.034), (0.5940, 3.219), (0.6366, 3.462),
                             (0.6693, 3.704), (0.7021, 3.900), (0.7513, 4.132)]


def second_digitisation() -> list[tuple[float, float]]:
    """KOSHIZUKA_OKA_RESCALED_1M as (T, Z): T = t sqrt(2 g / 1 m), Z = x / 1 m."""
    return [(t * math.sqrt(2.0 * 9.8), x) for t, x in KOSHIZUKA_OKA_RESCALED_1M]


# -- thesis ----------------------------------------------------------------------------
def validate_thesis(backend: str = "auto", fast: bool = False,
                    stencil: int = 1) -> dict:
    scene = cases.thesis_tank()
    system = sph.SPHSystem(scene, backend=backend, fast=fast, stencil=stencil)
    b = system.backend
    system.neighbours(system.pos, system.vel, system.rho)
    dens, ksum = system.density_summation()
    raw = b.to_host(dens).astype(np.float64)
    shepard = raw / b.to_host(ksum).astype(np.float64)
    # pressures with the thesis's EOS kernel (2.8), on the backend
    press = b.empty(system.n, system.real)
    b.sph_eos(press, system.xp_array(shepard), system.n)
    p_corr = b.to_host(press).astype(np.float64)
    b.sph_eos(press, system.xp_array(raw), system.n)
    p_raw = b.to_host(press).astype(np.float64)

    parts = system.particles
    pos = parts.pos[:, :3].astype(np.float64)
    dx, h = scene.dx, scene.h
    half = 0.5 * parts.info["counts"][0] * dx          # the fluid block is [-half, half]^3
    margin = half - np.abs(pos)                         # distance to the block's faces
    inside_xz = (margin[:, 0] >= h - 1e-6) & (margin[:, 2] >= h - 1e-6)
    inside = inside_xz & (margin[:, 1] >= h - 1e-6)
    depth = sph.hydrostatic_depth(pos[:, 1], parts.info["y_top"], dx)
    rho_th = sph.hydrostatic_density(depth, scene)
    p_th = sph.hydrostatic_pressure(depth, scene.gamma_w)
    mass = parts.mass.astype(np.float64)

    levels = []
    for k, (z_tab, p_tab, rho_tab, m_tab) in enumerate(THESIS_TABLE):
        sel = (parts.layer == k) & inside_xz
        d_th = float(np.mean(depth[sel]))
        lvl = {
            "level": k + 1, "depth_m": round(d_th, 6), "depth_table_m": z_tab,
            "mass_kg": float(np.mean(mass[parts.layer == k])), "mass_table_kg": m_tab,
            "density_theory": float(np.mean(rho_th[sel])), "density_table": rho_tab,
            "density": float(np.mean(shepard[sel])),
            "density_uncorrected": float(np.mean(raw[sel])),
            "pressure_theory": float(np.mean(p_th[sel])), "pressure_table": p_tab,
            "pressure": float(np.mean(p_corr[sel])),
            "pressure_uncorrected": float(np.mean(p_raw[sel])),
            "support_inside_fluid": bool(np.all(inside[sel])),
        }
        levels.append(lvl)
    err_rho = np.abs(shepard - rho_th)
    err_p = np.abs(p_corr - p_th) / p_th
    l4 = levels[3]
    checks = {
        "masses_match_table_3dp": all(round(lev["mass_kg"], 3) == lev["mass_table_kg"]
                                      for lev in levels),
        "level4_density_within_0.02": abs(l4["density"] - 1000.762) <= 0.02,
        "level4_pressure_within_2pct": abs(l4["pressure"] - 7622.2) <= 0.02 * 7622.2,
        "interior_density_within_0.02": bool(np.all(err_rho[inside] <= 0.02)),
        "interior_pressure_within_2pct": bool(np.all(err_p[inside] <= 0.02)),
    }
    return {
        "case": "thesis", "scene": scene.name, "backend": system.backend_note,
        "num_particles": system.n, "dx_m": dx, "h_m": h, "alpha_d": system.params.sphKernelConst,
        "correction": "Shepard: rho_i = sum_j m_j W_ij / sum_j (m_j/rho_j) W_ij",
        "levels": levels,
        "thesis_program_level4": THESIS_PROGRAM_LEVEL4,
        "interior_particles": int(inside.sum()),
        "interior_max_density_error": float(err_rho[inside].max()),
        "interior_max_pressure_rel_error": float(err_p[inside].max()),
        "interior_uncorrected_density_mean_excess_pct":
            float(np.mean(raw[inside] / rho_th[inside] - 1.0) * 100.0),
        "checks": checks, "passed": all(checks.values()),
    }


def thesis_table_text(result: dict) -> str:
    head = (f"{'lvl':>3} {'Z (m)':>6} {'m (kg)':>7} {'m tab':>7} {'rho theory':>10} "
            f"{'rho SPH':>10} {'rho plain':>10} {'p theory':>10} {'p SPH':>10} {'p plain':>10}"
            f" {'thesis rho':>10} {'thesis p':>9}  support")
    lines = [head]
    for lev in result["levels"]:
        th_rho = f"{THESIS_PROGRAM_LEVEL4['density']:10.3f}" if lev["level"] == 4 else f"{'':>10}"
        th_p = f"{THESIS_PROGRAM_LEVEL4['pressure']:9.2f}" if lev["level"] == 4 else f"{'':>9}"
        lines.append(
            f"{lev['level']:3d} {lev['depth_m']:6.3f} {lev['mass_kg']:7.3f} "
            f"{lev['mass_table_kg']:7.3f} "
            f"{lev['density_theory']:10.3f} {lev['density']:10.3f} "
            f"{lev['density_uncorrected']:10.3f} "
            f"{lev['pressure_theory']:10.1f} {lev['pressure']:10.1f} "
            f"{lev['pressure_uncorrected']:10.1f} {th_rho} {th_p}  "
            f"{'inside' if lev['support_inside_fluid'] else 'leaves the fluid'}")
    lines.append(f"rho SPH: {result['correction']}; rho plain: sum_j m_j W_ij (uncorrected, "
                 f"{result['interior_uncorrected_density_mean_excess_pct']:+.2f} % "
                 "in the interior)")
    lines.append(f"{result['interior_particles']} particles with the support inside the fluid: "
                 f"max |rho - theory| = {result['interior_max_density_error']:.4f} kg/m^3, "
                 f"max |p - theory| / p = {100 * result['interior_max_pressure_rel_error']:.3f} %")
    return "\n".join(lines + _check_lines(result))


def plot_thesis(result: dict, path: str) -> None:
    plt = _pyplot()
    lv = result["levels"]
    z = [lev["depth_m"] for lev in lv]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    ax[0].plot([lev["density_theory"] for lev in lv], z, "k-", label="theory (3.4-3.5)")
    ax[0].plot([lev["density"] for lev in lv], z, "o", label="SPH, Shepard-normalised")
    ax[0].plot([lev["density_uncorrected"] for lev in lv], z, "x", label="SPH, plain summation")
    ax[0].set_xlim(995, 1020)
    ax[0].set_xlabel("density (kg/m$^3$)")
    ax[0].set_ylabel("depth Z (m)")
    ax[0].invert_yaxis()
    ax[0].legend(fontsize=8)
    ax[0].set_title("thesis tank: density by level (thesis got 262.4 at level 4)", fontsize=9)
    ax[1].plot([lev["pressure_theory"] for lev in lv], z, "k-", label="theory gamma Z")
    ax[1].plot([lev["pressure"] for lev in lv], z, "o", label="SPH, Shepard-normalised")
    ax[1].plot([result["thesis_program_level4"]["pressure"]], [lv[3]["depth_m"]], "rs",
               label="thesis program, level 4")
    ax[1].set_xlabel("pressure (Pa)")
    ax[1].invert_yaxis()
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- hydrostatic -----------------------------------------------------------------------
def layer_profile(state: dict, scene: sph.SPHScene) -> list[dict]:
    """Mean pressure per initial fluid row, depth from the settled free surface."""
    fluid = state["type"] == sph.FLUID
    layer = state["layer"][fluid]
    y = state["pos"][fluid, 1].astype(np.float64)
    p = state["press"][fluid].astype(np.float64)
    top = float(np.mean(y[layer == 0])) + 0.5 * scene.dx
    rows = []
    for k in range(int(layer.max()) + 1):
        sel = layer == k
        z = top - float(np.mean(y[sel]))
        rows.append({"layer": k, "depth_m": z, "pressure": float(np.mean(p[sel])),
                     "pressure_theory": scene.rest_density * scene.gravity * z})
    return rows


def validate_hydrostatic(resolution: int = 20, backend: str = "auto", t_end: float | None = None,
                         progress=None, fixed_dt: float | None = None,
                         changes: dict | None = None, fast: bool = False,
                         stencil: int = 1, skin: float | None = None) -> dict:
    """The settled tank's layer pressures; ``changes``: SPHScene fields (e.g. integrator);
    ``fast``: the grid's fast mode; ``stencil``: its search's reach in cells; ``skin``: a
    neighbour list kept over steps (SPHSystem)."""
    scene = cases.hydrostatic(resolution).replace(fixed_dt=fixed_dt, **(changes or {}))
    if t_end is not None:
        scene = scene.replace(t_end=t_end)
    system = sph.SPHSystem(scene, backend=backend, fast=fast, stencil=stencil, skin=skin)
    history = []

    def record(s):
        st = s.host_state()
        f = st["type"] == sph.FLUID
        vmax = float(np.max(np.linalg.norm(st["vel"][f, :3], axis=1)))
        history.append({"t": s.time, "steps": s.steps, "max_speed": vmax})
        if progress:
            progress(f"t = {s.time:.3f} s  steps = {s.steps}  max speed = {vmax:.4g} m/s")

    system.run(scene.t_end, record, every=scene.t_end / 20)
    state = system.host_state()
    rows = layer_profile(state, scene)
    H, rho0, g = scene.fluid_height, scene.rest_density, scene.gravity
    tol = 0.02 * rho0 * g * H
    deep = [r for r in rows if r["depth_m"] > 2.0 * scene.h]
    worst = max(abs(r["pressure"] - r["pressure_theory"]) for r in deep)
    fluid = state["type"] == sph.FLUID
    pos = state["pos"][fluid]
    W = scene.tank_size[0]
    inside = (pos[:, 0] > 0) & (pos[:, 0] < W) & (pos[:, 1] > 0) & (pos[:, 1] < scene.tank_size[1])
    vmax = history[-1]["max_speed"]
    vref = math.sqrt(g * H)
    speeds = np.linalg.norm(state["vel"][fluid, :3], axis=1)
    k = int(np.argmax(speeds))
    fastest = {"index": int(np.nonzero(fluid)[0][k]), "x": float(pos[k, 0]), "y": float(pos[k, 1]),
               "layer": int(state["layer"][fluid][k]), "speed": float(speeds[k])}
    checks = {
        "layers_deeper_than_2h_within_2pct_rho0gH": worst <= tol,
        "no_particle_left_the_tank": bool(np.all(inside)),
        "max_speed_below_1pct_sqrt_gH": vmax < 0.01 * vref,
    }
    return {"case": "hydrostatic", "backend": system.backend_note,
            "grid_mode": system.grid_mode, "stencil": system.stencil, "skin": system.skin,
            "resolution": resolution,
            "integrator": scene.integrator,
            "num_particles": system.n, "num_fluid": int(fluid.sum()), "dx_m": scene.dx,
            "h_m": scene.h, "c0": scene.c0, "t_end": system.time, "steps": system.steps,
            "layers": rows, "worst_layer_error_Pa": worst,
            "worst_layer_error_over_rho0gH": worst / (rho0 * g * H),
            "tolerance_Pa": tol, "max_speed": vmax, "max_speed_over_sqrt_gH": vmax / vref,
            "particles_outside": int((~inside).sum()), "fastest_particle": fastest,
            "history": history,
            "checks": checks, "passed": all(checks.values())}


def hydrostatic_text(r: dict) -> str:
    lines = [f"hydrostatic, {r['resolution']} particles deep ({r['num_fluid']} fluid, "
             f"{r['num_particles']} in all), t = {r['t_end']:.3f} s in {r['steps']} steps",
             f"{'layer':>5} {'z (m)':>8} {'p SPH (Pa)':>11} {'rho0 g z':>10} {'err/rho0gH':>10}"]
    H = r["tolerance_Pa"] / 0.02
    for row in r["layers"]:
        lines.append(f"{row['layer']:5d} {row['depth_m']:8.4f} {row['pressure']:11.1f} "
                     f"{row['pressure_theory']:10.1f} "
                     f"{(row['pressure'] - row['pressure_theory']) / H:+10.4f}")
    lines.append(f"worst layer deeper than 2h: {r['worst_layer_error_over_rho0gH']:.4f} rho0 g H "
                 f"(limit 0.02); max speed {r['max_speed_over_sqrt_gH']:.4f} sqrt(gH) "
                 f"(limit 0.01); {r['particles_outside']} particles outside")
    f = r.get("fastest_particle")
    if f:
        lines.append(f"fastest particle {f['index']} (layer {f['layer']}) at x = {f['x']:.4f}, "
                     f"y = {f['y']:.4f} m: {f['speed']:.4g} m/s")
    return "\n".join(lines + _check_lines(r))


def _check_lines(result: dict) -> list[str]:
    """One PASS/FAIL line per acceptance check of a validation result."""
    return [f"  {'PASS' if ok else 'FAIL'}  {name}" for name, ok in result["checks"].items()]


def plot_hydrostatic(results: list[dict], path: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    for r in results:
        z = [row["depth_m"] for row in r["layers"]]
        ax.plot([row["pressure"] for row in r["layers"]], z, ".",
                label=f"SPH, {r['resolution']} deep")
    rows = results[-1]["layers"]
    ax.plot([row["pressure_theory"] for row in rows], [row["depth_m"] for row in rows], "k-",
            label="rho0 g z")
    ax.invert_yaxis()
    ax.set_xlabel("pressure (Pa)")
    ax.set_ylabel("depth z (m)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- dam break -------------------------------------------------------------------------
# water's capillary length sqrt(sigma / (rho g)) at 20 C (sigma = 0.0728 N/m): about the
# thickness of a real tongue's rounded nose, below which a film on a dry floor is held by
# surface tension, which the scheme does not model (a context reading of the front only)
WATER_CAPILLARY_LENGTH = 2.7e-3


def surge_front(pos: np.ndarray, dx: float, min_thickness: float = 0.0) -> float:
    """Largest x of the fluid connected to the column along the floor: walk bins of width
    dx from the fluid's leftmost bin and stop at the first empty bin (isolated droplets
    are ignored; the column need not touch x = 0). ``min_thickness`` (m) > 0: the largest
    x of that run where the fluid stands at least that thick above the floor (the lowest
    particle's y less dx / 2), so a film thinner than it ahead of the tongue is left out."""
    keep = pos[:, 0] >= 0
    x, y = pos[keep, 0], pos[keep, 1]
    if len(x) == 0:
        return 0.0
    bins = np.floor(x / dx).astype(np.int64)
    first = int(bins.min())
    occupied = np.zeros(bins.max() + 2, dtype=bool)
    occupied[bins] = True
    empty = np.nonzero(~occupied[first:])[0]
    last = first + int(empty[0]) - 1  # last bin of the connected run
    if min_thickness > 0:
        top = np.full(bins.max() + 2, -np.inf)
        np.maximum.at(top, bins, y)
        thickness = top[first:last + 1] + 0.5 * dx - (y.min() - 0.5 * dx)  # top - floor
        thick = np.nonzero(thickness >= min_thickness)[0]
        if len(thick) == 0:
            return 0.0
        last = first + int(thick[-1])
    return float(x[bins == last].max() + 0.5 * dx)


def dambreak_geometry(scene: sph.SPHScene) -> str:
    """'2d', or 'periodic slab, nz layers, period P m'."""
    if scene.periodic_z:
        return f"periodic slab, {scene.period_layers} layers, period {scene.period_z:.6g} m"
    return f"{scene.dim}d"


def validate_dambreak(resolution: int = 20, backend: str = "auto", progress=None,
                      fixed_dt: float | None = None, length: float | None = None,
                      changes: dict | None = None, snapshots=(), slab: bool = False,
                      fast: bool = False,
                      stencil: int = 1, skin: float | None = None) -> dict:
    """The front against Koshizuka & Oka; ``length`` (m) and ``changes`` (SPHScene fields)
    vary the scene; ``snapshots``: times T at which the fluid state is kept (``snapshots``);
    ``slab``: the quasi-2D scene, a 3D slab periodic in z (``cases.dambreak(slab=True)``)."""
    scene = cases.dambreak(resolution, length=length, slab=slab).replace(
        fixed_dt=fixed_dt, **(changes or {}))
    system = sph.SPHSystem(scene, backend=backend, fast=fast, stencil=stencil, skin=skin)
    snaps, want = [], sorted(snapshots)
    L, g = scene.fluid_size[0], scene.gravity
    tscale = math.sqrt(2.0 * g / L)
    series = []

    def record(s):
        st = s.host_state()
        f = st["type"] == sph.FLUID
        front = surge_front(st["pos"][f], scene.dx)
        thick = surge_front(st["pos"][f], scene.dx, WATER_CAPILLARY_LENGTH)
        series.append({"T": s.time * tscale, "Z": front / L, "Z_capillary": thick / L,
                       "t": s.time, "steps": s.steps})
        while want and s.time * tscale >= want[0] - 1e-9:
            want.pop(0)
            snaps.append({"T": s.time * tscale, "pos": st["pos"][f], "vel": st["vel"][f],
                          "rho": st["rho"][f], "walls": st["pos"][~f]})
        if progress:
            progress(f"T = {s.time * tscale:.3f}  Z = {front / L:.3f}  steps = {s.steps}")

    system.run(scene.t_end, record, every=0.05 / tscale)
    T = np.array([p["T"] for p in series])
    Z = np.array([p["Z"] for p in series])
    # context: the front of fluid at least the capillary length thick (not an acceptance check)
    Zc = np.array([p["Z_capillary"] for p in series])
    points = []
    for T_ko, Z_ko in KOSHIZUKA_OKA:
        if T_ko > 2.5:
            continue
        z_sim = float(np.interp(T_ko, T, Z))
        points.append({"T": T_ko, "Z_experiment": Z_ko, "Z_sph": z_sim,
                       "rel_error": (z_sim - Z_ko) / Z_ko,
                       "rel_error_capillary": (float(np.interp(T_ko, T, Zc)) - Z_ko) / Z_ko})
    worst = max(abs(p["rel_error"]) for p in points)
    # context: the second digitisation of the same experiment (not an acceptance check)
    second = [(T2, Z2, (float(np.interp(T2, T, Z)) - Z2) / Z2) for T2, Z2 in
              second_digitisation() if T2 <= 2.5 and T2 <= T[-1]]
    checks = {"front_within_10pct_of_every_KO_point_T_le_2.5": worst <= 0.10}
    return {"case": "dambreak", "backend": system.backend_note,
            "grid_mode": system.grid_mode, "stencil": system.stencil, "skin": system.skin,
            "resolution": resolution,
            "geometry": dambreak_geometry(scene), "integrator": scene.integrator,
            "num_particles": system.n, "num_fluid": int(system.particles.info["num_fluid"]),
            "dx_m": scene.dx, "h_m": scene.h, "c0": scene.c0, "L_m": L,
            "steps": system.steps, "t_end": system.time, "points": points, "series": series,
            "worst_rel_error": worst,
            "second_digitisation_worst_rel_error": max((abs(e) for *_, e in second),
                                                       default=float("nan")),
            "capillary_front_worst_rel_error": max(abs(p["rel_error_capillary"])
                                                   for p in points),
            "length_m": L, "laminar_nu": scene.laminar_nu, "wall_no_slip": scene.wall_no_slip,
            "visc_alpha": scene.visc_alpha,
            "checks": checks, "passed": all(checks.values()),
            **({"snapshots": snaps} if snaps else {})}


def dambreak_text(r: dict) -> str:
    lines = [f"dam break ({r.get('geometry', '2d')}), {r['resolution']} particles across L "
             f"({r['num_fluid']} fluid, {r['num_particles']} in all), {r['steps']} steps",
             f"{'T':>6} {'Z K&O':>7} {'Z SPH':>7} {'error':>7}"]
    for p in r["points"]:
        lines.append(f"{p['T']:6.3f} {p['Z_experiment']:7.3f} {p['Z_sph']:7.3f} "
                     f"{100 * p['rel_error']:+6.1f}%")
    if "second_digitisation_worst_rel_error" in r:
        lines.append(f"context: against the second digitisation of the experiment (rescaled "
                     f"to L = 1 m), worst {100 * r['second_digitisation_worst_rel_error']:.1f} "
                     f"% for T <= 2.5")
    if "capillary_front_worst_rel_error" in r:
        lines.append(f"context: the front of fluid at least water's capillary length "
                     f"({1e3 * WATER_CAPILLARY_LENGTH:.1f} mm) thick, worst "
                     f"{100 * r['capillary_front_worst_rel_error']:.1f} % for T <= 2.5")
    return "\n".join(lines + _check_lines(r))


def plot_dambreak(results: list[dict], path: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ko = np.array(KOSHIZUKA_OKA)
    ax.plot(ko[:, 0], ko[:, 1], "ks", label="Koshizuka & Oka (1996)")
    ax.fill_between(ko[:, 0], 0.9 * ko[:, 1], 1.1 * ko[:, 1], color="0.85", label="+-10 %")
    sd = np.array(second_digitisation())
    ax.plot(sd[:, 0], sd[:, 1], "k^", mfc="none", ms=5,
            label="same experiment, second digitisation")
    colours = {}  # a slab's line takes the colour of the 2D one at its resolution
    for r in results:
        slab = r.get("geometry", "2d").startswith("periodic slab")
        line, = ax.plot([p["T"] for p in r["series"]], [p["Z"] for p in r["series"]],
                        "--" if slab else "-", color=colours.get(r["resolution"]),
                        label=f"SPH{' slab' if slab else ''}, L/dx = {r['resolution']}")
        colours.setdefault(r["resolution"], line.get_color())
    ax.set_xlabel("T = t sqrt(2g/L)")
    ax.set_ylabel("Z = x_front / L")
    ax.set_xlim(0, 3.2)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _pyplot():
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        from .deps import MissingDependency, missing_module_message
        raise MissingDependency(missing_module_message("matplotlib")) from None
    return plt


def write_json(result, path: str) -> None:
    with open(path, "w") as fh:
        json.dump(result, fh, indent=2, default=float)


# -- the cases with exact solutions (particles/exact.py) -----------------------------------
EXACT_CASES = ("taylor-green", "poiseuille", "couette", "drop")
# the lines at the finest resolution: Taylor-Green's largest speed within 2 % of
# e^{bt} at t = 1 and its L2 velocity error below 5 %; the channels' steady L2 error below
# 1 %; the drop's semi-major axis within 1 % at t = 0.0076 s
EXACT_LINES = {"taylor-green": {"max_speed_decay": 0.02, "l2_velocity": 0.05},
               "poiseuille": {"l2_steady": 0.01}, "couette": {"l2_steady": 0.01},
               "drop": {"semi_major": 0.01}}
# the error each case's observed order is taken on
ORDER_OF = {"taylor-green": "l2_velocity", "poiseuille": "l2_steady", "couette": "l2_steady",
            "drop": "semi_major"}


def exact_scene(case: str, resolution: int, changes: dict | None = None) -> sph.SPHScene:
    """The scene of an exact case at ``resolution`` (cases.taylor_green, ...), with SPHScene
    fields ``changes`` (kernel, density_mode, integrator, precision, fixed_dt, t_end, ...)."""
    if case not in EXACT_CASES:
        raise ValueError(f"case must be one of {EXACT_CASES}, got {case!r}")
    changes = dict(changes or {})
    reynolds = changes.pop("reynolds", None)
    if case == "taylor-green":
        scene = cases.taylor_green(resolution, reynolds=reynolds)
    elif reynolds is not None:
        raise ValueError("reynolds applies to taylor-green only")
    else:
        scene = cases.SCENES[case](resolution)
    return scene.replace(**changes) if changes else scene


def _exact_state(system) -> dict:
    """host_state with the masses (constant in a run)."""
    return dict(system.host_state(), mass=system.particles.mass)


def _fluid(state: dict):
    f = state["type"] == sph.FLUID
    return state["pos"][f].astype(np.float64), state["vel"][f].astype(np.float64), f


def _measure(case: str, scene: sph.SPHScene, state: dict, t: float) -> dict:
    """The case's errors against its exact solution at time t."""
    pos, vel, f = _fluid(state)
    x, y = pos[:, 0], pos[:, 1]
    if case == "taylor-green":
        u, v = exact.taylor_green_velocity(x, y, t, scene.flow_speed, scene.laminar_nu,
                                           scene.fluid_size[0])
        decay = math.exp(exact.taylor_green_rate(scene.laminar_nu, scene.fluid_size[0]) * t)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        # the lattice's largest exact speed at t = 0 (the grid's points miss the field's
        # maximum by O(dx^2)): the decay is measured against it
        vmax = float(speed.max())
        ke = float(np.sum(state["mass"][f] * speed ** 2) * 0.5)
        return {"t": t, "max_speed": vmax, "max_speed_exact": scene.flow_speed * decay,
                "kinetic_energy": ke, "decay_exact": decay,
                "l2_velocity": exact.l2_relative(vel[:, :2], np.stack([u, v], axis=1))}
    if case in ("poiseuille", "couette"):
        width = scene.fluid_size[1]
        if case == "poiseuille":
            ue = exact.poiseuille_velocity(y, t, scene.acceleration[0], scene.laminar_nu, width)
        else:
            ue = exact.couette_velocity(y, t, scene.wall_speed, scene.laminar_nu, width)
        order = np.argsort(y)
        return {"t": t, "l2": exact.l2_relative(vel[:, 0], ue),
                "max_abs_error": float(np.max(np.abs(vel[:, 0] - ue))),
                "u_max": float(vel[:, 0].max()), "u_max_exact": float(ue.max()),
                "profile": {"y": y[order][::max(1, len(y) // 400)].tolist(),
                            "u": vel[order, 0][::max(1, len(y) // 400)].tolist()}}
    volume = (state["mass"][f] / state["rho"][f]).astype(np.float64)
    # a uniform ellipse has <x^2> = a^2 / 4, <y^2> = b^2 / 4 (area-weighted means)
    a = 2.0 * math.sqrt(float(np.sum(volume * x * x) / volume.sum()))
    b = 2.0 * math.sqrt(float(np.sum(volume * y * y) / volume.sum()))
    radius = 0.5 * scene.fluid_size[0]
    ae, be, _ = exact.elliptical_drop(t, scene.strain_rate, radius)
    return {"t": t, "a": a, "b": b, "a_exact": ae, "b_exact": be}


def validate_exact(case: str, resolution: int, backend: str = "auto", progress=None,
                   fixed_dt: float | None = None, changes: dict | None = None,
                   samples: int = 10, fast: bool = False,
                   stencil: int = 1, skin: float | None = None) -> dict:
    """Run an exact case at ``resolution`` and measure its errors at ``samples`` times up to
    its end (and at t = 0); ``passed`` is the case's line (EXACT_LINES) at this resolution."""
    changes = dict(changes or {})
    if fixed_dt is not None:
        changes["fixed_dt"] = fixed_dt
    scene = exact_scene(case, resolution, changes)
    system = sph.SPHSystem(scene, backend=backend, fast=fast, stencil=stencil, skin=skin)
    history = [_measure(case, scene, _exact_state(system), 0.0)]
    lattice_vmax = history[0].get("max_speed")

    def record(s):
        if s.time == 0.0:
            return  # the run's first call: t = 0, measured above
        row = _measure(case, scene, _exact_state(s), s.time)
        row["steps"] = s.steps
        history.append(row)
        if progress:
            progress(f"{case} {resolution}: t = {s.time:.4g} s  steps = {s.steps}  " +
                     "  ".join(f"{k} = {v:.4g}" for k, v in row.items()
                               if isinstance(v, float) and k != "t"))

    import time as _time
    t0 = _time.perf_counter()
    system.run(scene.t_end, record, every=scene.t_end / samples)
    wall = _time.perf_counter() - t0
    last = history[-1]
    errors = {}
    if case == "taylor-green":
        # the largest speed against e^{bt} times the lattice's own largest speed at t = 0
        errors["max_speed_decay"] = abs(last["max_speed"] / lattice_vmax - last["decay_exact"]) \
            / last["decay_exact"]
        errors["kinetic_energy_decay"] = abs(last["kinetic_energy"] / history[0]["kinetic_energy"]
                                             - last["decay_exact"] ** 2) / last["decay_exact"] ** 2
        errors["l2_velocity"] = last["l2_velocity"]
    elif case in ("poiseuille", "couette"):
        errors["l2_steady"] = last["l2"]
        errors["l2_transient_max"] = max(r["l2"] for r in history[1:])
    else:
        # the semi-axes relative to the lattice disc's own at t = 0 (its moments miss R by
        # O(dx^2)), times R
        radius = 0.5 * scene.fluid_size[0]
        for row in history:
            row["a"] *= radius / history[0]["a"] if row is not history[0] else 1.0
            row["b"] *= radius / history[0]["b"] if row is not history[0] else 1.0
        history[0]["a"] = history[0]["b"] = radius
        errors["semi_major"] = abs(last["b"] - last["b_exact"]) / last["b_exact"]
        errors["semi_minor"] = abs(last["a"] - last["a_exact"]) / last["a_exact"]
    checks = {f"{k}_below_{v:g}": errors[k] < v for k, v in EXACT_LINES[case].items()}
    return {"case": case, "backend": system.backend_note,
            "grid_mode": system.grid_mode, "stencil": system.stencil, "skin": system.skin,
            "resolution": resolution,
            "num_particles": system.n, "dx_m": scene.dx, "h_m": scene.h,
            "kernel": scene.kernel, "density_mode": scene.density_mode,
            "integrator": scene.integrator, "precision": scene.precision, "cfl": scene.cfl,
            "fixed_dt": scene.fixed_dt, "laminar_nu": scene.laminar_nu,
            "t_end": system.time, "steps": system.steps, "run_seconds": wall,
            "errors": errors, "history": history, "checks": checks,
            "passed": all(checks.values())}


def exact_summary(results: list[dict]) -> dict:
    """The errors per resolution and the observed orders between successive ones."""
    results = sorted(results, key=lambda r: r["resolution"])
    res = [r["resolution"] for r in results]
    out = {"resolutions": res, "errors": {}, "orders": {}}
    for key in results[0]["errors"]:
        errs = [r["errors"][key] for r in results]
        out["errors"][key] = errs
        out["orders"][key] = exact.observed_orders(res, errs)
    out["order_of"] = ORDER_OF[results[0]["case"]]
    return out


def exact_text(r: dict) -> str:
    lines = [f"{r['case']}, resolution {r['resolution']} ({r['num_particles']} particles, "
             f"{r['kernel']}, {r['density_mode']}, {r['integrator']}, {r['precision']}), "
             f"t = {r['t_end']:.4g} s in {r['steps']} steps"]
    for k, v in r["errors"].items():
        lines.append(f"  {k:22s} {v:.4g}")
    lines += _check_lines(r)
    return "\n".join(lines)


def exact_summary_text(summary: dict) -> str:
    lines = ["resolution  " + "  ".join(f"{k:>22s}" for k in summary["errors"])]
    for i, res in enumerate(summary["resolutions"]):
        lines.append(f"{res:10d}  " + "  ".join(f"{summary['errors'][k][i]:22.4g}"
                                                for k in summary["errors"]))
    if len(summary["resolutions"]) < 2:  # an order needs two resolutions
        lines.append("observed orders: none (one resolution; --resolution R1,R2,... for them)")
        return "\n".join(lines)
    for k, orders in summary["orders"].items():
        shown = ", ".join("n/a" if o is None else f"{o:.2f}" for o in orders)
        lines.append(f"observed order of {k}: {shown}")
    return "\n".join(lines)


def plot_exact(results: list[dict], path: str) -> None:
    """Left: the case's quantity against its exact solution at the finest resolution;
    right: the errors against the resolution (log-log)."""
    plt = _pyplot()
    results = sorted(results, key=lambda r: r["resolution"])
    fine = results[-1]
    case = fine["case"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    h = fine["history"]
    t = [row["t"] for row in h]
    if case == "taylor-green":
        left.plot(t, [row["max_speed"] / h[0]["max_speed"] for row in h], "o", label="SPH")
        left.plot(t, [row["decay_exact"] for row in h], "-", label="exact e^{bt}")
        left.set(xlabel="t (s)", ylabel="largest speed / its value at t = 0")
    elif case in ("poiseuille", "couette"):
        for row in h[1::max(1, len(h) // 4)] + [h[-1]]:
            p = row["profile"]
            left.plot(np.asarray(p["u"]) * 1e6, np.asarray(p["y"]) * 1e3, ".", ms=2)
            yy = np.linspace(0, 1e-3, 200)
            scene = exact_scene(case, fine["resolution"])
            ue = exact.poiseuille_velocity(yy, row["t"], scene.acceleration[0],
                                           scene.laminar_nu, 1e-3) if case == "poiseuille" \
                else exact.couette_velocity(yy, row["t"], scene.wall_speed, scene.laminar_nu,
                                            1e-3)
            left.plot(ue * 1e6, yy * 1e3, "k-", lw=0.8)
        left.set(xlabel="u (um/s)", ylabel="y (mm)", title="SPH (dots), exact (lines)")
    else:
        left.plot(t, [row["b"] for row in h], "o", label="SPH b")
        left.plot(t, [row["b_exact"] for row in h], "-", label="exact b")
        left.plot(t, [row["a"] for row in h], "s", label="SPH a")
        left.plot(t, [row["a_exact"] for row in h], "--", label="exact a")
        left.set(xlabel="t (s)", ylabel="semi-axis (m)")
    left.legend() if case != "poiseuille" and case != "couette" else None
    res = [r["resolution"] for r in results]
    for key in results[0]["errors"]:
        right.loglog(res, [max(r["errors"][key], 1e-12) for r in results], "o-", label=key)
    right.set(xlabel="resolution", ylabel="relative error", title=f"{case}: errors")
    right.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
