"""The seed thesis's static case (Table 3-4) on the reference backend, and its CLI."""
from __future__ import annotations

import json

import pytest

from particles import cli, validation
from particles.models import sph
from particles.scene import cases


@pytest.fixture(scope="module")
def result():
    return validation.validate_thesis("numpy")


def test_all_ten_levels_and_masses(result):
    levels = result["levels"]
    assert len(levels) == 10
    for lvl, (z, p, rho, m) in zip(levels, validation.THESIS_TABLE):
        assert round(lvl["mass_kg"], 3) == m
        assert lvl["depth_m"] == pytest.approx(z, abs=5e-4)
        assert lvl["density_theory"] == pytest.approx(rho, abs=5e-4)
        assert lvl["pressure_theory"] == pytest.approx(p, abs=0.5)
        for key in ("depth_m", "mass_kg", "density_theory", "density", "pressure_theory",
                    "pressure"):
            assert isinstance(lvl[key], float)


def test_level_4(result):
    l4 = result["levels"][3]
    assert l4["depth_m"] == pytest.approx(0.778, abs=5e-4)
    assert abs(l4["density"] - 1000.762) <= 0.02
    assert abs(l4["pressure"] - 7622.2) <= 0.02 * 7622.2
    # the uncorrected sum is 1.45 % high: the lattice kernel sum of Lucy at h = 2 dx
    assert l4["density_uncorrected"] == pytest.approx(1000.762 * 1.01452, rel=2e-4)


def test_every_particle_with_support_inside(result):
    assert result["interior_particles"] == 216  # the central 6 x 6 x 6
    assert result["interior_max_density_error"] <= 0.02
    assert result["interior_max_pressure_rel_error"] <= 0.02
    assert result["passed"]


def test_thesis_constants():
    s = cases.thesis_tank()
    assert s.dx == pytest.approx(2.0 / 9.0)
    assert s.h == pytest.approx(4.0 / 9.0)
    assert s.c0 == 100.0 and s.gamma_w == 9800.0 and s.rest_density == 1000.0
    assert sph.build_particles(s).n == 1000


def test_cli_writes_json_and_plot(tmp_path, capsys):
    js, png = tmp_path / "t.json", tmp_path / "t.png"
    rc = cli.main(["validate", "thesis", "--backend", "numpy", "--json", str(js),
                   "--plot", str(png)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "262.365" in out and "73763.51" in out and "1000.762" in out
    data = json.loads(js.read_text())
    assert len(data["levels"]) == 10 and data["passed"]
    assert png.stat().st_size > 1000


def test_cli_rejects_resolution_for_thesis(capsys):
    assert cli.main(["validate", "thesis", "--backend", "numpy", "--resolution", "20"]) == 2
    assert "--resolution" in capsys.readouterr().err


def test_cli_replots_from_json(tmp_path, capsys):
    js, png = tmp_path / "t.json", tmp_path / "again.png"
    assert cli.main(["validate", "thesis", "--backend", "numpy", "--json", str(js)]) == 0
    capsys.readouterr()
    assert cli.main(["validate", "thesis", "--from-json", str(js), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "1000.762" in out and "from" in out
    assert png.stat().st_size > 1000
    assert cli.main(["validate", "dambreak", "--from-json", str(js)]) == 2
