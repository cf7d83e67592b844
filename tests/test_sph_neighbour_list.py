"""SPH's neighbour list with a skin (PARTICLES_SPH_NEIGHBOUR_LIST, SPHSystem(skin=), the fast
mode only) on the NumPy backend: the list's build finds exactly the candidates within the
support and the skin, in the cells' walking order; the pair sums over the list are the cell
walk's to the bit; a step rebuilds only where a particle may have moved more than half the
skin; a list that outgrows its room regrows; the validations stay within 1 % of the fast
mode without the list. The kernels against these twins: tests/gpu/test_sph_neighbour_list_gpu.py.
"""
from __future__ import annotations

import numpy as np
import pytest
from helpers.sph_states import LIST, build_list, listed_state

from particles import validation
from particles.backends.reference import ReferenceBackend
from particles.models import sph
from particles.scene import cases

CASES = [(None, 2, 0.1), (None, 3, 0.1), ("z", 3, 0.05), ("xy", 2, 0.05), ("xy", 3, 0.05)]
IDS = ["2d", "3d", "periodic-z", "periodic-xy-2d", "periodic-xy-3d"]


@pytest.mark.parametrize("periodic, dim, skin", CASES, ids=IDS)
def test_the_list_holds_exactly_the_candidates_within_the_radius_in_cell_walk_order(
        periodic, dim, skin):
    scene, radius, refs, st = listed_state(periodic, dim, skin)
    ref, n = refs["cells"], st["n"]
    count, offsets, entries = build_list(ref, st, radius)
    assert offsets[0] == 0 and np.array_equal(np.diff(offsets.astype(np.int64)), count[:n])
    assert np.all(entries[offsets[n]:] == 0xDEADBEEF)  # nothing written past the total
    # brute force over every pair, the minimum image on periodic axes, in float32 as the kernels
    pos = st["sorted_pos"][:, :3].astype(np.float32)
    d = ref.sph_rel_pos(pos[:, None, :] - pos[None, :, :])
    r = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])
    within = r < np.float32(radius)
    gp = ref.calc_grid_pos(pos).astype(np.int64)
    sides = np.array(st["sides"])
    total_pairs = 0
    for i in range(n):
        got = entries[offsets[i]:offsets[i + 1]].astype(np.int64)
        assert sorted(got) == list(np.nonzero(within[i])[0]), i
        total_pairs += len(got)
        # the walk's order: cells z, y, x from -1 to 1 around i's (through the hash's wrap),
        # then a cell's slots in sorted order
        off = gp[got] - gp[i]
        off = np.where(sides > 2, (off + 1) % sides - 1, off)
        assert np.all(np.abs(off) <= 1)
        rank = ((off[:, 2] + 1) * 3 + (off[:, 1] + 1)) * 3 + (off[:, 0] + 1)
        key = rank * n + got
        assert np.all(np.diff(key) > 0), i
    # the skin's candidates: more than the support's pairs, and some beyond it in each case
    assert total_pairs > int((r < np.float32(scene.support)).sum())


@pytest.mark.parametrize("periodic, dim, skin", CASES, ids=IDS)
def test_the_sums_over_the_list_are_the_cell_walks_to_the_bit(periodic, dim, skin):
    scene, radius, refs, st = listed_state(periodic, dim, skin, seed=3)
    n = st["n"]
    _count, offsets, entries = build_list(refs["cells"], st, radius)
    ranges = {"cells": (st["cell_start"], st["cell_end"]), "listed": (entries, offsets)}
    out = {}
    for name, ref in refs.items():
        start, end = ranges[name]
        dens, ksum = np.full(n, np.nan, np.float32), np.full(n, np.nan, np.float32)
        ref.sph_density(dens, ksum, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                        st["index"], start, end, n)
        press, rho, vel = st["sorted_press"].copy(), st["sorted_rho"].copy(), \
            st["sorted_vel"].copy()
        ref.sph_wall_pressure(press, rho, vel, st["sorted_pos"], st["sorted_type"], start, end, n)
        acc, drho = np.full((n, 4), np.nan, np.float32), np.full(n, np.nan, np.float32)
        ref.sph_forces(acc, drho, st["sorted_pos"], vel, rho, press, st["sorted_mass"],
                       st["sorted_type"], st["index"], start, end, n)
        grad = np.full((n, 4), np.nan, np.float32)
        ref.sph_shift_grad(grad, st["sorted_pos"], st["sorted_mass"], rho, st["sorted_type"],
                           st["index"], start, end, n)
        out[name] = (dens, ksum, press, rho, vel, acc, drho, grad)
    for cells, listed in zip(out["cells"], out["listed"]):
        assert np.isfinite(cells).all()
        np.testing.assert_array_equal(listed, cells)
    assert np.abs(out["cells"][5][:, :3]).max() > 0  # forces, not a sum of nothing


# -- the system ----------------------------------------------------------------------------
def brute_candidates(system) -> list[set]:
    """Every particle's candidates within the list's radius now (slots), by brute force."""
    b = system.backend
    ref = ReferenceBackend(system.flags)
    ref.set_parameters(system.params)
    pos = b.to_host(system.pos)[:, :3].astype(np.float32)
    d = ref.sph_rel_pos(pos[:, None, :] - pos[None, :, :])
    r = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])
    within = r < np.float32(system.list_radius)
    return [set(np.nonzero(row)[0]) for row in within]


def listed_sets(system) -> list[set]:
    off = system.backend.to_host(system._list_offsets).astype(np.int64)
    entries = system.backend.to_host(system.neighbour_list)
    return [set(entries[off[i]:off[i + 1]].tolist()) for i in range(system.n)]


def test_a_move_past_half_the_skin_rebuilds_the_list_and_a_smaller_one_does_not():
    system = sph.SPHSystem(cases.dambreak(4), backend="numpy", fast=True, skin=0.1)
    assert system.list_builds == 1 and system.flags[LIST] == 1
    assert listed_sets(system) == brute_candidates(system)
    system.advance(2)  # a dam break at rest first: far below half the skin
    assert system.list_builds == 1 and 0 < system.last_displacement < 0.5 * system.skin_length
    before = system.grid.host_ids().copy()
    fluid = np.nonzero(system.backend.to_host(system.ptype) == sph.FLUID)[0]
    k = int(fluid[len(fluid) // 2])
    # one fluid particle moved by 0.6 of the skin: the next step rebuilds (a new cell order)
    system.pos[k, 0] += np.float32(0.6 * system.skin_length)
    system.vel[...] = 0.0
    system.advance(1)
    assert system.list_builds == 2 and system.last_displacement > 0.5 * system.skin_length
    assert not np.array_equal(system.grid.host_ids(), before)
    # the list holds the candidates of the positions it was built on (the moved particle's
    # new neighbours among them)
    off = system.backend.to_host(system._list_offsets).astype(np.int64)
    built = system.backend.to_host(system.pos_built)[:, :3]
    ref = ReferenceBackend(system.flags)
    ref.set_parameters(system.params)
    entries = system.backend.to_host(system.neighbour_list)
    moved = int(np.nonzero(system.grid.host_ids() == k)[0][0])  # its slot now
    for i in [moved] + list(range(0, system.n, 7)):
        d = ref.sph_rel_pos(built[i] - built)
        r = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
        assert set(entries[off[i]:off[i + 1]].tolist()) == \
            set(np.nonzero(r < np.float32(system.list_radius))[0])


def test_a_build_with_more_candidates_than_room_regrows_the_list():
    system = sph.SPHSystem(cases.dambreak(4), backend="numpy", fast=True, skin=0.1)
    held = len(system.neighbour_list)
    assert held >= system.list_candidates
    system.neighbour_list = system.neighbour_list[:system.list_candidates // 2]
    system._list_stale = True  # as after load(): the next step builds
    system.advance(1)
    assert system.list_regrows == 1 and len(system.neighbour_list) > system.list_candidates
    assert system.list_builds == 2


def test_the_skin_is_refused_outside_the_fast_symplectic_mode_in_one_line():
    scene = cases.dambreak(4)
    with pytest.raises(ValueError, match="skin 0.1 .* needs grid mode 'fast'"):
        sph.SPHSystem(scene, backend="numpy", skin=0.1)
    with pytest.raises(ValueError, match="needs stencil 1"):
        sph.SPHSystem(scene, backend="numpy", fast=True, stencil=2, skin=0.1)
    with pytest.raises(ValueError, match="needs the symplectic integrator"):
        sph.SPHSystem(scene.replace(integrator="verlet"), backend="numpy", fast=True, skin=0.1)
    for bad in (0, -0.1, 0.6, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match=r"skin must be a fraction of the kernel support "
                                             r"2h in \(0, 0.5\]"):
            sph.SPHSystem(scene, backend="numpy", fast=True, skin=bad)
    with pytest.raises(ValueError, match="PARTICLES_SPH_NEIGHBOUR_LIST=1 but skin is None"):
        sph.SPHSystem(scene, backend="numpy", fast=True, defines={LIST: 1})


def test_the_state_given_back_is_the_particles_and_load_rebuilds():
    scene = cases.dambreak(4)
    plain = sph.SPHSystem(scene, backend="numpy", fast=True)
    listed = sph.SPHSystem(scene, backend="numpy", fast=True, skin=0.1)
    for model in (plain, listed):
        model.advance(10)
    (p0, d0), (p1, d1) = plain.fields(), listed.fields()
    np.testing.assert_array_equal(d1["id"], d0["id"])
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(d1["density"], d0["density"], rtol=1e-5)
    state = listed.state()
    builds = listed.list_builds
    listed.load(state)
    listed.advance(1)
    assert listed.list_builds == builds + 1
    np.testing.assert_allclose(listed.fields()[0], plain.fields()[0], rtol=0, atol=1e-3)


@pytest.mark.parametrize("run, resolution, key", [
    (validation.validate_hydrostatic, 6, "worst_layer_error_Pa"),
    (validation.validate_dambreak, 4, "worst_rel_error")], ids=["hydrostatic", "dambreak"])
def test_validation_errors_with_the_list_within_1pct_of_the_fast_mode_without(run, resolution,
                                                                             key):
    fast = run(resolution, backend="numpy", fast=True)
    listed = run(resolution, backend="numpy", fast=True, skin=0.1)
    assert (listed["grid_mode"], listed["skin"], fast["skin"]) == ("fast", 0.1, None)
    assert fast[key] > 0 and listed["passed"] == fast["passed"]
    assert abs(listed[key] - fast[key]) <= 0.01 * fast[key], (key, fast[key], listed[key])


def test_taylor_green_errors_with_the_list_within_1pct_of_the_fast_mode_without():
    runs = [validation.validate_exact("taylor-green", 20, backend="numpy", samples=2,
                                      changes={"t_end": 0.04}, fast=True, **kw)
            for kw in ({}, {"skin": 0.05})]
    fast, listed = (r["errors"] for r in runs)
    assert runs[0]["steps"] == runs[1]["steps"] > 10 and set(fast) == set(listed)
    for key, e in fast.items():
        assert e > 0 and abs(listed[key] - e) <= 0.01 * e, (key, e, listed[key])


def test_the_skin_reaches_the_model_from_the_scene_file_and_the_command_line(capsys, tmp_path):
    from particles.cli import main
    from particles.scene import load_scene
    from particles.scene.loader import builtin_text, parse_scene
    from particles.scene.tables import SceneError
    text = builtin_text("hydrostatic") + '\n[grid]\nmode = "fast"\n'
    model = parse_scene(text + "neighbour_list = true\n").create_model("numpy")
    assert model.skin == sph.DEFAULT_SKIN and model.flags[LIST] == 1
    assert parse_scene(text + "neighbour_list = true\nskin = 0.2\n").create_model(
        "numpy").skin == 0.2
    assert load_scene("hydrostatic").create_model("numpy").skin is None
    with pytest.raises(SceneError, match=r"\[grid\] skin = 0.2: needs neighbour_list = true"):
        parse_scene(text + "skin = 0.2\n")
    with pytest.raises(SceneError, match=r"\[grid\] skin = 0.7: out of range; allowed: a "
                                         r"fraction of the kernel support 2h in \(0, 0.5\]"):
        parse_scene(text + "neighbour_list = true\nskin = 0.7\n")
    with pytest.raises(SceneError, match=r"\[grid\] neighbour_list = true: needs mode = "
                                         r"\"fast\" and stencil 1"):
        parse_scene(builtin_text("hydrostatic") + "\n[grid]\nneighbour_list = true\n")
    with pytest.raises(SceneError, match=r"neighbour_list = true: needs mode"):
        parse_scene(builtin_text("default") + '\n[grid]\nmode = "fast"\nneighbour_list = true\n')
    assert load_scene("hydrostatic").with_grid_mode("fast").with_skin(0.1).create_model(
        "numpy").skin == 0.1
    with pytest.raises(SceneError, match="skin 0.1: a neighbour list needs grid mode 'fast'"):
        load_scene("hydrostatic").with_skin(0.1)
    for argv, needs in (
            (["validate", "hydrostatic", "--skin", "0.1", "--resolution", "6"],
             "needs grid mode 'fast'"),
            (["validate", "thesis", "--skin", "0.1", "--fast"], "takes no --skin"),
            (["run", "hydrostatic", "--skin", "0.1", "--steps", "1", "--out",
              str(tmp_path / "a")], "a neighbour list needs grid mode 'fast'"),
            (["run", "hydrostatic", "--fast", "--skin", "0.9", "--steps", "1", "--out",
              str(tmp_path / "b")], "skin must be a fraction of the kernel support")):
        code = main(argv + ["--backend", "numpy"] + (["--quiet"] if argv[0] == "validate"
                                                       else []))
        err = capsys.readouterr().err
        assert code == 2 and needs in err and len(err.strip().splitlines()) == 1, (argv, err)
    code = main(["run", "hydrostatic", "--fast", "--skin", "0.1", "--steps", "3", "--out",
                 str(tmp_path / "c"), "--backend", "numpy"])
    assert code == 0, capsys.readouterr().err


def test_the_bytes_model_of_a_listed_step_reads_the_list_and_runs_no_sort():
    from particles import perf
    n, entries = 1000, 30000
    listed = perf.sph_bytes(800, 200, 4096, 12, dim=3, sort="counting", list_entries=entries)
    cells = perf.sph_bytes(800, 200, 4096, 12, dim=3, sort="counting")
    assert "cellSort" in cells and not {"cellSort", "calcHashD"} & set(listed)
    assert listed["collideSPHD"] == 2 * (72 * n + 4 * (n + 1) + 4 * entries)
    assert listed["sphListDisplacementD"] == 52 * n


def test_a_list_beyond_its_uint32_offsets_is_refused_not_wrapped(monkeypatch):
    import particles.models.sph.system as module
    monkeypatch.setattr(module, "LIST_SUM_CHECK_FROM", 1)  # the 64-bit count at any size
    system = sph.SPHSystem(cases.dambreak(4), backend="numpy", fast=True, skin=0.1)
    count = system.backend.sph_list_count

    def counted(out, *args):  # two particles with 2^31 candidates each: the scan wraps
        count(out, *args)
        out[:2] = 2 ** 31
    monkeypatch.setattr(system.backend, "sph_list_count", counted)
    system._list_stale = True
    with pytest.raises(ValueError, match=r"the neighbour list would hold \d+ entries .* beyond "
                                         r"the 2\^32 its uint32 offsets index: lower the "
                                         r"resolution or the skin"):
        system.advance(1)
