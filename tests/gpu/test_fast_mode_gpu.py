"""The grid's fast mode on the GPU: the counting sort's kernels (kernels/cellsort.cuh) against
their NumPy twin on fresh random inputs with the outputs poisoned first; the default DEM
scene and the SPH validations in fast mode against exact mode's statistics; update() and the
SPH step allocate nothing."""
from __future__ import annotations

import numpy as np
import pytest
from helpers.allocations import assert_allocates_nothing, updates
from helpers.cell_sort import check_against_reference, poisoned_outputs, random_inputs

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles import validation  # noqa: E402
from particles.backends.cuda import CudaBackend  # noqa: E402
from particles.models.dem import ParticleSystem  # noqa: E402
from particles.scene import load_scene  # noqa: E402

REALS = pytest.mark.parametrize("real", [np.float32, np.float64], ids=["float32", "float64"])


@REALS
@pytest.mark.parametrize("n, num_cells", [(1, 1), (1000, 64), (16384, 64 ** 3),
                                          (1_000_003, 2 ** 20), (200_000, 2 ** 24)])
def test_the_cell_sort_kernels_agree_with_the_twin(real, n, num_cells):
    """Ranges exactly the twin's, each cell the same set, every slot its particle's pos, vel
    and id; 2^24 cells make 8192 tiles, more than one pass of the totals' scan."""
    gpu = CudaBackend({"PARTICLES_SPH_FLOAT64": 1} if real is np.float64 else None)
    rng = np.random.default_rng()  # fresh inputs every run
    inputs = random_inputs(n, num_cells, rng, real)
    out = {k: cp.asarray(v) for k, v in poisoned_outputs(n, num_cells, real).items()}
    dev = {k: cp.asarray(v) for k, v in inputs.items()}
    gpu.cell_sort(out["cell_start"], out["cell_end"], out["sorted_pos"], out["sorted_vel"],
                  out["index"], out["sorted_ids"], (out["counts"], out["ranks"], out["tiles"]),
                  dev["hash"], dev["pos"], dev["vel"], dev["ids"], n, num_cells)
    check_against_reference({k: cp.asnumpy(v) for k, v in out.items()}, inputs, num_cells)


# -- the default DEM scene: fast against exact ---------------------------------------------
def _largest_overlap(pos: np.ndarray, radius: float) -> float:
    """The deepest overlap of two particles, on the GPU in rows of 1024."""
    p = cp.asarray(pos[:, :3], dtype=cp.float64)
    worst = 0.0
    for lo in range(0, len(p), 1024):
        d = p[lo:lo + 1024, None, :] - p[None, :, :]
        dist = cp.sqrt((d * d).sum(axis=-1))
        rows = cp.arange(lo, min(lo + 1024, len(p)))
        dist[rows - lo, rows] = cp.inf
        worst = max(worst, float((2.0 * radius - dist).max()))
    return max(0.0, worst)


def _dem_statistics(mode: str, steps: int) -> dict:
    model = load_scene("default").with_grid_mode(mode).create_model("cuda")
    model.advance(steps)
    vel = model.get_array("velocity")[:, :3].astype(np.float64)
    counts = model.grid.cell_counts()
    n = model.num_particles
    return {"kinetic": 0.5 * float((vel * vel).sum()),
            "overlap": _largest_overlap(model.get_array("position"), model.particle_radius),
            "occupancy": np.bincount(counts, weights=counts, minlength=9)[:9] / n,
            "position": model.get_array("position"), "busiest": int(counts.max())}


def test_the_default_scene_in_fast_mode_keeps_exact_modes_statistics_over_1000_steps():
    exact, fast = _dem_statistics("exact", 1000), _dem_statistics("fast", 1000)
    print({k: (exact[k], fast[k]) for k in ("kinetic", "overlap", "busiest")})
    assert abs(fast["kinetic"] - exact["kinetic"]) <= 0.01 * exact["kinetic"]
    assert abs(fast["overlap"] - exact["overlap"]) <= 0.01 * exact["overlap"]
    assert np.abs(fast["occupancy"] - exact["occupancy"]).max() <= 0.01


def test_fast_mode_gives_exact_modes_bits_while_no_cell_holds_three():
    """Two forces add to the same bits in either order: while no cell holds three particles
    the fast mode's step is the exact mode's, particle by particle, through the ids."""
    exact, fast = (load_scene("default").with_grid_mode(m).create_model("cuda")
                   for m in ("exact", "fast"))
    compared = 0
    for step in range(1, 101):
        for model in (exact, fast):
            model.advance(1)
        if exact.grid.max_cell_occupancy() > 2:  # from here the sums may part
            break
        if step % 10 == 0:
            for name in ("position", "velocity"):
                np.testing.assert_array_equal(fast.get_array(name), exact.get_array(name))
            compared += 1
    assert compared > 0
    ids = fast.grid.host_ids()
    assert not np.array_equal(ids, np.arange(len(ids)))  # the state is in cell order


# -- SPH: the validations' errors in fast mode against exact's ------------------------------
@pytest.mark.parametrize("run, resolution, key", [
    (validation.validate_hydrostatic, 20, "worst_layer_error_Pa"),
    (validation.validate_dambreak, 20, "worst_rel_error")], ids=["hydrostatic", "dambreak"])
def test_sph_validation_errors_in_fast_mode_within_1pct_of_exact(run, resolution, key):
    exact = run(resolution, backend="cuda")
    fast = run(resolution, backend="cuda", fast=True)
    print(key, exact[key], fast[key])
    assert fast["passed"] == exact["passed"]
    assert abs(fast[key] - exact[key]) <= 0.01 * exact[key]


# -- the step allocates nothing ------------------------------------------------------------
@pytest.mark.parametrize("graph", [True, False], ids=["graph", "launches"])
def test_update_in_fast_mode_allocates_nothing(graph):
    ps = ParticleSystem(16384, 64, backend="cuda", fast=True, cuda_graph=graph)
    ps.reset("grid")
    ps.update(0.5)
    ps.update(0.5)  # with a graph: the first replay after the capture
    ps.synchronize()
    assert ps.grid.capture.active == graph
    assert_allocates_nothing(lambda: updates(ps))


def test_the_sph_step_in_fast_mode_allocates_nothing():
    system = load_scene("dambreak").with_grid_mode("fast").create_model("cuda")
    system.advance(3)
    system.synchronize()
    assert_allocates_nothing(lambda: (system.advance(20), system.synchronize()))
