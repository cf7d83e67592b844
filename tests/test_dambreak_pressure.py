"""Pressure probes (models/sph/probes.py, [probes], probes.csv) and
scripts/dambreak_pressure.py at a tiny resolution on the reference backend: the probe reads
rho g depth where the water is at rest, 0 on a dry wall, and the script writes its record."""
from __future__ import annotations

import csv
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from particles.cli import main
from particles.models.sph import SPHSystem
from particles.models.sph.probes import WET_FRACTION, probe_pressures
from particles.scene import SceneError, builtin_text, cases, load_scene, parse_scene

PATH = Path(__file__).resolve().parents[1] / "scripts" / "dambreak_pressure.py"
spec = importlib.util.spec_from_file_location("dambreak_pressure", PATH)
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)

DEPTHS = (0.4, 0.6, 0.8)  # fractions of the depth H, mid-tank


def _hydrostatic_text(resolution: int) -> str:
    """hydrostatic.toml at ``resolution`` particles deep (H = 1 m), probes at DEPTHS."""
    text = builtin_text("hydrostatic").replace("spacing = 0.05", f"spacing = {1 / resolution}")
    points = ", ".join(f"[0.5, {1 - d}]" for d in DEPTHS)
    return text.replace("[output]", f"[probes]\nevery = 5\nmid = [{points}]\n"
                                    f"side = [0.0, 0.5]\n\n[output]")


def test_the_probe_reads_rho_g_depth_in_water_at_rest(tmp_path):
    """`particles run` of the tank through a third of its settling (the start's transient
    gone): probes.csv has a row every 5 steps, and the last reads rho g depth within 3 %, in
    the water and on the face of the side wall (half its support in the wall: wet)."""
    path = tmp_path / "tank.toml"
    path.write_text(_hydrostatic_text(8))
    scene = load_scene(str(path))
    assert [n for n, _ in scene.sph.probes] == ["mid_1", "mid_2", "mid_3", "side"]
    out = tmp_path / "out"
    end = scene.sph.settle_time / 3
    assert main(["run", str(path), "--time", str(end), "--backend", "numpy",
                 "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "probes.csv").open()))
    assert list(rows[0]) == ["step", "time", "mid_1", "mid_2", "mid_3", "side"]
    steps = [int(r["step"]) for r in rows]
    assert steps[0] == 0 and all(s % 5 == 0 for s in steps) and steps == sorted(steps)
    assert float(rows[-1]["time"]) > 0.9 * end
    weight = scene.sph.rest_density * scene.sph.gravity  # H = 1 m
    for k, depth in enumerate(DEPTHS):
        assert float(rows[-1][f"mid_{k + 1}"]) == pytest.approx(weight * depth, rel=0.03)
    assert float(rows[-1]["side"]) == pytest.approx(weight * 0.5, rel=0.03)


def test_the_lobovsky_probes_read_the_column_at_rest_and_a_dry_wall():
    """Before the dam breaks, inside the column: rho g depth within 3 %; on the downstream
    wall: 0 (dry) until the water arrives; far outside the water: 0."""
    scene = cases.dambreak_lobovsky(10)
    system = SPHSystem(scene, backend="numpy")
    H = scene.fluid_height
    column = [(0.3, y, 0.0) for y in (0.05, 0.15, 0.25)] + [(3.0, 3.0, 0.0)]
    p = probe_pressures(system, column)
    weight = scene.rest_density * scene.gravity
    np.testing.assert_allclose(p[:3], [weight * (H - y) for _, y, _ in column[:3]], rtol=0.03)
    assert p[3] == 0.0
    assert set(system.probe_values()) == {"P1", "P2", "P3", "P4"}
    assert all(v == 0.0 for v in system.probe_values().values())
    assert 0 < WET_FRACTION <= 1


def test_the_probes_read_the_same_in_the_fast_mode_whose_state_is_in_cell_order():
    """The fast mode keeps the state permuted into cell order: the probes take each row's
    own type, so they read as in the exact mode."""
    scene = cases.dambreak_lobovsky(10)
    points = [(0.3, y, 0.0) for y in (0.05, 0.15, 0.25)] + [(0.05, 0.05, 0.0)]
    exact, fast = SPHSystem(scene, backend="numpy"), SPHSystem(scene, backend="numpy", fast=True)
    for system in (exact, fast):
        system.advance(3)
    fluid_rows = np.nonzero(fast.ptype[:fast.n] == 0)[0]
    assert not np.array_equal(fluid_rows, np.nonzero(exact.ptype[:exact.n] == 0)[0])
    np.testing.assert_allclose(probe_pressures(fast, points), probe_pressures(exact, points),
                               rtol=1e-3)


def test_a_probe_on_the_built_wall_where_the_tank_rounds():
    s = cases.dambreak_lobovsky(10)   # dx = 0.03: 1.61 m is 53.67 spacings, the tank 54
    assert dict(s.probes)["P1"][0] == pytest.approx(54 * 0.03)
    assert dict(cases.dambreak_lobovsky(30).probes) == dict(load_scene("dambreak-lobovsky")
                                                            .sph.probes)


@pytest.mark.parametrize("change, words", [
    ("P1 = [1.61, 0.003]", "P1 = [1.61]"),
    ("every = 10", "every = 0"),
    ("P1 = [1.61, 0.003]", "P1 = [[1.61, 0.003], true]"),
])
def test_bad_probes_are_refused_in_one_line(change, words):
    with pytest.raises(SceneError) as err:
        parse_scene(builtin_text("dambreak-lobovsky").replace(change, words))
    assert "\n" not in str(err.value) and "[probes]" in str(err.value)


def test_the_script_runs_three_tiny_resolutions(tmp_path):
    """H/dx 4, 8, 16 to T = 0.3 on the reference: the record, the plot and the page's
    section; the wall is dry before the impact (T ~ 2.4)."""
    page = tmp_path / "SPH.md"
    page.write_text("# SPH\n")
    assert study.main(["--resolution", "4,8,16", "--backend", "numpy", "--end", "0.3",
                       "--out", str(tmp_path), "--page", str(page)]) == 0
    record = json.loads((tmp_path / "dambreak_pressure.json").read_text())
    assert [r["resolution"] for r in record["runs"]] == [4, 8, 16]
    for r in record["runs"]:
        assert r["T"][0] == 0.0 and r["T"][-1] == pytest.approx(0.3, abs=0.05)
        assert set(r["p"]) == {"P1", "P2", "P3", "P4"}
        assert all(v == 0.0 for series in r["p"].values() for v in series)
        assert r["front_at_wall_T"] is None  # the front is far from the wall at T 0.3
    a = record["analysis"]
    assert a["P1"]["experiment"]["arrival_T"] is None  # T <= 0.3: the sensor is dry too
    assert (tmp_path / "dambreak_pressure.png").stat().st_size > 1000
    text = page.read_text()
    assert study.BEGIN in text and study.END in text and "| P3 | 16 |" in text
    # H/dx 16: the lowest particles 9.4 mm up, above P1's 3 mm; a CPU run says it is a preview
    assert "lowest particles stand 9.38 mm above the floor, above the lowest probe (3 mm)" in text
    assert "A preview on the CPU reference" in text
    assert "surge front" not in text  # no run's front reached the wall


def test_the_front_reaches_the_wall_before_any_probe_reads_its_pressure():
    """H/dx 4 to T = 7: the surge front comes within dx / 2 of the wall, and each probe's
    arrival (p >= 0.1 rho g H) is no earlier."""
    r = study.run(4, "numpy", 7.0, progress=lambda *a, **k: None)
    front = r["front_at_wall_T"]
    assert front is not None and 2.0 < front < 7.0
    for name, series in r["p"].items():
        arrival = study.features(np.asarray(r["T"]), np.asarray(series))["arrival_T"]
        assert arrival is not None and arrival >= front, name


def test_the_section_gives_each_run_s_front_beside_the_first_sensor():
    T = np.linspace(0.0, 7.0, 701)
    p = np.where(T > 3.0, 1.0, 0.0).tolist()
    runs = [{"resolution": res, "T": T.tolist(), "p": {"P1": p}, "num_particles": 1,
             "dx_m": 0.3 / res, "probes": {"P1": [1.61, 0.003, 0.0]}, "front_at_wall_T": t}
            for res, t in ((10, None), (20, 3.1), (40, 2.75))]
    record = {"command": "c", "machine": "cuda (GPU)", "date": "d", "runs": runs}
    record["analysis"] = study.analyse(runs, study.experiment())
    text = study.section(record)
    assert ("within dx / 2 of the wall at T = n/a at 10, 3.100 at 20, 2.750 at 40 (H/dx); "
            "the experiment's P1 reads its arrival at T = 2.427") in text
    assert "A preview" not in text


def test_the_analysis_on_curves_whose_difference_is_known():
    """Successive differences halving: order 1; the features of a known curve."""
    T = np.linspace(0.0, 7.0, 701)
    base = np.where(T > 2.4, 1.0 + np.exp(-(T - 2.4)), 0.0)
    runs = [{"resolution": r, "T": T.tolist(), "p": {"P1": (base + 0.4 / r).tolist()},
             "num_particles": 1} for r in (10, 20, 40)]
    a = study.analyse(runs, study.experiment())["P1"]
    assert a["differences_shrink"] and a["observed_order"] == pytest.approx(1.0)
    f = study.features(T, base)
    assert f["peak"] == pytest.approx(2.0, abs=0.02)
    assert f["peak_T"] == pytest.approx(2.41, abs=0.01)
    assert f["arrival_T"] == pytest.approx(2.41, abs=0.01)
    spike = base.copy()
    spike[300] = 50.0  # one sample: the raw peak, hardly the windowed one
    g = study.features(T, spike)
    assert g["peak"] == 50.0 and g["peak_windowed"] < 2.0 + 50.0 / 2 and \
        g["peak_windowed"] == pytest.approx(study.windowed_peak(T, spike))
    assert study.windowed_peak(np.arange(4.0) * 0.01, np.array([1.0, 3.0, 5.0, 7.0])) == 6.0
    lo, hi = study.PLATEAU
    want = np.mean(1 + np.exp(-(T[(T >= lo) & (T <= hi)] - 2.4)))
    assert f["plateau"] == pytest.approx(want)
    exp = a["experiment"]  # Lobovsky's P1: the impact peak near T = 2.45
    assert exp["peak"] > 2.5 and 2.4 < exp["peak_T"] < 2.5 and math.isclose(
        exp["arrival_T"], 2.427, abs_tol=1e-9)


def test_the_data_file_holds_the_three_sensors():
    data = study.experiment()
    assert sorted(data) == ["P1", "P3", "P4"]
    for t, p in data.values():
        assert len(t) > 50 and (np.diff(t) >= 0).all() and t.max() < 7.0 and p.max() < 3.0


def test_a_restarted_run_continues_probes_csv(tmp_path):
    """A run stopped at a checkpoint and restarted: probes.csv holds each sample once."""
    out = tmp_path / "o"
    args = ["run", "dambreak-lobovsky", "--backend", "numpy", "--out", str(out)]
    assert main(args + ["--steps", "20", "--checkpoint-every", "20"]) == 0
    assert main(args + ["--steps", "40", "--restart", str(out / "checkpoint_00000020.npz")]) == 0
    steps = [int(r["step"]) for r in csv.DictReader((out / "probes.csv").open())]
    assert steps == [0, 10, 20, 30, 40]


def test_a_smaller_alpha_brings_the_front_and_the_water_to_the_wall_sooner(tmp_path):
    """The alpha sweep at H/dx 4: with alpha 0.02 in place of the scene's 0.1 the front and
    every probe's water arrive earlier; each run stops once they have; the page's table."""
    page = tmp_path / "SPH.md"
    page.write_text("# SPH\n")
    assert study.main(["--alpha-sweep", "0.02,0.1", "--resolution", "4", "--backend", "numpy",
                       "--end", "7", "--out", str(tmp_path), "--page", str(page),
                       "--kao-resolution", "5"]) == 0
    record = json.loads((tmp_path / "dambreak_front_alpha.json").read_text())
    runs = {r["visc_alpha"]: r for r in record["runs"]}
    assert sorted(runs) == [0.02, 0.1]
    low, high = runs[0.02], runs[0.1]
    assert low["front_at_wall_T"] < high["front_at_wall_T"] < 7.0
    for name in ("P1", "P2", "P3", "P4"):
        assert low["arrivals"][name] < high["arrivals"][name] < 7.0, name
    for r in runs.values():  # stopped at the last arrival (the front's or a probe's), not at 7
        assert r["last_T"] < max(r["front_at_wall_T"], *r["arrivals"].values()) + 0.1
    # nu = alpha h c0 / 8: five times smaller, Re five times larger
    assert high["nu_artificial"] == pytest.approx(5 * low["nu_artificial"])
    assert low["reynolds"] == pytest.approx(5 * high["reynolds"])
    assert record["experiment"]["P1"] == pytest.approx(2.427, abs=1e-3)
    text = page.read_text()
    assert study.ALPHA_BEGIN in text and study.ALPHA_END in text
    assert f"| 0.02 | 4 | {low['num_particles']} |" in text
    assert "| experiment | | | | | | 2.427 |  | 2.524 | 2.774 |" in text
    # the Koshizuka & Oka side: one row per alpha, the worst point signed
    kao = {k["visc_alpha"]: k for k in record["koshizuka_oka"]}
    assert sorted(kao) == [0.02, 0.1] and all(k["resolution"] == 5 for k in kao.values())
    for k in kao.values():
        assert k["passed"] == (abs(k["worst_rel_error"]) <= 0.10) and k["worst_T"] <= 2.5
        assert (f"| {k['visc_alpha']:g} | 5 | {k['num_particles']} | "
                f"{100 * k['worst_rel_error']:+.1f} % |") in text


def test_the_alpha_section_marks_a_run_that_ended_dry():
    runs = [{"resolution": 10, "visc_alpha": 0.1, "num_particles": 596, "nu_artificial": 0.0064,
             "reynolds": 80.0, "front_at_wall_T": None, "last_T": 0.3,
             "arrivals": {"P1": None, "P3": None}}]
    text = study.alpha_section({"command": "c", "machine": "m", "date": "d", "end_T": 0.3,
                                "runs": runs, "experiment": {"P1": 2.427, "P3": 2.524}})
    assert "| 0.1 | 10 | 596 | 6.40e-03 | 80 | > 0.30 | > 0.30 | > 0.30 |" in text


@pytest.mark.parametrize("words, says", [
    (["--alpha-sweep", "0.1,x"], "--alpha-sweep must be numbers"),
    (["--alpha-sweep", "0,0.1"], "--alpha-sweep must be numbers in (0, 10]"),
    (["--alpha-sweep", "0.1", "--resolution", "0,10"], "--resolution must be positive numbers"),
    (["--alpha-sweep", "0.1", "--resolution", "10,2.5"], "--resolution must be numbers"),
    (["--alpha-sweep", "0.1,20"], "--alpha-sweep must be numbers in (0, 10]"),
    (["--kao-resolution", "20"], "--kao-resolution goes with --alpha-sweep"),
])
def test_a_bad_alpha_sweep_is_refused(words, says, capsys):
    with pytest.raises(SystemExit) as stop:
        study.main(words + ["--backend", "numpy"])
    assert stop.value.code == 2 and says in capsys.readouterr().err
