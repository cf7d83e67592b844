"""collideD on the GPU against its NumPy twin on a DEM state sorted by the reference: the
output poisoned (NaN) first, the random state required to have contacts. Needs cupy."""
from __future__ import annotations

import numpy as np


def sorted_dem_state(ref, pos, vel, num_cells):
    """``pos, vel`` sorted by the reference: sorted arrays, index and cell lists."""
    n = len(pos)
    h, i = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.calc_hash(h, i, pos, n)
    ref.sort_particles(h, i, n)
    start, end = np.empty(num_cells, np.uint32), np.empty(num_cells, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(start, end, spos, svel, h, i, pos, vel, n, num_cells)
    return spos, svel, i, start, end


def assert_collide_matches(gpu, ref, state, num_cells):
    """Both backends' collide on ``state`` (sorted_dem_state's): the velocities within 1e-6
    of the largest, and more than 1000 particles pushed."""
    import cupy as cp
    spos, svel, i, start, end = state
    n = len(spos)
    new_vel = cp.full((n, 4), np.nan, np.float32)
    gpu.collide(new_vel, cp.asarray(spos), cp.asarray(svel), cp.asarray(i), cp.asarray(start),
                cp.asarray(end), n, num_cells)
    expected = np.full((n, 4), np.nan, np.float32)
    ref.collide(expected, spos, svel, i, start, end, n, num_cells)
    got = cp.asnumpy(new_vel)
    assert np.isfinite(got).all()
    changed = np.abs(expected[:, :3] - svel[np.argsort(i)][:, :3]).max(axis=1) > 0
    assert changed.sum() > 1000, "the random state must have contacts"
    assert np.abs(got - expected).max() <= 1e-6 * np.abs(expected).max()


def run_from_one_start(systems, steps: int, dt: float = 0.5) -> None:
    """The sample's random start of the first of ``systems`` given to all (rand() goes on
    from one reset to the next, so each reset would start elsewhere), then ``steps``
    updates of each."""
    systems[0].reset("random")
    start = {name: systems[0].get_array(name) for name in ("position", "velocity")}
    for s in systems:
        for name, value in start.items():
            s.set_array(name, value)
        for _ in range(steps):
            s.update(dt)
