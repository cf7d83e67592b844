"""The NumPy SPH twins: kernel functions, neighbour sums against brute force, symmetry."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from helpers.sph_states import random_state

from particles.models import sph
from particles.params import SimParams

ROOT = Path(__file__).resolve().parents[1]


def test_simparams_fields_follow_the_header_order():
    text = (ROOT / "kernels" / "particles_kernel.cuh").read_text()
    block = text[text.index("#define SIMPARAMS_FIELDS"):]
    header = re.findall(r"FIELD\((\w+)\)", block)
    assert header == [name for name, _ in SimParams._fields_]
    struct = text[text.index("struct SimParams"):text.index("};")]
    declared = re.findall(r"^\s*\w+\s+(\w+);", struct, re.MULTILINE)
    assert declared == header


@pytest.mark.parametrize("kernel", ["lucy", "cubic", "wendland"])
@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_is_normalised_and_gradient_matches(kernel, dim):
    st = random_state(kernel, dim, n=10)
    ref, p = st["ref"], st["params"]
    h = p.sphH
    # integral of W over the support on a fine lattice
    step = h / 20.0
    k = np.arange(-int(2.2 * h / step), int(2.2 * h / step) + 1) * step
    grids = np.meshgrid(*([k] * dim), indexing="ij")
    r = np.sqrt(sum(g ** 2 for g in grids)).ravel()
    total = float(np.sum(ref.sph_w(r).astype(np.float64)) * step ** dim)
    assert total == pytest.approx(1.0, abs=2e-3)
    # F(r) r = dW/dr
    rr = np.linspace(0.05, 0.98, 40) * p.sphSupport
    e = 1e-4 * h
    dwdr = (ref.sph_w(rr + e).astype(np.float64) - ref.sph_w(rr - e)) / (2 * e)
    np.testing.assert_allclose(ref.sph_f(rr) * rr, dwdr, rtol=2e-3,
                               atol=1e-3 * np.abs(dwdr).max())
    assert ref.sph_w(np.array([p.sphSupport * 1.0001]))[0] == 0.0


def test_lucy_constant_is_the_thesis():
    h = 2 * (2.0 / 9.0)
    assert sph.kernel_constant("lucy", 3, h) == pytest.approx(105 / (16 * math.pi * h ** 3))
    # 262.365 ~ W(0) m (261.19 here, 0.45 % off): the thesis counted only the self term
    assert sph.kernel_constant("lucy", 3, h) * 10.977 == pytest.approx(262.365, rel=5e-3)


def _brute_pairs(st):
    spos = st["sorted_pos"][:, :3].astype(np.float64)
    d = spos[:, None, :] - spos[None, :, :]
    r = np.sqrt((d ** 2).sum(-1))
    return d, r


@pytest.mark.parametrize("kernel,dim", [("lucy", 3), ("wendland", 2), ("cubic", 3)])
def test_density_summation_against_brute_force(kernel, dim):
    st = random_state(kernel, dim, n=600, seed=3)
    ref, n = st["ref"], st["n"]
    dens, ksum = np.full(n, np.nan, np.float32), np.full(n, np.nan, np.float32)
    ref.sph_density(dens, ksum, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                    st["index"], st["cell_start"], st["cell_end"], n)
    _d, r = _brute_pairs(st)
    w = ref.sph_w(r.astype(np.float32)).astype(np.float64)
    expect = w @ st["sorted_mass"].astype(np.float64)
    vol = st["sorted_mass"].astype(np.float64) / st["sorted_rho"]
    out = np.empty(n)
    out[st["index"]] = expect
    np.testing.assert_allclose(dens, out, rtol=1e-5)
    out[st["index"]] = w @ vol
    np.testing.assert_allclose(ksum, out, rtol=1e-5)
    # the self term is included
    assert np.all(dens >= ref.sph_w(np.zeros(1))[0] * st["mass"] * (1 - 1e-6))


def test_pressure_forces_are_antisymmetric():
    """Without walls, gravity, viscosity or diffusion: sum_i m_i a_i = 0 (Newton's third law)."""
    st = random_state("wendland", 3, n=800, seed=5, wall_fraction=0.0, viscosity=0.0,
                      delta=0.0)
    ref, n = st["ref"], st["n"]
    ref.params.gravity.y = 0.0
    acc = np.full((n, 4), np.nan, np.float32)
    drho = np.full(n, np.nan, np.float32)
    ref.sph_forces(acc, drho, st["sorted_pos"], st["sorted_vel"], st["sorted_rho"],
                   st["sorted_press"], st["sorted_mass"], st["sorted_type"], st["index"],
                   st["cell_start"], st["cell_end"], n)
    momentum = (st["mass"][:, None].astype(np.float64) * acc[:, :3]).sum(axis=0)
    scale = (st["mass"][:, None] * np.abs(acc[:, :3])).sum()
    assert np.all(np.abs(momentum) < 1e-5 * scale)
    assert np.all(np.isfinite(drho))


def test_forces_against_brute_force():
    st = random_state("cubic", 2, n=500, seed=7)
    ref, n, p = st["ref"], st["n"], st["params"]
    acc = np.full((n, 4), np.nan, np.float32)
    drho = np.full(n, np.nan, np.float32)
    ref.sph_forces(acc, drho, st["sorted_pos"], st["sorted_vel"], st["sorted_rho"],
                   st["sorted_press"], st["sorted_mass"], st["sorted_type"], st["index"],
                   st["cell_start"], st["cell_end"], n)
    d, r = _brute_pairs(st)
    F = ref.sph_f(r.astype(np.float32)).astype(np.float64)
    F[np.arange(n), np.arange(n)] = 0.0
    F[r >= p.sphSupport] = 0.0
    rho = st["sorted_rho"].astype(np.float64)
    pr = st["sorted_press"].astype(np.float64)
    wall = st["sorted_type"] == 1
    m = st["sorted_mass"].astype(np.float64)
    m[wall] *= rho[wall] / p.restDensity  # walls: m = rho_w V_w
    # viscosity sees the walls' (mirrored) velocities as stored; continuity sees them at rest
    v = st["sorted_vel"][:, :3].astype(np.float64)
    vij = v[:, None, :] - v[None, :, :]
    vr = (vij * d).sum(-1)
    mu = p.sphH * vr / (r ** 2 + p.sphEta2)
    visc = np.where(vr < 0,
                    -p.viscAlpha * p.soundSpeed * mu / (0.5 * (rho[:, None] + rho[None, :])),
                    0.0)
    term = pr[:, None] / rho[:, None] ** 2 + pr[None, :] / rho[None, :] ** 2 + visc
    a = -(m[None, :, None] * term[:, :, None] * F[:, :, None] * d).sum(1)
    a[:, 1] += p.gravity.y
    a[wall] = 0.0
    out = np.empty((n, 3))
    out[st["index"]] = a
    np.testing.assert_allclose(acc[:, :3], out, rtol=1e-4, atol=1e-4 * np.abs(out).max())
    assert np.all(acc[st["ptype"] == 1] == 0.0)
    # continuity (walls at rest) plus delta-SPH diffusion between fluid pairs
    vc = v.copy()
    vc[wall] = 0.0
    vcij = vc[:, None, :] - vc[None, :, :]
    cont = (m[None, :] * (vcij * F[:, :, None] * d).sum(-1)).sum(1)
    g = np.array([0.0, p.gravity.y, 0.0])
    rho_h = p.restDensity * (-(d * g).sum(-1)) / p.soundSpeed ** 2
    r2 = r ** 2
    psi = 2 * (rho[None, :] - rho[:, None] - rho_h) * (-F) * r2 / (r2 + p.sphEta2)
    diff = p.deltaSPH * p.sphH * p.soundSpeed * psi * (m / rho)[None, :]
    diff[:, wall] = 0.0
    dr = cont + diff.sum(1)
    dr[wall] = 0.0
    outd = np.empty(n)
    outd[st["index"]] = dr
    np.testing.assert_allclose(drho, outd, rtol=1e-4, atol=1e-4 * np.abs(outd).max())
