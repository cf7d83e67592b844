"""SPH's stencil 2 (PARTICLES_SPH_STENCIL=2, SPHSystem(stencil=2), fast mode only): cells of
half the kernel support and the 125 (25 in 2D) cells around instead of cells of the support
and 27 (9). The same pairs, visited in another order: the pair sums agree to rounding, the
validations' errors within 1 % of the exact mode's, on the NumPy backend."""
from __future__ import annotations

import numpy as np
import pytest
from helpers.sph_states import periodic_xy_state, random_state

from particles import validation
from particles.models import sph
from particles.scene import cases, load_scene


def _pairs(st) -> set:
    """Every pair (original i, original j) closer than the support the twin's search finds."""
    i, j, _d, _r2 = st["ref"].sph_pairs(st["sorted_pos"], st["cell_start"], st["cell_end"],
                                        st["n"], include_self=False)
    idx = st["index"].astype(np.int64)
    return set(zip(idx[i].tolist(), idx[j].tolist()))


def _both(make, **kw):
    one, two = make(stencil=1, **kw), make(stencil=2, **kw)
    np.testing.assert_array_equal(one["sorted_pos"][np.argsort(one["index"])],
                                  two["sorted_pos"][np.argsort(two["index"])])
    return one, two


STATES = [("wendland 3D", random_state, {"kernel": "wendland", "dim": 3, "n": 1500}),
          ("cubic 2D", random_state, {"kernel": "cubic", "dim": 2, "n": 800}),
          ("lucy 3D", random_state, {"kernel": "lucy", "dim": 3, "n": 1200}),
          ("z-periodic slab", random_state, {"periodic": True, "n": 1500}),
          ("x-y periodic 2D", periodic_xy_state, {"dim": 2, "n": 700}),
          ("x-y periodic 3D", periodic_xy_state, {"kernel": "cubic", "dim": 3, "n": 1200})]


@pytest.mark.parametrize("make, kw", [(m, k) for _, m, k in STATES],
                         ids=[name for name, _, _ in STATES])
def test_stencil_2_finds_the_same_pairs_and_sums_them_to_rounding(make, kw):
    one, two = _both(make, seed=11, **kw)
    assert two["params"].cellSize.x == pytest.approx(one["params"].cellSize.x / 2, rel=1e-6)
    pairs = _pairs(one)
    assert len(pairs) > 10 * one["n"] and _pairs(two) == pairs
    n, out = one["n"], []
    for st in (one, two):
        ref = st["ref"]
        dens, ksum = np.full(n, np.nan, np.float32), np.full(n, np.nan, np.float32)
        ref.sph_density(dens, ksum, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                        st["index"], st["cell_start"], st["cell_end"], n)
        p, r, v = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
        ref.sph_wall_pressure(p, r, v, st["sorted_pos"], st["sorted_type"], st["cell_start"],
                              st["cell_end"], n)
        acc, drho = np.full((n, 4), np.nan, np.float32), np.full(n, np.nan, np.float32)
        ref.sph_forces(acc, drho, st["sorted_pos"], v, r, p, st["sorted_mass"],
                       st["sorted_type"], st["index"], st["cell_start"], st["cell_end"], n)
        back = np.argsort(st["index"])  # the wall sums are in sorted order: to particles'
        out.append([dens, ksum, p[back], v[back], acc, drho])
    names = ("density", "kernel sum", "wall p", "wall v", "acc", "drho")
    for name, a, b in zip(names, *out):
        assert np.all(np.isfinite(a)) and np.all(np.isfinite(b)), name
        scale = max(float(np.abs(a).max()), 1e-30)
        assert float(np.abs(b - a).max()) <= 2e-5 * scale, name


def test_the_grid_of_stencil_2_has_cells_of_half_the_support_and_room_for_the_stencil():
    scene = cases.dambreak(8)
    pos = sph.build_particles(scene).pos
    o1, c1, s1 = sph.grid_for(scene, pos)
    o2, c2, s2 = sph.grid_for(scene, pos, stencil=2)
    assert c2 == pytest.approx(c1 / 2) and c1 == pytest.approx(scene.support)
    np.testing.assert_allclose(o2[:2], o1[:2])  # the same margin of one support (2D: z aside)
    assert all(b >= a for a, b in zip(s1[:2], s2[:2])) and s2[2] == 1
    assert all(o + s * c2 >= o + s1k * c1 - 1e-12 for o, s, s1k in zip(o1[:2], s2, s1))
    slab = cases.dambreak(8, slab=True)
    _o, c, sides = sph.grid_for(slab, sph.build_particles(slab).pos, stencil=2)
    assert sides[2] == 8 and c == pytest.approx(slab.period_z / 8)


def test_stencil_2_is_refused_outside_the_fast_mode_and_with_a_wrong_flag_or_cell():
    scene = cases.hydrostatic(6)
    with pytest.raises(ValueError, match=r"^stencil 2 .* needs grid mode 'fast'; allowed in "
                                         r"grid mode 'exact': stencil 1$"):
        sph.SPHSystem(scene, backend="numpy", stencil=2)
    with pytest.raises(ValueError, match=r"^stencil must be one of \(1, 2\) .*, got 3$"):
        sph.SPHSystem(scene, backend="numpy", fast=True, stencil=3)
    with pytest.raises(ValueError, match="PARTICLES_SPH_STENCIL=2 but stencil is 1"):
        sph.SPHSystem(scene, backend="numpy", fast=True, defines={"PARTICLES_SPH_STENCIL": 2})
    with pytest.raises(ValueError, match="stencil 2 runs on one process"):
        sph.SPHSystem(scene, backend="numpy", fast=True, stencil=2, grid_window=True)
    origin, cell, sides = sph.grid_for(scene, sph.build_particles(scene).pos, stencil=2)
    with pytest.raises(ValueError, match=r"cell size must be at least 1/2 of the kernel support"):
        sph.sim_params(scene, 10, origin, cell * 0.9, sides, 2)
    with pytest.raises(ValueError, match=r"cell size must be at least the kernel support"):
        sph.sim_params(scene, 10, origin, cell, sides)


def test_a_fast_stencil_2_dam_break_keeps_cell_order_and_follows_the_exact_mode():
    scene = load_scene("dambreak")
    exact = scene.create_model("numpy")
    fast = scene.with_grid_mode("fast").create_model("numpy", stencil=2)
    assert fast.flags["PARTICLES_SPH_STENCIL"] == 2 and fast.stencil == 2
    assert fast.params.cellSize.x == pytest.approx(exact.params.cellSize.x / 2, rel=1e-6)
    for model in (exact, fast):
        model.advance(25)
    ids = fast.grid.host_ids()
    assert not np.array_equal(ids, np.arange(len(ids)))
    (p0, d0), (p1, d1) = exact.fields(), fast.fields()
    np.testing.assert_array_equal(d1["id"], d0["id"])
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-6)  # the sums' order, no more
    np.testing.assert_allclose(d1["density"], d0["density"], rtol=1e-5)


@pytest.mark.parametrize("run, resolution, key", [
    (validation.validate_hydrostatic, 6, "worst_layer_error_Pa"),
    (validation.validate_dambreak, 4, "worst_rel_error")], ids=["hydrostatic", "dambreak"])
def test_validation_errors_with_stencil_2_within_1pct_of_exact(run, resolution, key):
    exact = run(resolution, backend="numpy")
    fast = run(resolution, backend="numpy", fast=True, stencil=2)
    assert (fast["grid_mode"], fast["stencil"], exact["stencil"]) == ("fast", 2, 1)
    assert exact[key] > 0 and fast["passed"] == exact["passed"]
    assert abs(fast[key] - exact[key]) <= 0.01 * exact[key], (key, exact[key], fast[key])


@pytest.mark.parametrize("case, resolution, t_end", [
    ("taylor-green", 16, 0.04), ("poiseuille", 16, 0.03), ("couette", 12, 0.05),
    ("drop", 6, 0.0015)])
def test_exact_case_errors_with_stencil_2_within_1pct_of_exact(case, resolution, t_end):
    runs = [validation.validate_exact(case, resolution, backend="numpy", samples=2,
                                      changes={"t_end": t_end}, **kw)
            for kw in ({}, {"fast": True, "stencil": 2})]
    exact, fast = (r["errors"] for r in runs)
    assert runs[0]["steps"] == runs[1]["steps"] > 10 and set(fast) == set(exact)
    for key, e in exact.items():
        assert e > 0 and abs(fast[key] - e) <= 0.01 * e, (key, e, fast[key])


def test_the_stencil_reaches_the_model_from_the_scene_file_and_the_command_line(capsys):
    from particles.cli import main
    from particles.scene.loader import builtin_text, parse_scene
    from particles.scene.tables import SceneError
    text = builtin_text("hydrostatic")
    model = parse_scene(text + '\n[grid]\nmode = "fast"\nstencil = 2\n').create_model("numpy")
    assert model.stencil == 2 and model.flags["PARTICLES_SPH_STENCIL"] == 2
    assert load_scene("hydrostatic").create_model("numpy").stencil == 1
    with pytest.raises(SceneError, match=r"\[grid\] stencil = 2: needs mode = \"fast\" in an "
                                         r"SPH scene; allowed: 1, or 2 with"):
        parse_scene(text + "\n[grid]\nstencil = 2\n")
    with pytest.raises(SceneError, match=r"\[grid\] stencil = 3: out of range; allowed: 1 "):
        parse_scene(text + '\n[grid]\nmode = "fast"\nstencil = 3\n')
    with pytest.raises(SceneError, match=r"\[grid\] stencil = 2: needs mode"):
        parse_scene(builtin_text("default") + '\n[grid]\nmode = "fast"\nstencil = 2\n')
    scene = load_scene("hydrostatic").with_grid_mode("fast", 2)
    assert scene.create_model("numpy").stencil == 2
    with pytest.raises(SceneError, match="stencil 2: allowed: 1, or 2 in grid mode 'fast'"):
        load_scene("hydrostatic").with_grid_mode("exact", 2)
    code = main(["validate", "hydrostatic", "--stencil", "2", "--resolution", "6",
                 "--backend", "numpy", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "it needs grid mode 'fast'" in err and len(err.strip().splitlines()) == 1


def test_stencil_2_hashes_grids_beyond_the_samples_2_to_the_24_cells():
    from particles.grid import MAX_GRID_CELLS, MAX_WIDE_GRID_CELLS, check_grid_size
    assert check_grid_size((8192, 4096, 1), MAX_WIDE_GRID_CELLS) == (8192, 4096, 1)
    with pytest.raises(ValueError, match=r"has 33554432 cells; at most 16777216 \(2\^24"):
        check_grid_size((8192, 4096, 1), MAX_GRID_CELLS)
    with pytest.raises(ValueError, match=r"at most 2147483648 \(2\^31, the limit of the 32-bit"):
        check_grid_size((65536, 65536, 1), MAX_WIDE_GRID_CELLS)
    # a tank 4096 x 2048 supports: 2^23 cells of the support, 2^25 of half of it
    scene = cases.dambreak(8)
    bounds = ((0.0, 0.0, 0.0), (4090 * scene.support, 2040 * scene.support, 0.0))
    _o, _c, sides = sph.grid_for(scene, None, bounds, limit=MAX_WIDE_GRID_CELLS, stencil=2)
    assert sides[0] * sides[1] * sides[2] > MAX_GRID_CELLS
    with pytest.raises(ValueError, match="needs a grid of"):
        sph.grid_for(scene, None, bounds, limit=MAX_GRID_CELLS, stencil=2)
    small = cases.hydrostatic(6)
    assert sph.SPHSystem(small, backend="numpy", fast=True, stencil=2)._max_cells == \
        MAX_WIDE_GRID_CELLS
    assert sph.SPHSystem(small, backend="numpy", fast=True)._max_cells == MAX_GRID_CELLS


def test_the_bytes_model_counts_the_cells_stencil_2_reads():
    from particles import perf
    n, cells, k = 1000, 2 ** 20, 900
    for dim, one, two in ((2, 9, 25), (3, 27, 125)):
        a = perf.sph_bytes(800, 200, cells, 20, dim=dim, occupied=k, sort="counting")
        b = perf.sph_bytes(800, 200, cells, 20, dim=dim, occupied=k, sort="counting", stencil=2)
        assert a["collideSPHD"] == 2 * (72 * n + 4 * one * k + 4 * k)
        assert b["collideSPHD"] == 2 * (72 * n + 4 * two * k + 4 * k)
        assert {key: v for key, v in a.items() if key not in ("collideSPHD", "wallPressureD")} \
            == {key: v for key, v in b.items() if key not in ("collideSPHD", "wallPressureD")}
