"""The cases with exact solutions: the solutions themselves (particles/exact.py) against
their equations, the scenes (particles scenes, the counts), and short runs on the
reference backend against the exact answers (particles validate CASE); the error falls
with resolution where that is cheap (Poiseuille). GPU runs: tests/gpu/test_exact_gpu.py."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from particles import exact, validation
from particles.cli import main
from particles.models import sph
from particles.models.sph.cases import case_counts
from particles.scene import SceneError, builtin_names, builtin_text, cases, load_scene, parse_scene

RNG = np.random.default_rng(5)


def test_taylor_green_solves_the_navier_stokes_equations():
    """u_t + (u . grad) u = -grad p / rho + nu lap u and div u = 0, by central
    differences at random points and times."""
    nu, U, rho, e = 0.01, 1.3, 1000.0, 1e-5
    x, y = RNG.uniform(0, 1, 20), RNG.uniform(0, 1, 20)
    t = 0.37

    def vel(x, y, t):
        return np.array(exact.taylor_green_velocity(x, y, t, U, nu))

    def p(x, y):
        return exact.taylor_green_pressure(x, y, t, U, nu, rho)

    w = vel(x, y, t)
    dt = (vel(x, y, t + e) - vel(x, y, t - e)) / (2 * e)
    dx = (vel(x + e, y, t) - vel(x - e, y, t)) / (2 * e)
    dy = (vel(x, y + e, t) - vel(x, y - e, t)) / (2 * e)
    lap = (vel(x + e, y, t) + vel(x - e, y, t) + vel(x, y + e, t) + vel(x, y - e, t)
           - 4 * w) / e ** 2
    grad_p = np.array([(p(x + e, y) - p(x - e, y)) / (2 * e),
                       (p(x, y + e) - p(x, y - e)) / (2 * e)])
    residual = dt + w[0] * dx + w[1] * dy + grad_p / rho - nu * lap
    assert np.abs(residual).max() < 1e-4 * U * U
    assert np.abs(dx[0] + dy[1]).max() < 1e-6


@pytest.mark.parametrize("case", ["poiseuille", "couette"])
def test_the_channel_series_solve_the_diffusion_equation(case):
    """u_t = nu u_yy + F, u = 0 at t = 0 inside, the walls' velocities at all times, and
    the steady profile reached."""
    nu, L, F, U = 1e-6, 1e-3, 2e-4, 2.5e-5

    def u(y, t):
        return exact.poiseuille_velocity(y, t, F, nu, L) if case == "poiseuille" else \
            exact.couette_velocity(y, t, U, nu, L)

    y, t, e, ey = RNG.uniform(0.1 * L, 0.9 * L, 15), 0.05, 1e-5, 1e-6
    ut = (u(y, t + e) - u(y, t - e)) / (2 * e)
    uyy = (u(y + ey, t) - 2 * u(y, t) + u(y - ey, t)) / ey ** 2
    force = F if case == "poiseuille" else 0.0
    scale = F * L ** 2 / nu if case == "poiseuille" else U
    assert np.abs(ut - nu * uyy - force).max() < 1e-3 * scale * nu / L ** 2
    assert np.abs(u(y, 0.0)).max() < 1e-3 * scale
    walls = u(np.array([0.0, L]), 0.01)
    np.testing.assert_allclose(walls, [0.0, 0.0 if case == "poiseuille" else U], atol=1e-9 * scale)
    steady = F * y * (L - y) / (2 * nu) if case == "poiseuille" else U * y / L
    np.testing.assert_allclose(u(y, exact.channel_steady_time(nu, L, 1e-9)), steady,
                               rtol=1e-6, atol=1e-9 * scale)


def test_the_elliptical_drop_keeps_its_area_and_follows_its_ode():
    a, b, A = exact.elliptical_drop(0.0076, 100.0)
    assert a * b == pytest.approx(1.0, rel=1e-12)
    # the ODE's own invariant checks: A' = 0 at a = 1, so early on a ~ e^{-A0 t}
    a0, _, A0 = exact.elliptical_drop(1e-5, 100.0)
    assert a0 == pytest.approx(math.exp(-1e-3), rel=1e-8) and A0 == pytest.approx(100.0, rel=1e-6)
    # RK4 converges: 10x the steps changes the answer by less than 1e-10
    assert exact.elliptical_drop(0.0076, 100.0, steps=20000)[1] == pytest.approx(b, rel=1e-10)
    assert 1.9 < b < 2.0 and A < 100.0


def test_observed_orders():
    assert exact.observed_orders([10, 20, 40], [0.4, 0.1, 0.025]) == pytest.approx([2.0, 2.0])
    assert exact.observed_orders([10, 20], [0.1, 0.0]) == [None]


def test_the_exact_cases_are_scenes_with_their_counts():
    assert {"taylor-green", "poiseuille", "couette", "drop"} <= set(builtin_names())
    for name in ("taylor-green", "poiseuille", "couette", "drop"):
        scene = load_scene(name)
        parts = sph.build_particles(scene.sph)
        assert parts.n == scene.num_particles == sum(case_counts(scene.sph))
        assert scene.sph.case == name
    s = cases.taylor_green(16, reynolds=1000.0)
    assert s.laminar_nu == pytest.approx(1e-3) and s.dx == 1.0 / 16


def _run(case, resolution, t_end):
    return validation.validate_exact(case, resolution, backend="numpy",
                                     changes={"t_end": t_end}, samples=2)


def test_taylor_green_follows_the_exact_decay_early_on():
    r = _run("taylor-green", 16, 0.04)  # the fewest per side at h = 2 dx
    assert r["steps"] > 10
    assert r["errors"]["l2_velocity"] < 0.02
    assert r["errors"]["max_speed_decay"] < 0.05  # one particle's speed: noisier than L2
    assert r["errors"]["kinetic_energy_decay"] < 0.03


def test_eta_is_a_scene_key_that_sets_the_pair_terms_regularisation():
    """[sph] eta2 (eta^2 / h^2) reaches SimParams.sphEta2 = eta2 h^2; the default stays
    0.01 h^2 to the bit; a value outside (0, 1] is refused naming the key."""
    assert load_scene("poiseuille").sph.eta2_factor == 1e-4
    system = sph.SPHSystem(cases.poiseuille(20), backend="numpy")
    assert system.params.sphEta2 == np.float32(1e-4 * system.scene.h ** 2)
    dam = sph.SPHSystem(load_scene("dambreak").sph, backend="numpy")
    assert dam.scene.eta2_factor == 0.01
    assert dam.params.sphEta2 == np.float32(0.01 * dam.scene.h ** 2)
    text = builtin_text("poiseuille")
    for bad in ("0.0", "2.0", '"small"'):
        with pytest.raises(SceneError, match="eta2"):
            parse_scene(text.replace("eta2 = 1e-4", f"eta2 = {bad}"))


def test_poiseuille_error_is_small_and_falls_with_resolution():
    coarse, fine = _run("poiseuille", 16, 0.03), _run("poiseuille", 24, 0.03)
    assert coarse["errors"]["l2_steady"] < 0.03
    assert fine["errors"]["l2_steady"] < 0.8 * coarse["errors"]["l2_steady"]


def test_couette_follows_its_moving_wall():
    r = _run("couette", 12, 0.05)
    assert r["errors"]["l2_steady"] < 0.03
    # the layer next to the moving wall is dragged along, the one at the wall at rest not
    prof = r["history"][-1]["profile"]
    y, u = np.asarray(prof["y"]), np.asarray(prof["u"])
    assert u[y > 0.9e-3].mean() > 0.5 * 2.5e-5 > 10 * abs(u[y < 0.1e-3].mean())


def test_the_drop_stretches_as_the_ode_says():
    r = _run("drop", 6, 0.0015)
    assert r["history"][-1]["b"] > 1.1  # it did stretch
    assert r["errors"]["semi_major"] < 0.01 and r["errors"]["semi_minor"] < 0.01


def test_validate_cli_reports_errors_orders_and_json(tmp_path, capsys, monkeypatch):
    drop = cases.SCENES["drop"]
    monkeypatch.setitem(cases.SCENES, "drop", lambda r: drop(r).replace(t_end=0.001))
    out = tmp_path / "drop.json"
    code = main(["validate", "drop", "--resolution", "5,6", "--backend", "numpy", "--quiet",
                 "--json", str(out)])
    text = capsys.readouterr().out
    assert "observed order of semi_major" in text and "validation drop" in text
    data = json.loads(out.read_text())
    assert data["summary"]["resolutions"] == [5, 6] and code in (0, 1)
    assert code == (0 if data["runs"][-1]["passed"] else 1)
    main(["validate", "drop", "--resolution", "5", "--backend", "numpy", "--quiet"])
    assert "observed orders: none (one resolution" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["hydrostatic", "dambreak", *validation.EXACT_CASES])
def test_validate_runs_the_scene_s_own_resolution_by_default(case, monkeypatch, capsys):
    scene = load_scene(case).sph
    seen = []

    def fake_run(resolution, **kwargs):
        seen.append(resolution)
        raise SystemExit  # the resolution asked for is all this test reads

    name = {"hydrostatic": "validate_hydrostatic", "dambreak": "validate_dambreak"}
    if case in name:
        monkeypatch.setattr(validation, name[case], fake_run)
    else:
        monkeypatch.setattr(validation, "validate_exact", lambda c, r, **kw: fake_run(r))
    with pytest.raises(SystemExit):
        main(["validate", case, "--backend", "numpy", "--quiet"])
    assert seen == [cases.default_resolution(case)]
    assert cases.SCENES[case](seen[0]) == scene  # the file's scene, as `particles scenes` lists
    with pytest.raises(SystemExit):
        main(["validate", "--help"])
    assert f"{cases.default_resolution('taylor-green')} for taylor-green" in \
        " ".join(capsys.readouterr().out.split())
    with pytest.raises(ValueError, match="case must be one of"):
        cases.default_resolution("thesis-tank")


def test_validate_runs_a_step_past_the_limit_when_asked_and_stops_it(tmp_path, capsys):
    limit = validation.exact_scene("taylor-green", 16).stable_dt()
    argv = ["validate", "taylor-green", "--resolution", "16", "--backend", "numpy", "--quiet",
            "--dt", repr(10 * limit), "--allow-unstable-dt"]
    with np.errstate(all="ignore"):  # the reference's overflow on the way to the stop
        assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "SPH run diverged at step" in err and "particle" in err


def test_the_study_report_rebuilds_its_section_from_the_json(tmp_path, monkeypatch):
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "scripts" / "exact_study.py"
    spec = importlib.util.spec_from_file_location("exact_study", path)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    page = tmp_path / "ACCURACY.md"
    page.write_text("# Speed against accuracy\n\nbefore\n")
    monkeypatch.setattr(study, "FIGURES", tmp_path)
    monkeypatch.setattr(study, "PAGE", page)
    study.write_report()
    assert "Not measured yet" in page.read_text() and "before" in page.read_text()
    runs = [{"case": "drop", "resolution": r, "errors": {"semi_major": e, "semi_minor": e},
             "num_particles": 10 * r, "run_seconds": 0.1 * r, "passed": e < 0.01}
            for r, e in ((10, 0.04), (20, 0.01), (40, 0.0025))]
    record = {"command": "c", "machine": "m", "date": "d",
              "rows": [{"case": "drop", "runs": runs,
                        "summary": validation.exact_summary(runs)}]}
    (tmp_path / "exact_cases.json").write_text(json.dumps(record))
    study.write_report()
    text = page.read_text()
    assert text.count(study.BEGIN) == 1 and "| drop | semi_major | 10, 20, 40 |" in text
    assert "2.00, 2.00 | met |" in text and (tmp_path / "exact_front.png").exists()
    # the CPU reference's record goes to its own page, never beside the GPU's numbers
    cpu_page = tmp_path / "ACCURACY_CPU.md"
    cpu_page.write_text("# CPU preview\n")
    monkeypatch.setattr(study, "CPU_PAGE", cpu_page)
    assert study.main(["--report"]) == 0
    assert not cpu_page.read_text().count(study.BEGIN)  # nothing measured there yet
    record["rows"][0]["runs"] = runs[:2]
    record["rows"][0]["summary"] = validation.exact_summary(runs[:2])
    (tmp_path / "exact_cases_numpy.json").write_text(json.dumps(record))
    assert study.main(["--report"]) == 0
    cpu = cpu_page.read_text()
    assert cpu.startswith("# CPU preview") and "**CPU run** (numpy reference)" in cpu
    assert "| drop | semi_major | 10, 20 |" in cpu and "figures/exact_front_numpy.png" in cpu
    assert page.read_text() == text and (tmp_path / "exact_front_numpy.png").exists()


def test_the_study_takes_a_case_s_resolutions(monkeypatch, capsys):
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "scripts" / "exact_study.py"
    spec = importlib.util.spec_from_file_location("exact_study", path)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study._parse_resolutions(["taylor-green=16,32", "poiseuille=20"]) == {
        "taylor-green": [16, 32], "poiseuille": [20]}
    assert study._resolutions("couette", (20, 40, 80), 0.5, {"drop": [5]}) == [11, 20, 40]
    for bad, said in (("tg=16", "CASE one of taylor-green"), ("drop=a,b", "whole numbers"),
                      ("drop", "CASE one of"), ("drop=0", "whole numbers")):
        with pytest.raises(SystemExit):
            study.main(["--part", "cases", "--resolutions", bad])
        assert said in capsys.readouterr().err
    with pytest.raises(SystemExit):
        study.main(["--part", "cases", "--resolutions", "drop=5", "--resolutions", "drop=6"])
    assert "drop given twice" in capsys.readouterr().err
    ran = []
    monkeypatch.setattr(study, "_run", lambda case, r, backend, changes=None, samples=4:
                        ran.append((case, r)) or {"case": case, "resolution": r,
                                                  "stopped": "ValueError: not run"})
    study.part_cases("numpy", 1.0, chosen={"drop": [7, 14]})
    capsys.readouterr()
    assert ("drop", 7) in ran and ("drop", 14) in ran and ("drop", 20) not in ran
    assert ("couette", 20) in ran


def test_the_study_reruns_chosen_rows_into_its_json(tmp_path, monkeypatch, capsys):
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "scripts" / "exact_study.py"
    spec = importlib.util.spec_from_file_location("exact_study", path)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    for part, bad, said in (("choices", "poiseuille:lucky", "poiseuille's choices"),
                            ("choices", "drop", "the part choices has the cases"),
                            ("cases", "drop:lucy", "give the case alone"),
                            ("extremes", "taylor-green", "not 'extremes'")):
        with pytest.raises(SystemExit):
            study.main(["--part", part, "--only", bad])
        assert said in capsys.readouterr().err
    ran = []

    def fake_run(case, r, backend, changes=None, samples=4):
        ran.append((case, r, dict(changes or {})))
        return {"case": case, "resolution": r, "errors": {"l2_steady": 1.0 / r},
                "num_particles": r, "run_seconds": 0.01, "passed": True}

    monkeypatch.setattr(study, "_run", fake_run)
    out = tmp_path / "exact_choices_numpy.json"
    old_rows = [{"case": c, "variant": v, "runs": [], "summary": None, "old": True}
                for c, v in (("taylor-green", "default"), ("poiseuille", "default"),
                             ("poiseuille", "mixed"), ("poiseuille", "preset fast"))]
    out.write_text(json.dumps({"command": "first", "machine": "m", "date": "d",
                               "partial": True, "rows": old_rows}))
    argv = ["--part", "choices", "--backend", "numpy", "--out", str(out),
            "--resolutions", "poiseuille=20,40", "--only", "poiseuille:mixed",
            "--only", "poiseuille:verlet", "--only", "poiseuille:preset balanced"]
    assert study.main(argv) == 0
    assert [(c, r) for c, r, _ in ran] == [("poiseuille", 20), ("poiseuille", 40),
                                           ("poiseuille", 20), ("poiseuille", 40),
                                           ("poiseuille", 40)]
    assert ran[0][2] == {"integrator": "verlet"} and ran[2][2] == {"precision": "mixed"}
    assert ran[-1][2]["integrator"] == "verlet"  # the balanced preset
    record = json.loads(out.read_text())
    assert [(r["case"], r["variant"], "old" in r) for r in record["rows"]] == [
        ("taylor-green", "default", True), ("poiseuille", "default", True),
        ("poiseuille", "verlet", False), ("poiseuille", "mixed", False),
        ("poiseuille", "preset fast", True), ("poiseuille", "preset balanced", False)]
    assert record["earlier"][0]["command"] == "first" and "--only" in record["command"]
    # the report names both runs, the first as stopped before its end
    monkeypatch.setattr(study, "FIGURES", tmp_path)
    text = study.report("numpy")
    assert "`first`: m, d. Stopped before its end" in text and "poiseuille:mixed" in text


def test_the_report_puts_each_preset_against_the_front_and_balanced():
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "scripts" / "exact_study.py"
    spec = importlib.util.spec_from_file_location("exact_study", path)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)

    def row(variant, *runs):
        return {"case": "poiseuille", "variant": variant, "summary": None,
                "runs": [{"resolution": r, "run_seconds": t, "errors": {"l2_steady": e}}
                         for r, t, e in runs]}
    rows = [row("default", (20, 10.0, 0.01), (40, 100.0, 0.002)),
            row("lucy", (20, 5.0, 0.02), (40, 50.0, 0.004)),
            row("preset fast", (20, 4.0, 0.03)), row("preset balanced", (40, 60.0, 0.003)),
            row("preset accurate", (80, 900.0, 0.005))]
    assert "| poiseuille | accurate | | | | | not measured |" in \
        "\n".join(study._preset_lines(rows[:-1]))
    text = "\n".join(study._preset_lines(rows))
    assert "| poiseuille | fast | 20 | 0.03 | 4 | 10x the error in 0.067x the time | " \
           "on the front |" in text
    assert "| poiseuille | balanced | 40 | 0.003 | 60 | n/a | on the front |" in text
    assert "| poiseuille | accurate | 80 | 0.005 | 900 | 1.7x the error in 15x the time | " \
           "off: default at 40 has error 0.002 in 100 s |" in text
