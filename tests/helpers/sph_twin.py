"""SPH pair kernels on the GPU against their NumPy twin on a state from helpers.sph_states:
the outputs poisoned (NaN) first, the twin run on the same sorted arrays. Needs cupy; the
GPU tests import this only where a GPU is usable (cupy is imported on first use)."""
from __future__ import annotations

import numpy as np

SORTED_KEYS = ("index", "cell_start", "cell_end", "sorted_pos", "sorted_vel", "sorted_rho",
               "sorted_mass", "sorted_type", "sorted_press")


def _cp():
    import cupy
    return cupy


def nan(shape, dtype=np.float32):
    """A device array of NaN: an output the kernel must overwrite."""
    return _cp().full(shape, np.nan, dtype=dtype)


def upload(a):
    return _cp().asarray(np.ascontiguousarray(a))


def on_device(st, keys=SORTED_KEYS) -> dict:
    return {k: upload(st[k]) for k in keys}


def assert_density_close(gpu, ref, st, d, rtol=1e-5):
    """Densidad_updateD on poisoned outputs (the state's dtype) against its twin; the twin's
    densities and kernel sums are returned."""
    cp = _cp()
    n, real = st["n"], st["rho"].dtype
    dens, ksum = nan(n, real), nan(n, real)
    gpu.sph_density(dens, ksum, d["sorted_pos"], d["sorted_mass"], d["sorted_rho"], d["index"],
                    d["cell_start"], d["cell_end"], n)
    rd, rk = np.full(n, np.nan, real), np.full(n, np.nan, real)
    ref.sph_density(rd, rk, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"], st["index"],
                    st["cell_start"], st["cell_end"], n)
    np.testing.assert_allclose(cp.asnumpy(dens), rd, rtol=rtol)
    np.testing.assert_allclose(cp.asnumpy(ksum), rk, rtol=rtol)
    return rd, rk


def wall_pressure_on_both(gpu, ref, st, d):
    """wallPressureD and its twin, the walls' pressures and densities poisoned first on both
    sides (outputs); sorted_vel is the wall's own velocity in, its mirrored velocity out. The
    twin's pressures, densities and velocities (after the call) are returned."""
    wall = st["sorted_type"] == 1
    d["sorted_press"][_cp().asarray(wall)] = np.nan
    d["sorted_rho"][_cp().asarray(wall)] = np.nan
    gpu.sph_wall_pressure(d["sorted_press"], d["sorted_rho"], d["sorted_vel"], d["sorted_pos"],
                          d["sorted_type"], d["cell_start"], d["cell_end"], st["n"])
    p, r, v = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    p[wall] = np.nan
    r[wall] = np.nan
    ref.sph_wall_pressure(p, r, v, st["sorted_pos"], st["sorted_type"], st["cell_start"],
                          st["cell_end"], st["n"])
    return p, r, v


def assert_wall_pressure_close(d, p, r, v, vel_floor=0.0):
    """The device's sorted pressures, densities and velocities against the twin's ``p, r, v``;
    ``vel_floor``: the least scale of the velocities' absolute tolerance."""
    cp = _cp()
    np.testing.assert_allclose(cp.asnumpy(d["sorted_press"]), p, rtol=1e-4,
                               atol=1e-5 * np.abs(p).max())
    np.testing.assert_allclose(cp.asnumpy(d["sorted_rho"]), r, rtol=1e-5)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_vel"]), v, rtol=1e-4,
                               atol=1e-5 * max(np.abs(v).max(), vel_floor))


def forces_on_both(gpu, ref, st, d, walls=None):
    """collideSPHD on poisoned outputs (the state's dtype) and its twin on the same sorted
    state; both finite. ``walls``: the twin's ``(p, r, v)`` from wall_pressure_on_both, in
    place of the state's sorted pressures, densities and velocities."""
    cp = _cp()
    n, real = st["n"], st["rho"].dtype
    p, r, v = walls if walls is not None else (st["sorted_press"], st["sorted_rho"],
                                               st["sorted_vel"])
    acc, drho = nan((n, 4), real), nan(n, real)
    gpu.sph_forces(acc, drho, d["sorted_pos"], d["sorted_vel"], d["sorted_rho"],
                   d["sorted_press"], d["sorted_mass"], d["sorted_type"], d["index"],
                   d["cell_start"], d["cell_end"], n)
    ra, rd = np.full((n, 4), np.nan, real), np.full(n, np.nan, real)
    ref.sph_forces(ra, rd, st["sorted_pos"], v, r, p, st["sorted_mass"], st["sorted_type"],
                   st["index"], st["cell_start"], st["cell_end"], n)
    ga, gd = cp.asnumpy(acc), cp.asnumpy(drho)
    assert np.all(np.isfinite(ga)) and np.all(np.isfinite(gd))
    return ga, gd, ra, rd


def assert_forces_close(ga, gd, ra, rd, tol=1e-4):
    # tol relative, per particle, against the size of its acceleration (or 1e-2 of the largest)
    amag = np.linalg.norm(ra[:, :3], axis=1)
    err = np.linalg.norm(ga[:, :3] - ra[:, :3], axis=1)
    assert np.all(err <= tol * np.maximum(amag, 1e-2 * amag.max())), err.max()
    np.testing.assert_allclose(gd, rd, rtol=tol, atol=tol * np.abs(rd).max())
