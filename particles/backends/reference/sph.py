"""The SPH twins of the kernels in kernels/sph_physics.cuh, sph_kernels.cuh and sph_step.cuh."""
from __future__ import annotations

import math

import numpy as np

from ..ordered_bits import from_ordered_bits, to_ordered_bits
from ..sph_clock import (
    CHECKED,
    CLOCK_DT,
    CLOCK_EULER,
    CLOCK_SETTLE,
    CLOCK_STEP,
    CLOCK_TIME,
    NO_PARTICLE,
    Q_ACCELERATION,
    Q_DENSITY,
    Q_OUTSIDE,
    Q_POSITION,
    Q_VELOCITY,
    STATUS_COUNT,
    STATUS_FIRST,
    STATUS_PARTICLE,
    STATUS_PENDING,
    STATUS_QUANTITY,
    STATUS_STEP,
    VALUE_TIME,
)
from .grid import find_cell_ranges

_F = np.float32


class SPHReference:
    """SPH step functions on host arrays, in the kernels' precision (``self.real``)."""

    # -- SPH (twins of kernels/sph_kernels.cuh) --------------------------------
    # Same formulas and conventions as the kernels: inputs in sorted order,
    # per-particle outputs to the unsorted slot, the same 27 (2D: 9) cells with
    # the same hash wrap. Pair terms are float32; the sums over neighbours are
    # accumulated as the kernels do (``_sum``): float32 in their order, or with
    # PARTICLES_SPH_ACCUM64 in float64 (the tests allow 1e-5 relative on
    # densities and 1e-4 on accelerations between this and the GPU). With
    # PARTICLES_SPH_FLOAT64 all of it is float64 (``real``): state, pair terms,
    # sums, the parameters converted from their float32 values as the kernels do.
    def _sum(self, i: np.ndarray, terms: np.ndarray, n: int) -> np.ndarray:
        """sum_j of the pair terms into n slots, as the kernels accumulate: float64 with
        PARTICLES_SPH_ACCUM64 (precision 'mixed') or PARTICLES_SPH_FLOAT64, else float32
        added pair by pair in the pairs' order, which is the kernels' (cells z, y, x, then
        the particles of a cell; np.add.at is sequential and unbuffered; so is bincount)."""
        if self.flags["PARTICLES_SPH_ACCUM64"] or self.real is np.float64:
            return np.bincount(i, weights=np.asarray(terms, dtype=np.float64), minlength=n)
        out = np.zeros(n, dtype=_F)
        np.add.at(out, i, np.asarray(terms, dtype=_F))
        return out

    def _periods(self) -> list:
        """(axis, P) of each periodic axis (P in ``real``): the kernels' PARTICLES_SPH_PERIODIC
        with sphPeriodX/Y/Z > 0."""
        if not self.flags["PARTICLES_SPH_PERIODIC"]:
            return []
        real = self.real
        p = self.params
        out = []
        for axis, name in enumerate(("sphPeriodX", "sphPeriodY", "sphPeriodZ")):
            period = real(getattr(p, name))
            if period > 0:
                out.append((axis, period))
        return out

    def sph_rel_pos(self, d: np.ndarray) -> np.ndarray:
        """sphRelPos's twin on separations d = a - b (in place): on each periodic axis the
        component becomes the minimum image, d - P rint(d / P)."""
        for axis, period in self._periods():
            with np.errstate(over="ignore", invalid="ignore"):
                d[..., axis] = d[..., axis] - period * np.rint(d[..., axis] / period)
        return d

    def sph_wrap(self, pos: np.ndarray) -> None:
        """sphWrapX/Y/Z's twin on fluid positions (m, >= 3), in place: each periodic axis
        taken back into [worldOrigin, worldOrigin + P)."""
        real = self.real
        origin = self.params.worldOrigin.as_array()
        for axis, period in self._periods():
            o = real(origin[axis])
            with np.errstate(over="ignore", invalid="ignore"):
                pos[:, axis] = pos[:, axis] - period * np.floor((pos[:, axis] - o) / period)

    def sph_pairs(self, sorted_pos, cell_start, cell_end, num_particles: int,
                  include_self: bool = True, rows=None, cols=None):
        """(i, j, d, r2) of every pair closer than the support found through the
        neighbour cells (``neighbour_cells``, the kernels' forEachNeighbour: cells z, y, x,
        then the particles of a cell); i, j sorted indices, d = pos_i - pos_j (``real``; in
        a periodic slab its z is the minimum image). ``rows`` / ``cols`` (boolean masks over
        the sorted particles): only the pairs whose i / j they hold, in the same order.
        With PARTICLES_SPH_NEIGHBOUR_LIST (cell_start, cell_end) are a neighbour list and its
        offsets (sph_list_fill): each i's pairs in its list's order, which is the cell
        walk's (forEachNeighbour<NeighbourList>)."""
        real = self.real
        p = self.params
        n = num_particles
        pos = sorted_pos[:n, :3].astype(real)
        if self.flags["PARTICLES_SPH_NEIGHBOUR_LIST"]:
            i, j = self._listed_pairs(cell_start, cell_end, n)
            keep = np.ones(len(i), dtype=bool)
            if rows is not None:
                keep &= rows[:n][i]
            if cols is not None:
                keep &= cols[:n][j]
            i, j = i[keep], j[keep]
        else:
            me = np.arange(n, dtype=np.int64) if rows is None else np.nonzero(rows[:n])[0]
            i, j = self._cell_pairs(pos, me, cell_start, cell_end,
                                    self.flags["PARTICLES_SPH_STENCIL"], cols)
        if len(i) == 0:
            e = np.zeros(0, dtype=np.int64)
            return e, e, np.zeros((0, 3), real), np.zeros(0, real)
        d, r2 = self._separations(pos, i, j)
        keep = np.sqrt(r2) < real(p.sphSupport)
        if not include_self:
            keep &= i != j
        return i[keep], j[keep], d[keep], r2[keep]

    def _separations(self, pos, i, j):
        """d = pos_i - pos_j (the minimum image on periodic axes) and |d|^2 rounded as the
        kernels' dot: (x x + y y) + z z."""
        with np.errstate(over="ignore", invalid="ignore"):  # positions outside the world
            # np.take: the same rows as pos[i], three times faster on many pairs
            d = self.sph_rel_pos(np.take(pos, i, axis=0) - np.take(pos, j, axis=0))
            r2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
        return d, r2

    def _cell_pairs(self, pos, me, cell_start, cell_end, reach: int, cols=None):
        """(i, j) for the particles ``me`` and every slot of their neighbour cells, in the
        kernels' walking order (per i: cells z, y, x, then a cell's slots); ``cols``: only
        the j it holds, in the same order."""
        n = len(pos)
        gp = self.calc_grid_pos(pos[me])
        if cols is not None:
            # the wanted j's own cell lists: the sorted particles are in hash order, so a
            # cell's wanted j are one run of ``wanted``, in the cell's order
            wanted = np.nonzero(cols[:n])[0]
            cell_start, cell_end = np.empty_like(cell_start), np.empty_like(cell_end)
            find_cell_ranges(cell_start, cell_end,
                             self.calc_grid_hash(self.calc_grid_pos(pos[wanted])))
        ii, jj = [], []
        for s, c in self.neighbour_cells(gp, cell_start, cell_end,
                                         reach if self.params.sphDim == 3 else 0, reach):
            total = int(c.sum())
            if total == 0:
                continue
            first = np.cumsum(c) - c
            i = np.repeat(me, c)
            j = np.repeat(s, c) + (np.arange(total, dtype=np.int64) - np.repeat(first, c))
            ii.append(i)
            jj.append(j if cols is None else wanted[j])
        if not ii:
            e = np.zeros(0, dtype=np.int64)
            return e, e
        return np.concatenate(ii), np.concatenate(jj)

    def _listed_pairs(self, neighbour_list, offsets, n: int):
        """(i, j) of a neighbour list: each i's slots list[offsets[i]:offsets[i + 1]]."""
        off = offsets[:n + 1].astype(np.int64)
        i = np.repeat(np.arange(n, dtype=np.int64), np.diff(off))
        j = neighbour_list[off[0]:off[n]].astype(np.int64)
        return i, j

    # -- the neighbour list with a skin (twins of kernels/neighbour_list.cuh) --------------
    def _list_candidates(self, sorted_pos, cell_start, cell_end, radius, n: int):
        """(i, j) of every candidate closer than ``radius`` through the 27 cells (9 in 2D),
        grouped by i (a stable sort: each i's in the cell walk's order)."""
        real = self.real
        pos = sorted_pos[:n, :3].astype(real)
        i, j = self._cell_pairs(pos, np.arange(n, dtype=np.int64), cell_start, cell_end, 1)
        if len(i):
            _d, r2 = self._separations(pos, i, j)
            keep = np.sqrt(r2) < real(radius)
            i, j = i[keep], j[keep]
        order = np.argsort(i, kind="stable")
        return i[order], j[order]

    def sph_list_count(self, list_count, sorted_pos, cell_start, cell_end, radius: float,
                       num_particles: int) -> None:
        """sphListCountD: each particle's candidates within ``radius``, itself included."""
        n = num_particles
        i, _j = self._list_candidates(sorted_pos, cell_start, cell_end, radius, n)
        list_count[:n] = np.bincount(i, minlength=n)[:n]

    def sph_list_offsets(self, offsets, list_count, tiles, num_particles: int) -> None:
        """scanCellsD, scanCellTotalsD and sphListOffsetsD over n + 1 counts (the last 0):
        the exclusive scan, offsets[n] the total (``tiles``: the scan's scratch)."""
        n = num_particles
        count = list_count[:n + 1].astype(np.int64)
        offsets[:n + 1] = (np.cumsum(count) - count).astype(np.uint32)

    def sph_list_fill(self, neighbour_list, offsets, sorted_pos, cell_start, cell_end,
                      radius: float, num_particles: int) -> None:
        """sphListFillD: each particle's candidates from offsets[i] on, in the cell walk's
        order."""
        n = num_particles
        _i, j = self._list_candidates(sorted_pos, cell_start, cell_end, radius, n)
        first = int(offsets[0])
        neighbour_list[first:first + len(j)] = j.astype(np.uint32)

    def sph_list_displacement(self, max_bits, pos, pos_built, vel, ptype, half_dt: float,
                              num_particles: int) -> None:
        """sphListDisplacementD: max over the fluid of |x - x_built| + half_dt |v| (the
        minimum image on periodic axes) into max_bits[0] as ordered bits (zero beforehand)."""
        real = self.real
        n = num_particles
        fluid = ptype[:n] == 0
        if not fluid.any():
            return
        p, b, v = (a[:n][fluid, :3].astype(real) for a in (pos, pos_built, vel))
        with np.errstate(over="ignore", invalid="ignore"):
            d = self.sph_rel_pos(p - b)
            moved = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]) + \
                real(half_dt) * np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
        found = np.nan if np.isnan(moved).any() else np.max(moved)
        max_bits[:1] = np.maximum(max_bits[:1], to_ordered_bits([found], real))

    def _sph_kernel(self) -> int:
        """The kernel function: the model flag's, or (-1) the params' as the kernels do."""
        k = self.flags["PARTICLES_SPH_KERNEL"]
        return int(self.params.sphKernel) if k < 0 else k

    def _sph_eos(self) -> int:
        e = self.flags["PARTICLES_SPH_EOS"]
        return int(self.params.sphEos) if e < 0 else e

    def _kernel_terms(self, r: np.ndarray):
        """(real, h, the kernel constant, q = r / h, the kernel's number) for sphW and sphF."""
        real = self.real
        h, a = real(self.params.sphH), real(self.params.sphKernelConst)
        return real, h, a, np.asarray(r, dtype=real) / h, self._sph_kernel()

    def sph_w(self, r: np.ndarray) -> np.ndarray:
        """W(r) of the scene's kernel (``real``), twin of sphW."""
        real, h, a, q, kernel = self._kernel_terms(r)
        if kernel == 0:  # Lucy
            u = real(1.0) - q
            w = a * (real(1.0) + real(3.0) * q) * (u * u * u)
            return np.where(~(q < 1), real(0.0), w).astype(real)
        if kernel == 1:  # cubic spline
            inner = a * (real(1.0) - real(1.5) * q * q + real(0.75) * q * q * q)
            u = real(2.0) - q
            outer = a * real(0.25) * (u * u * u)
            return np.where(~(q < 2), real(0.0), np.where(q < 1, inner, outer)).astype(real)
        u = real(1.0) - real(0.5) * q  # Wendland C2
        w = a * (u * u) * (u * u) * (real(2.0) * q + real(1.0))
        return np.where(~(q < 2), real(0.0), w).astype(real)

    def sph_f(self, r: np.ndarray) -> np.ndarray:
        """F(r) = W'(r) / r (``real``), twin of sphF: grad_i W_ij = F (r_i - r_j)."""
        real, h, a, q, kernel = self._kernel_terms(r)
        h2 = h * h
        if kernel == 0:
            u = real(1.0) - q
            return np.where(~(q < 1), real(0.0), real(-12.0) * a * (u * u) / h2).astype(real)
        if kernel == 1:
            inner = a * (real(-3.0) + real(2.25) * q) / h2
            u = real(2.0) - q
            with np.errstate(divide="ignore", invalid="ignore"):
                outer = real(-0.75) * a * (u * u) / (h2 * q)
            return np.where(~(q < 2), real(0.0), np.where(q < 1, inner, outer)).astype(real)
        u = real(1.0) - real(0.5) * q
        return np.where(~(q < 2), real(0.0), real(-5.0) * a * (u * u * u) / h2).astype(real)

    def sph_pressure(self, rho: np.ndarray) -> np.ndarray:
        """EOS: thesis (2.8) P = Cs^2 (rho - rho_0), or Tait."""
        real = self.real
        p = self.params
        rho = np.asarray(rho, dtype=real)
        if self._sph_eos() == 1:
            return (real(p.taitB) * (np.power(rho / real(p.restDensity), real(p.taitGamma))
                                     - real(1.0))).astype(real)
        c = real(p.soundSpeed)
        return (c * c * (rho - real(p.restDensity))).astype(real)

    def sph_density_of(self, press: np.ndarray) -> np.ndarray:
        real = self.real
        p = self.params
        press = np.asarray(press, dtype=real)
        if self._sph_eos() == 1:
            return (real(p.restDensity) * np.power(press / real(p.taitB) + real(1.0),
                                                  real(1.0) / real(p.taitGamma))).astype(real)
        c = real(p.soundSpeed)
        return (real(p.restDensity) + press / (c * c)).astype(real)

    def sph_reorder(self, sorted_rho, sorted_mass, sorted_type, sorted_press,
                    grid_particle_index, rho, mass, ptype, num_particles: int) -> None:
        """reorderSPHD: rho, mass and type gathered into sorted order, and the pressure of
        the gathered density (eosD's values)."""
        idx = grid_particle_index[:num_particles]
        sorted_rho[:num_particles] = rho[idx]
        sorted_mass[:num_particles] = mass[idx]
        sorted_type[:num_particles] = ptype[idx]
        sorted_press[:num_particles] = self.sph_pressure(sorted_rho[:num_particles])

    def sph_density(self, densidad, kernel_sum, sorted_pos, sorted_mass, sorted_rho,
                    grid_particle_index, cell_start, cell_end, num_particles: int) -> None:
        """Densidad_updateD: sum_j m_j W_ij (self included) and sum_j (m_j/rho_j) W_ij."""
        real = self.real
        n = num_particles
        i, j, _d, r2 = self.sph_pairs(sorted_pos, cell_start, cell_end, n)
        w = self.sph_w(np.sqrt(r2))
        mass = sorted_mass[:n].astype(real)
        dens = self._sum(i, w * mass[j], n)
        vol = (mass / sorted_rho[:n].astype(real)).astype(real)
        ksum = self._sum(i, w * vol[j], n)
        out = grid_particle_index[:n]
        densidad[out] = dens.astype(real)
        kernel_sum[out] = ksum.astype(real)

    def sph_max_acceleration(self, max_bits, acc, num_particles: int) -> None:
        """sphMaxAccelerationD's twin: max |a|^2 and max acc.w over the particles (each
        product and sum rounded on its own in the state's dtype; a NaN anywhere gives NaN)
        into max_bits as ordered bit patterns (max_bits zero beforehand, as the kernel's)."""
        a = acc[:num_particles]
        a2 = a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + a[:, 2] * a[:, 2]
        found = to_ordered_bits([np.max(a2), np.max(a[:, 3])], self.real)
        max_bits[:2] = np.maximum(max_bits[:2], found)

    def sph_eos(self, press, rho, num_particles: int) -> None:
        press[:num_particles] = self.sph_pressure(rho[:num_particles])

    def sph_wall_pressure(self, sorted_press, sorted_rho, sorted_vel, sorted_pos, sorted_type,
                          cell_start, cell_end, num_particles: int) -> None:
        """wallPressureD (Adami et al. 2012), in place on the sorted arrays: wall pressure,
        density and (no-slip) the mirrored velocity for the viscous term."""
        real = self.real
        if not self.flags["PARTICLES_SPH_WALLS"]:
            return  # the kernel is empty in a build without walls
        n = num_particles
        ptype = sorted_type[:n]
        # wall rows, fluid neighbours
        i, j, d, r2 = self.sph_pairs(sorted_pos, cell_start, cell_end, n, rows=ptype == 1,
                                     cols=ptype == 0)
        w = self.sph_w(np.sqrt(r2))
        g = self.params.gravity.as_array().astype(real)
        gd = d[:, 0] * g[0] + d[:, 1] * g[1] + d[:, 2] * g[2]
        sum_w = self._sum(i, w, n)
        sum_p = self._sum(i, sorted_press[j] * w, n)
        sum_g = self._sum(i, sorted_rho[j] * gd * w, n)
        walls = ptype == 1
        with np.errstate(divide="ignore", invalid="ignore"):
            pw = np.where(sum_w > 0, np.maximum((sum_p + sum_g) / sum_w, 0.0), 0.0).astype(real)
        sorted_press[:n][walls] = pw[walls]
        sorted_rho[:n][walls] = self.sph_density_of(pw[walls])
        vw = np.zeros((n, 4), dtype=np.float64)
        if self.params.sphWallNoSlip:
            for k in range(3):
                sv = self._sum(i, sorted_vel[j, k] * w, n)
                with np.errstate(divide="ignore", invalid="ignore"):
                    vw[:, k] = np.where(sum_w > 0, sv / -sum_w, 0.0)
            vw = vw.astype(real)
            if self.flags["PARTICLES_SPH_MOVING_WALLS"]:
                # a wall's own velocity (the sorted copy's) mirrors: 2 v_w - v~ (Adami)
                own = sorted_vel[:n, :3].astype(real)
                seen = sum_w > 0
                vw[seen, :3] = own[seen] * real(2.0) + vw[seen, :3]
        sorted_vel[:n][walls] = vw[walls].astype(real)

    def sph_forces(self, acc, drho, sorted_pos, sorted_vel, sorted_rho, sorted_press, sorted_mass,
                   sorted_type, grid_particle_index, cell_start, cell_end,
                   num_particles: int) -> None:
        """collideSPHD: acceleration (+ gravity; w = the viscous time-step term) and drho/dt."""
        real = self.real
        p = self.params
        n = num_particles
        ptype = sorted_type[:n]
        i, j, d, r2 = self.sph_pairs(sorted_pos, cell_start, cell_end, n, include_self=False,
                                     rows=ptype == 0)
        r = np.sqrt(r2)
        F = self.sph_f(r)
        grad = d * F[:, None]
        walls = bool(self.flags["PARTICLES_SPH_WALLS"])
        visc_vel = sorted_vel[:n, :3].astype(real)
        vel = visc_vel.copy()
        if walls:
            vel[ptype == 1] = 0.0  # continuity: walls at rest; viscosity: their mirrored velocity
        vij = vel[i] - vel[j]
        wij = visc_vel[i] - visc_vel[j]
        vr = wij[:, 0] * d[:, 0] + wij[:, 1] * d[:, 1] + wij[:, 2] * d[:, 2]
        h = real(p.sphH)
        mu = h * vr / (r2 + real(p.sphEta2))
        rho = sorted_rho[:n].astype(real)
        press = sorted_press[:n].astype(real)
        mass = sorted_mass[:n].astype(real)
        # a wall particle's mass is rho_w V_w (its volume V_w = m / rho_0 is fixed)
        if walls:
            mass = np.where(ptype == 1, mass * (rho / real(p.restDensity)), mass).astype(real)
        term = press[i] / (rho[i] * rho[i]) + press[j] / (rho[j] * rho[j])
        if self.flags["PARTICLES_SPH_VISCOSITY"]:
            visc = np.where(vr < 0, -real(p.viscAlpha) * real(p.soundSpeed) * mu /
                            (real(0.5) * (rho[i] + rho[j])), real(0.0)).astype(real)
            term = term + visc
        pair_acc = grad * (-mass[j] * term)[:, None]
        if self.flags["PARTICLES_SPH_LAMINAR"]:
            # laminar viscosity (Lo & Shao): m_j 4 nu_0 (r_ij . grad W) / ((rho_i + rho_j)
            # (r^2 + eta^2)) v_ij, v_j the wall's mirrored viscous velocity
            lam = real(4.0) * real(p.sphLaminarNu) * (F * r2) / ((rho[i] + rho[j]) *
                                                              (r2 + real(p.sphEta2)))
            lam_acc = (wij * (mass[j] * lam)[:, None]).astype(real)
            # the kernel adds the pressure term, then the laminar term, pair by pair
            acc_i = np.repeat(i, 2)
            pair_acc = np.stack([pair_acc.astype(real), lam_acc], axis=1).reshape(-1, 3)
        else:
            acc_i = i
        pair_drho = mass[j] * (vij[:, 0] * grad[:, 0] + vij[:, 1] * grad[:, 1] +
                               vij[:, 2] * grad[:, 2])
        if self.flags["PARTICLES_SPH_DELTA"] and p.deltaSPH > 0:
            c0 = real(p.soundSpeed)
            g = p.gravity.as_array().astype(real)
            dji = -d  # sphRelPos(posB, posA): the minimum image is odd, so exactly -d
            rho_h = real(p.restDensity) * (g[0] * dji[:, 0] + g[1] * dji[:, 1] + g[2] * dji[:, 2]) \
                / (c0 * c0)
            psi = real(2.0) * (rho[j] - rho[i] - rho_h) * (-F) * r2 / (r2 + real(p.sphEta2))
            diff = real(p.deltaSPH) * h * c0 * psi * (mass[j] / rho[j])
            diff = np.where(ptype[j] == 0, diff, real(0.0)) if walls else diff
            # the kernel adds the continuity term, then the diffusion term, pair by pair
            pair_i = np.repeat(i, 2)
            pair_drho = np.stack([pair_drho, diff.astype(real)], axis=1).ravel()
        else:
            pair_i = i
        acc_dtype = np.float64 if self.flags["PARTICLES_SPH_ACCUM64"] else real
        out = np.zeros((n, 4), dtype=acc_dtype)
        for k in range(3):
            out[:, k] = self._sum(acc_i, pair_acc[:, k], n)
        out = out.astype(real)  # the kernel rounds the sum to float, then adds gravity
        g = p.gravity.as_array().astype(real)
        fluid = ptype == 0
        out[fluid, :3] += g
        vmax = np.zeros(n, dtype=real)
        with np.errstate(invalid="ignore"):
            np.maximum.at(vmax, i, np.abs(mu).astype(real))
        out[:, 3] = vmax
        dr = self._sum(pair_i, pair_drho, n)
        out[~fluid] = 0.0
        dr[~fluid] = 0.0
        slot = grid_particle_index[:n]
        acc[slot] = out.astype(real)
        drho[slot] = dr.astype(real)

    def sph_predictor(self, pos_h, vel_h, rho_h, pos, vel, rho, acc, drho, ptype, clock,
                      num_particles: int) -> None:
        """sphPredictorD: the half state from state n, half the clock's dt ahead."""
        real = self.real
        n = num_particles
        hdt = real(0.5 * float(clock[CLOCK_DT]))
        if hdt == 0:  # a failed step (sphTimeStepD): the half state is state n as it is
            pos_h[:n], vel_h[:n], rho_h[:n] = pos[:n], vel[:n], rho[:n]
            return
        fluid = ptype[:n] == 0
        pos_h[:n] = pos[:n]
        vel_h[:n] = vel[:n]
        rho_h[:n] = rho[:n]
        moved = pos[:n, :3][fluid] + hdt * vel[:n, :3][fluid]
        self.sph_wrap(moved)
        pos_h[:n, :3][fluid] = moved
        vel_h[:n, :3][fluid] = vel[:n, :3][fluid] + hdt * acc[:n, :3][fluid]
        rho_h[:n][fluid] = rho[:n][fluid] + hdt * drho[:n][fluid]

    def sph_corrector(self, pos, vel, rho, rho_h, acc_h, drho_h, ptype, clock,
                      num_particles: int) -> None:
        """sphCorrectorD: state n+1 from state n and the half state's derivatives."""
        real = self.real
        n = num_particles
        dt = real(clock[CLOCK_DT])
        if dt == 0:  # a failed step (sphTimeStepD): the state stays as it is
            return
        f = ptype[:n] == 0
        v = vel[:n, :3][f]
        vn = v + dt * acc_h[:n, :3][f]
        moved = pos[:n, :3][f] + (real(0.5) * dt) * (v + vn)
        self.sph_wrap(moved)
        pos[:n, :3][f] = moved
        vel[:n, :3][f] = vn
        eps = -drho_h[:n][f] / rho_h[:n][f] * dt
        rho[:n][f] = rho[:n][f] * (real(2.0) - eps) / (real(2.0) + eps)

    def sph_verlet(self, pos, vel, rho, vel_m1, rho_m1, acc, drho, ptype, clock,
                   num_particles: int) -> None:
        """sphVerletD: r += dt v + dt^2/2 a; v = v^{n-1} + 2 dt a, rho = rho^{n-1} + 2 dt drho
        (or, on the clock's corrective step, v + dt a and rho + dt drho); vel_m1, rho_m1 <- v^n,
        rho^n. In place."""
        real = self.real
        n = num_particles
        dt = real(clock[CLOCK_DT])
        if dt == 0:  # a failed step (sphTimeStepD): the state stays as it is
            return
        euler = bool(clock[CLOCK_EULER])
        half_dt2 = real(0.5) * dt * dt
        two_dt = real(2.0) * dt
        f = ptype[:n] == 0
        p, v, vm, a = pos[:n, :3][f], vel[:n, :3][f], vel_m1[:n, :3][f], acc[:n, :3][f]
        r, rm, dr = rho[:n][f], rho_m1[:n][f], drho[:n][f]
        moved = p + dt * v + half_dt2 * a
        self.sph_wrap(moved)
        pos[:n, :3][f] = moved
        if euler:
            vn, rn = v + dt * a, r + dt * dr
        else:
            vn, rn = vm + two_dt * a, rm + two_dt * dr
        vel_m1[:n][f] = vel[:n][f]
        rho_m1[:n][f] = r
        vel[:n, :3][f] = vn
        rho[:n][f] = rn

    def sph_shift_grad(self, grad_c, sorted_pos, sorted_mass, sorted_rho, sorted_type,
                       grid_particle_index, cell_start, cell_end, num_particles: int) -> None:
        """sphShiftGradD: grad C_i = sum_j (m_j / rho_j) F(r_ij) r_ij over the neighbours
        (the particle itself left out, walls included), to the unsorted slot; walls 0. With
        PARTICLES_SPH_TRANSPORT the weight is (V_i^2 + V_j^2) / m_i instead of V_j."""
        real = self.real
        n = num_particles
        ptype = sorted_type[:n]
        i, j, d, r2 = self.sph_pairs(sorted_pos, cell_start, cell_end, n, include_self=False,
                                     rows=ptype == 0)
        mass = sorted_mass[:n].astype(real)
        vol = (mass / sorted_rho[:n].astype(real)).astype(real)
        if self.flags["PARTICLES_SPH_TRANSPORT"]:
            weight = ((vol[i] * vol[i] + vol[j] * vol[j]) / mass[i]).astype(real)
        else:
            weight = vol[j]
        w = (self.sph_f(np.sqrt(r2)) * weight).astype(real)
        out = np.zeros((n, 4), dtype=real)
        for k in range(3):
            out[:, k] = self._sum(i, (d[:, k] * w).astype(real), n)
        out[ptype != 0] = 0.0
        grad_c[grid_particle_index[:n]] = out

    def sph_shift(self, pos, vel, grad_c, ptype, clock, coef_h: float,
                  num_particles: int) -> None:
        """sphShiftD: fluid positions moved by -(A h |v| dt) grad C (coef_h = A h), or with
        PARTICLES_SPH_TRANSPORT by -(p_b / 2) dt^2 grad C (coef_h = p_b / 2), the periodic
        axes wrapped; nothing with dt = 0."""
        real = self.real
        n = num_particles
        dt = real(clock[CLOCK_DT])
        if dt == 0:
            return
        f = ptype[:n] == 0
        if self.flags["PARTICLES_SPH_TRANSPORT"]:
            step = np.full(int(f.sum()), -(real(coef_h) * dt * dt), dtype=real)
        else:
            v = vel[:n, :3][f].astype(real)
            speed = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
            step = -(real(coef_h) * speed * dt)
        moved = (pos[:n, :3][f] + step[:, None] * grad_c[:n, :3][f]).astype(real)
        self.sph_wrap(moved)
        pos[:n, :3][f] = moved

    def sph_vel_grad(self, grad_v, sorted_pos, sorted_vel, sorted_mass, sorted_rho,
                     sorted_type, grid_particle_index, cell_start, cell_end,
                     num_particles: int) -> None:
        """sphVelGradD: G_i = sum_j V_j (v_j - v_i) (x) F(r_ij) r_ij over the fluid neighbours
        (the particle itself and walls left out); grad_v[k] (3 arrays (n, 4)) the gradient
        of v_k, to the unsorted slot; walls 0."""
        real = self.real
        n = num_particles
        ptype = sorted_type[:n]
        fluid = ptype == 0
        i, j, d, r2 = self.sph_pairs(sorted_pos, cell_start, cell_end, n, include_self=False,
                                     rows=fluid, cols=fluid)
        vol = (sorted_mass[:n].astype(real) / sorted_rho[:n].astype(real)).astype(real)
        gw = (d * (self.sph_f(np.sqrt(r2)) * vol[j])[:, None]).astype(real)
        vel = sorted_vel[:n, :3].astype(real)
        dv = (vel[j] - vel[i]).astype(real)
        slot = grid_particle_index[:n]
        for k in range(3):
            out = np.zeros((n, 4), dtype=real)
            for m in range(3):
                out[:, m] = self._sum(i, (gw[:, m] * dv[:, k]).astype(real), n)
            out[~fluid] = 0.0
            grad_v[k][slot] = out

    def sph_shift_vel(self, vel, grad_v, grad_c, ptype, clock, coef_h: float,
                      num_particles: int) -> None:
        """sphShiftVelD: fluid velocities v + G dr, dr = -(coef_h dt^2) grad C (sphShiftD's
        move with PARTICLES_SPH_TRANSPORT); nothing with dt = 0."""
        real = self.real
        n = num_particles
        dt = real(clock[CLOCK_DT])
        if dt == 0:
            return
        f = ptype[:n] == 0
        s = -(real(coef_h) * dt * dt)
        dr = (s * grad_c[:n, :3][f].astype(real)).astype(real)
        v = vel[:n][f].astype(real)
        for k in range(3):
            g = grad_v[k][:n][f].astype(real)
            dot = g[:, 0] * dr[:, 0] + g[:, 1] * dr[:, 1] + g[:, 2] * dr[:, 2]
            v[:, k] = v[:, k] + dot
        vel[:n][f] = v

    # -- the step's clock and checks (kernels/sph_step.cuh) --------------------------------
    def sph_time_step(self, clock, max_bits, status, status_value, h: float, c0: float,
                      cfl: float, viscous_dt: float, fixed_dt: float, settle_time: float,
                      settle_tau: float, corrective_every: int) -> None:
        """sphTimeStepD: the step's dt (fixed_dt > 0, else CFL * min(sqrt(h / max|a|),
        h / (c0 + max visc)), at most viscous_dt), in double as the host would (the maxima
        zeroed once read, for the next step); non-finite
        maxima give dt = 0 (the integrators then leave the state as it is) and mark the
        step as failed, for sphCheckRecordD to say on what. Then the settling
        factor exp(-dt / settle_tau) while the time is below settle_time, Verlet's
        corrective flag every corrective_every steps, and the clock moved on."""
        done = float(clock[CLOCK_STEP])
        time = float(clock[CLOCK_TIME])
        if fixed_dt > 0:
            dt = float(fixed_dt)
        else:
            a2, w = (float(v) for v in from_ordered_bits(max_bits[:2], self.real))
            max_bits[:2] = 0  # zero again for the next step's sphMaxAccelerationD
            if math.isfinite(a2) and math.isfinite(w):
                dt_f = math.sqrt(h / math.sqrt(a2)) if a2 > 0 else math.inf
                dt_cv = h / (c0 + w)
                dt = min(cfl * min(dt_f, dt_cv), viscous_dt)
            else:  # the step leaves the state as it is; sphCheckRecordD says why
                dt = 0.0
                if status[STATUS_STEP] == 0:
                    status[STATUS_PENDING] = 1
                    status_value[:3] = (a2, w, 0.0)
        clock[CLOCK_DT] = dt
        clock[CLOCK_SETTLE] = math.exp(-dt / settle_tau) if time < settle_time else 1.0
        clock[CLOCK_EULER] = 1.0 if int(done) % int(corrective_every) == 0 else 0.0
        clock[CLOCK_TIME] = time + dt
        clock[CLOCK_STEP] = done + 1

    def sph_settle(self, vel, clock, num_particles: int) -> None:
        """sphSettleD: v *= the clock's settling factor (all particles; walls are at rest)."""
        factor = float(clock[CLOCK_SETTLE])
        if factor != 1.0:
            vel[:num_particles, :3] *= self.real(factor)

    def sph_summation(self, rho, densidad, ptype, num_particles: int) -> None:
        """sphSummationD: rho = sum_j m_j W_ij for the fluid; walls keep theirs."""
        n = num_particles
        fluid = ptype[:n] == 0
        rho[:n][fluid] = densidad[:n][fluid]

    def sph_check(self, status, clock, pos, vel, rho, ptype, rho_lo: float, rho_hi: float,
                  speed_max2: float, lo, hi, axes: int, num_particles: int) -> None:
        """sphCheckD: per checked quantity, the smallest index of a particle out of range and
        how many are (fluid density outside [rho_lo, rho_hi], a position or velocity not
        finite, a fluid speed^2 above speed_max2, a fluid particle outside [lo, hi) on the
        first ``axes`` axes); nothing once a failure is recorded."""
        if status[STATUS_STEP] != 0:
            return
        n = num_particles
        real = self.real
        fluid = ptype[:n] == 0
        r = rho[:n]
        p = pos[:n, :3]
        lo = np.asarray(lo, dtype=real)[:axes]
        hi = np.asarray(hi, dtype=real)[:axes]
        v = vel[:n, :3].astype(real)
        with np.errstate(over="ignore", invalid="ignore"):  # inf and NaN are caught anyway
            v2 = (v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]) + v[:, 2] * v[:, 2]
        v2_max = real(speed_max2)
        bad = {Q_DENSITY: fluid & ~((r >= real(rho_lo)) & (r <= real(rho_hi))),
               Q_POSITION: ~np.isfinite(p).all(axis=1),
               Q_VELOCITY: ~np.isfinite(v).all(axis=1) | (fluid & ~(v2 <= v2_max)),
               Q_OUTSIDE: fluid & ((p[:, :axes] < lo) | (p[:, :axes] >= hi)).any(axis=1)}
        for q, mask in bad.items():
            count = int(mask.sum())
            if count:
                first = int(np.argmax(mask))
                status[STATUS_FIRST + q] = min(int(status[STATUS_FIRST + q]), first)
                status[STATUS_COUNT + q] += count

    def sph_check_record(self, status, status_value, clock, pos, vel, rho) -> None:
        """sphCheckRecordD: the first quantity sphCheckD found out of range, its particle and
        value, and the step and its time; else, if the step's CFL maxima were not finite,
        the acceleration; nothing if a failure is recorded already."""
        if status[STATUS_STEP] != 0:
            return
        for q in range(CHECKED):
            if status[STATUS_COUNT + q] == 0:
                continue
            i = int(status[STATUS_FIRST + q])
            status[STATUS_STEP] = int(clock[CLOCK_STEP])
            status[STATUS_QUANTITY] = q
            status[STATUS_PARTICLE] = i
            value = [rho[i], 0.0, 0.0] if q == Q_DENSITY else \
                list(vel[i, :3]) if q == Q_VELOCITY else list(pos[i, :3])
            status_value[:3] = value
            status_value[VALUE_TIME] = clock[CLOCK_TIME]
            return
        if status[STATUS_PENDING]:  # the maxima alone: values stashed by sphTimeStepD
            status[STATUS_STEP] = int(clock[CLOCK_STEP])
            status[STATUS_QUANTITY] = Q_ACCELERATION
            status[STATUS_PARTICLE] = NO_PARTICLE
            status_value[VALUE_TIME] = clock[CLOCK_TIME]
