"""The kernels built with periodic x and y, moving walls and particle shifting (Lind's and the
transport velocity's background-pressure form), compiled for
the host (emu_sph.cpp's stand-ins, g++) against their NumPy twins on random periodic states,
outputs poisoned: the device code's logic checked without a GPU."""
from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from helpers.emulation import NEEDS_GXX  # noqa: E402
from helpers.emulation import emu_sph as load_emu_sph  # noqa: E402
from helpers.sph_states import periodic_xy_state  # noqa: E402

from particles.backends.sph_clock import CLOCK_DT, StepRecord  # noqa: E402

pytestmark = NEEDS_GXX


@pytest.mark.parametrize("shift", ["PARTICLES_SPH_SHIFTING", "PARTICLES_SPH_TRANSPORT"])
@pytest.mark.parametrize("kernel,dim", [("wendland", 2), ("cubic", 3)])
def test_emulated_periodic_xy_moving_walls_and_shifting_equal_the_twin(kernel, dim, shift):
    emu_sph = load_emu_sph()
    st = periodic_xy_state(kernel, dim, n=700 if dim == 2 else 1200, seed=5 + dim,
                           moving_walls=True)
    flags = dict(st["flags"], **{shift: 1})
    emu = emu_sph.EmuBackend(flags)
    emu.set_parameters(st["params"])
    from particles.backends.reference import ReferenceBackend
    ref = ReferenceBackend(flags)
    ref.set_parameters(st["params"])
    n, args = st["n"], (st["sorted_pos"], st["sorted_type"], st["cell_start"], st["cell_end"])
    out = []
    for b in (emu, ref):
        p, r, v = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
        p[st["sorted_type"] == 1] = np.nan
        r[st["sorted_type"] == 1] = np.nan
        b.sph_wall_pressure(p, r, v, *args, n)
        acc, drho = np.full((n, 4), np.nan, np.float32), np.full(n, np.nan, np.float32)
        b.sph_forces(acc, drho, st["sorted_pos"], v, r, p, st["sorted_mass"], st["sorted_type"],
                     st["index"], st["cell_start"], st["cell_end"], n)
        grad = np.full((n, 4), np.nan, np.float32)
        if b is emu:
            emu._run("sphShiftGradD", n, grad, st["sorted_pos"], st["sorted_mass"],
                     st["sorted_rho"], st["sorted_type"], st["index"], st["cell_start"],
                     st["cell_end"], ctypes.c_uint(n))
        else:
            ref.sph_shift_grad(grad, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                               st["sorted_type"], st["index"], st["cell_start"],
                               st["cell_end"], n)
        clock = StepRecord(np).clock.copy()
        clock[CLOCK_DT] = 0.01
        # the transport form's p_b / 2: a largest move of a tenth of h
        coef = 0.05 if shift == "PARTICLES_SPH_SHIFTING" else float(np.float32(
            0.1 * st["params"].sphH / (0.01 ** 2 * np.abs(grad[:, :3]).max())))
        pos = st["pos"].copy()
        if b is emu:
            emu._run("sphShiftD", n, pos, st["vel"], grad, st["ptype"], clock,
                     ctypes.c_float(coef), ctypes.c_uint(n))
        else:
            ref.sph_shift(pos, st["vel"], grad, st["ptype"], clock, coef, n)
        out.append([p, r, v, acc, drho, grad, pos])
    assert np.abs(out[1][6] - st["pos"]).max() > 0  # the shift moved something
    if shift == "PARTICLES_SPH_TRANSPORT":  # the velocity gradient and the carried velocity
        res = []
        for b in (emu, ref):
            gv = np.full((3, n, 4), np.nan, np.float32)
            if b is emu:
                emu._run("sphVelGradD", n, gv[0], gv[1], gv[2], st["sorted_pos"],
                         st["sorted_vel"], st["sorted_mass"], st["sorted_rho"],
                         st["sorted_type"], st["index"], st["cell_start"], st["cell_end"],
                         ctypes.c_uint(n))
            else:
                ref.sph_vel_grad(gv, st["sorted_pos"], st["sorted_vel"], st["sorted_mass"],
                                 st["sorted_rho"], st["sorted_type"], st["index"],
                                 st["cell_start"], st["cell_end"], n)
            vel = st["vel"].copy()
            if b is emu:
                emu._run("sphShiftVelD", n, vel, gv[0], gv[1], gv[2], out[1][5], st["ptype"],
                         clock, ctypes.c_float(coef), ctypes.c_uint(n))
            else:
                ref.sph_shift_vel(vel, gv, out[1][5], st["ptype"], clock, coef, n)
            res.append([gv, vel])
        for name, a, b in zip(("grad v", "carried vel"), *res):
            assert np.all(np.isfinite(a)), name
            scale = max(float(np.abs(b).max()), 1e-30)
            assert float(np.abs(a - b).max()) <= 1e-5 * scale, name
        assert np.abs(res[1][1] - st["vel"]).max() > 0  # the velocities were carried
    names = ("wall press", "wall rho", "wall vel", "acc", "drho", "grad C", "shifted pos")
    for name, a, b in zip(names, *out):
        assert np.all(np.isfinite(a)), name
        scale = max(float(np.abs(b).max()), 1e-30)
        assert float(np.abs(a - b).max()) <= 1e-5 * scale, name
