"""The grid's fast mode on the NumPy backend: the counting sort's twin, the switch (fast=True,
[grid] mode, --fast), DEM's state kept in cell order with the particles given back in their
own order, and fast mode's statistics against the exact mode's (measured, within 1 %).

On the host the twin orders each cell by old index, and a DEM cell of one diameter rarely
holds three particles (two forces add in either order to the same bits), so the default
scene's statistics here agree to the bit; the crowded test makes the orders differ. The
GPU's atomics order the cells otherwise: tests/gpu/test_fast_mode_gpu.py."""
from __future__ import annotations

import numpy as np
import pytest
from helpers.cell_sort import POISON, check_against_reference, poisoned_outputs, random_inputs
from test_cli import BENCH  # tests/ is on the path

from particles import validation
from particles.backends.reference import EMPTY_CELL, ReferenceBackend
from particles.cli import main
from particles.grid import NeighbourGrid
from particles.models.dem import ParticleSystem
from particles.scene import load_scene
from particles.scene.loader import builtin_text, parse_scene
from particles.scene.tables import SceneError


# -- the counting sort's twin ------------------------------------------------------------
@pytest.mark.parametrize("n, num_cells", [(1, 1), (50, 8), (3000, 4096 + 3)])
def test_the_twin_gives_the_stable_sorts_ranges_and_order(n, num_cells):
    rng = np.random.default_rng()
    inputs = random_inputs(n, num_cells, rng)
    got = poisoned_outputs(n, num_cells)
    ref = ReferenceBackend()
    ref.cell_sort(got["cell_start"], got["cell_end"], got["sorted_pos"], got["sorted_vel"],
                  got["index"], got["sorted_ids"], (got["counts"], got["ranks"], got["tiles"]),
                  inputs["hash"], inputs["pos"], inputs["vel"], inputs["ids"], n, num_cells)
    check_against_reference(got, inputs, num_cells)
    # the exact mode's stable sort and reorder give the same ranges and, by old index, order
    hashes, index = inputs["hash"].copy(), np.arange(n, dtype=np.uint32)
    ref.sort_particles(hashes, index, n)
    start = np.full(num_cells, POISON, np.uint32)
    end = np.full(num_cells, POISON, np.uint32)
    pos, vel = np.empty_like(inputs["pos"]), np.empty_like(inputs["vel"])
    ref.reorder_data_and_find_cell_start(start, end, pos, vel, hashes, index, inputs["pos"],
                                         inputs["vel"], n, num_cells)
    used = start != EMPTY_CELL
    np.testing.assert_array_equal(got["cell_start"], start)
    np.testing.assert_array_equal(got["cell_end"][used], end[used])
    np.testing.assert_array_equal(got["index"], index)
    np.testing.assert_array_equal(got["sorted_pos"], pos)
    # an empty cell ends where it starts in the scan: the count so far
    counts = np.bincount(inputs["hash"], minlength=num_cells)
    np.testing.assert_array_equal(got["cell_end"], np.cumsum(counts))


# -- the switch ----------------------------------------------------------------------------
def test_a_grid_mode_outside_the_allowed_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"grid mode must be one of \('exact', 'fast'\); "
                                         r"got 'quick'"):
        NeighbourGrid(ReferenceBackend(), 8, 4, mode="quick")
    text = builtin_text("default")
    with pytest.raises(SceneError, match=r"\[grid\] mode = 'quick': unknown grid mode; "
                                         r"allowed: 'exact', 'fast'$"):
        parse_scene(text + '\n[grid]\nmode = "quick"\n')
    with pytest.raises(SceneError, match=r"\[grid\] sort = 'x': unknown key; allowed: mode"):
        parse_scene(text + '\n[grid]\nsort = "x"\n')
    with pytest.raises(SceneError, match="grid mode 'quick': unknown; allowed: 'exact', 'fast'"):
        load_scene("default").with_grid_mode("quick")


def test_the_mode_reaches_both_models_from_the_scene_and_frames_name_it():
    assert load_scene("default").grid_mode == "exact"
    dem = parse_scene(builtin_text("default") + '\n[grid]\nmode = "fast"\n').with_overrides(
        num_particles=64).create_model("numpy")
    assert dem.fast and dem.grid.mode == "fast" and dem.sort == "counting"
    assert dem.frame_metadata()["grid_mode"] == "fast" and not dem.supports_interop
    sph = load_scene("hydrostatic").with_grid_mode("fast").create_model("numpy")
    assert sph.grid.mode == "fast" and sph.frame_metadata()["grid_mode"] == "fast"
    exact = load_scene("hydrostatic").create_model("numpy")
    assert exact.grid.mode == "exact" and exact.frame_metadata()["grid_mode"] == "exact"


def test_bench_fast_prints_the_sample_line_and_names_the_mode(capsys):
    assert main(["bench", "-n", "512", "-i", "2", "--backend", "numpy", "--fast"]) == 0
    captured = capsys.readouterr()
    m = BENCH.search(captured.out)
    assert m and m.group(1) == "512", captured.out
    assert "Run 512 particles simulation for 2 iterations (grid mode fast)" in captured.out
    assert "sort counting, grid mode fast" in captured.err


def test_run_fast_writes_frames_that_name_the_mode(tmp_path, capsys):
    from particles.output import read_vtu
    assert main(["run", "default", "--steps", "2", "--backend", "numpy", "--fast", "--out",
                 str(tmp_path), "--every", "2"]) == 0
    assert "DEM, grid mode fast;" in capsys.readouterr().err
    frames = sorted(tmp_path.glob("*.vtu"))
    assert frames
    field_data = read_vtu(frames[-1])[2]
    assert str(np.asarray(field_data["grid_mode"]).ravel()[0]) == "fast"


# -- DEM: the state in cell order, the particles in their own ------------------------------
def _pair(n=512, steps=60):
    systems = []
    for fast in (False, True):
        ps = ParticleSystem(n, 64, backend="numpy", fast=fast)
        ps.reset("grid")
        for _ in range(steps):
            ps.update(0.5)
        systems.append(ps)
    return systems


def test_fast_dem_keeps_cell_order_and_gives_the_particles_in_their_own_order():
    exact, fast = _pair()
    ids = fast.grid.host_ids()
    assert not np.array_equal(ids, np.arange(len(ids)))  # the state is in cell order
    np.testing.assert_array_equal(np.sort(ids), np.arange(len(ids)))
    # no cell holds three: two forces add in either order to the same bits
    assert exact.grid.max_cell_occupancy() <= 2
    for name in ("position", "velocity"):
        np.testing.assert_array_equal(fast.get_array(name), exact.get_array(name))
    points, data = fast.fields()
    np.testing.assert_array_equal(data["id"], np.arange(len(ids)))
    np.testing.assert_array_equal(points, exact.fields()[0])
    np.testing.assert_array_equal(fast.particle_arrays()["position"],
                                  exact.get_array("position"))


def test_fast_dem_writes_rows_by_particle_index_and_continues_from_its_checkpoint():
    exact, fast = _pair(steps=40)
    rows = np.tile(np.array([[0.001, 0.0, -0.002, 0.0]], np.float32), (5, 1))
    for ps in (exact, fast):
        ps.set_array("velocity", rows, start=10)
    np.testing.assert_array_equal(fast.get_array("velocity")[10:15], rows)
    state = fast.state()
    again = ParticleSystem(512, 64, backend="numpy", fast=True)
    again.load(state)
    for ps in (exact, fast, again):
        for _ in range(20):
            ps.update(0.5)
    np.testing.assert_array_equal(again.get_array("position"), fast.get_array("position"))
    np.testing.assert_array_equal(fast.get_array("position"), exact.get_array("position"))


def test_crowded_cells_reorder_the_sums_and_agree_to_rounding():
    """Eight particles a cell: the fast mode's cell order differs from the ids' from the
    second step on, each cell's force sum adds in another order, and the velocities agree to
    float32 rounding."""
    rng = np.random.default_rng(7)
    n = 1500
    pos = np.ones((n, 4), np.float32)
    pos[:, :3] = rng.uniform(-0.1, 0.1, (n, 3))
    out = []
    for fast in (False, True):
        ps = ParticleSystem(n, 64, backend="numpy", fast=fast)
        ps.set_array("position", pos)
        ps.set_array("velocity", np.zeros((n, 4), np.float32))
        for _ in range(3):
            ps.update(0.5)
        out.append(ps.get_array("velocity"))
    assert ps.grid.max_cell_occupancy() >= 3
    scale = np.abs(out[0]).max()
    assert not np.array_equal(out[0], out[1])  # other orders of addition, other bits
    np.testing.assert_allclose(out[1], out[0], rtol=0, atol=1e-5 * scale)


# -- fast mode's statistics against exact's (measured; the GPU's at scale in
#    scripts/fast_mode_study.py) ----------------------------------------------------------
def _largest_overlap(pos: np.ndarray, radius: float) -> float:
    d = pos[:, None, :3].astype(np.float64) - pos[None, :, :3]
    dist = np.sqrt((d * d).sum(axis=-1))
    np.fill_diagonal(dist, np.inf)
    return float(max(0.0, (2.0 * radius - dist).max()))


def _dem_statistics(mode: str, n: int, steps: int) -> dict:
    model = load_scene("default").with_overrides(num_particles=n).with_grid_mode(mode) \
        .create_model("numpy")
    for _ in range(steps):
        model.step()
    vel = model.get_array("velocity")[:, :3].astype(np.float64)
    counts = model.grid.cell_counts()
    return {"kinetic": 0.5 * float((vel * vel).sum()),
            "overlap": _largest_overlap(model.get_array("position"), model.particle_radius),
            # the share of the particles in cells of each occupancy
            "occupancy": np.bincount(counts, weights=counts, minlength=9)[:9] / n}


def test_dem_default_scene_statistics_over_1000_steps_within_1pct_of_exact():
    exact = _dem_statistics("exact", 256, 1000)
    fast = _dem_statistics("fast", 256, 1000)
    assert exact["kinetic"] > 0 and exact["overlap"] > 0
    assert abs(fast["kinetic"] - exact["kinetic"]) <= 0.01 * exact["kinetic"]
    assert abs(fast["overlap"] - exact["overlap"]) <= 0.01 * exact["overlap"]
    assert np.abs(fast["occupancy"] - exact["occupancy"]).max() <= 0.01


def test_sph_hydrostatic_and_dam_break_errors_within_1pct_of_exact():
    for run, resolution, key in ((validation.validate_hydrostatic, 6, "worst_layer_error_Pa"),
                                 (validation.validate_dambreak, 4, "worst_rel_error")):
        exact = run(resolution, backend="numpy")
        fast = run(resolution, backend="numpy", fast=True)
        assert (exact["grid_mode"], fast["grid_mode"]) == ("exact", "fast")
        assert exact[key] > 0
        assert abs(fast[key] - exact[key]) <= 0.01 * exact[key], (key, exact[key], fast[key])


def test_the_bytes_model_of_a_fast_step_counts_the_cell_sort_and_the_copies():
    from particles import perf
    n, cells = 1000, 64 ** 3
    fast = perf.dem_bytes(n, cells, 18, occupied=900, fused=True, sort="counting")
    assert list(fast) == ["integrateAndHashD", "cellSort", "collideD", "adoptSorted"]
    assert fast["cellSort"] == 104 * n + 28 * cells and fast["adoptSorted"] == 40 * n
    sph_fast = perf.sph_bytes(800, 200, cells, 18, dim=3, sort="counting")
    assert sph_fast["cellSort"] == 2 * (104 * 1000 + 28 * cells)
    assert sph_fast["adoptSorted"] == 96 * 1000
    assert "sort" not in sph_fast and "reorderDataAndFindCellStartD" not in sph_fast


def test_the_study_runs_small_on_the_cpu_and_its_page_says_no_where_fast_parts(tmp_path):
    """scripts/fast_mode_study.py end to end at a few steps (both modes' rows, the page),
    then its verdicts on the measured rows with fast's energy moved 2 % and 0.5 %."""
    import json
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import fast_mode_study as study
    assert study.main(["--backend", "numpy", "--out", str(tmp_path), "--dem-n", "64",
                       "--dem-steps", "3", "--timed-steps", "10", "--sph-resolution", "",
                       "--exact-cases", "", "--sph-time-resolution", ""]) == 0
    data = json.loads((tmp_path / "figures" / "fast_mode_numpy.json").read_text())
    assert [(p["n"], p["mode"]) for p in data["dem"]] == [(64, "exact"), (64, "fast")]
    page = (tmp_path / "FAST_MODE.md").read_text()
    assert "Not measured on a GPU yet" in page and "| 64 | 3 | fast |" in page
    exact, fast = data["dem"]
    for shift, verdict in ((1.02, "| NO (energy"), (1.005, "| yes (energy")):
        moved = dict(fast, kinetic_energy=exact["kinetic_energy"] * shift)
        assert verdict in study.doc_text(data["meta"], [exact, moved], [], [])


# -- SPH: the state in cell order -------------------------------------------------------------
def test_fast_sph_keeps_cell_order_and_gives_the_particles_in_their_own_order(tmp_path):
    exact, fast = (load_scene("dambreak").with_grid_mode(m).create_model("numpy")
                   for m in ("exact", "fast"))
    for model in (exact, fast):
        model.advance(25)
    ids = fast.grid.host_ids()
    assert not np.array_equal(ids, np.arange(len(ids)))  # the state is in cell order
    np.testing.assert_array_equal(np.sort(ids), np.arange(len(ids)))
    (p0, d0), (p1, d1) = exact.fields(), fast.fields()
    for key in ("type", "mass", "id"):
        np.testing.assert_array_equal(d1[key], d0[key])
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-6)  # the sums' order, no more
    np.testing.assert_allclose(d1["density"], d0["density"], rtol=1e-6)
    # a checkpoint continues in the particles' order; reset gives the initial state back
    state = fast.state()
    again = load_scene("dambreak").with_grid_mode("fast").create_model("numpy")
    again.load(state)
    assert np.array_equal(again.grid.host_ids(), np.arange(len(ids)))
    for model in (fast, again):
        model.advance(10)
    np.testing.assert_allclose(again.fields()[0], fast.fields()[0], rtol=0, atol=1e-6)
    fast.reset()
    np.testing.assert_array_equal(fast.positions()[:, :3],
                                  fast.particles.pos[:, :3].astype(np.float32))
    np.testing.assert_array_equal(fast.host_state()["type"], fast.particles.ptype)
