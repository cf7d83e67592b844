"""scripts/largest_scene.py on the numpy backend with a cap that fakes a small card: the
search brackets the largest DEM and SPH scenes within the tolerance, the refusals are our
memory check's, and the page's section is written once, in place."""
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import largest_scene as ls
from bench_report import LARGEST_SCENE_HEADING

from particles import grid


def run(tmp_path, *extra):
    out, js = tmp_path / "PERFORMANCE.md", tmp_path / "figures" / "largest_scene.json"
    ls.main(["--backend", "numpy", "--out", str(out), "--json", str(js), *extra])
    return out, json.loads(js.read_text())


def test_the_cap_bounds_both_models_within_the_tolerance(tmp_path, capsys):
    cap = 0.05
    out, data = run(tmp_path, "--limit-gib", str(cap), "--steps", "0")
    assert data["meta"]["limit_gib"] == cap and data["meta"]["backend"] == "numpy"
    for model in ("dem", "sph"):
        res = data["models"][model]
        ok, bad = res["largest"], res["refused"]
        assert res["bound"] == "memory", res
        assert bad["error"].startswith("MemoryError") and "capped at 0.05 GiB" in bad["error"]
        assert ok["n"] < bad["n"] <= 1.06 * ok["n"]
        # the model's bytes fit the cap at the largest N (SPH's host-side setup counts
        # against the cap too, on the numpy backend)
        assert ok["n"] * ok["model_bytes_per_particle"] <= cap * 2 ** 30
        assert ok["held_per_particle"] >= ok["model_bytes_per_particle"] * 0.9
    dem = data["models"]["dem"]  # DEM holds nothing beyond its arrays: the cap is the bound
    assert dem["refused"]["n"] * dem["largest"]["model_bytes_per_particle"] + \
        dem["largest"]["num_cells"] * grid.BYTES_PER_CELL > cap * 2 ** 30 - 2 ** 20
    page = out.read_text()
    assert page.count(LARGEST_SCENE_HEADING) == 1
    assert f"{data['models']['dem']['largest']['n']:,}".replace(",", " ") in page
    assert "wrote" in capsys.readouterr().out


def test_each_size_is_stepped_and_the_section_replaced_in_place(tmp_path):
    out = tmp_path / "PERFORMANCE.md"
    out.write_text("# Performance\n\n## Before\n\nkept\n\n" + LARGEST_SCENE_HEADING +
                   "\n\nold numbers\n\n## After\n\nkept too\n")
    out, data = run(tmp_path, "--limit-gib", "0.003", "--steps", "1", "--start-dem", "4096",
                    "--start-sph", "20")
    for res in data["models"].values():
        ran = [p for p in res["probes"] if p["ok"]]
        assert ran and all(p["steps"] == 1 and p["steps_s"] >= 0 for p in ran)
        assert res["largest"]["n"] == max(p["n"] for p in ran)
    page = out.read_text()
    assert page.count(LARGEST_SCENE_HEADING) == 1 and "old numbers" not in page
    assert page.index("## Before") < page.index(LARGEST_SCENE_HEADING) < page.index("## After")
    assert "kept too" in page


def test_the_dem_block_fills_the_box_and_the_grid_wraps_past_256():
    small, big = ls.dem_scene(262144), ls.dem_scene(10 ** 9)
    assert (small["side"], small["grid"], small["radius"]) == (64, 64, 1 / 64)
    assert big["grid"] == 256 and big["side"] == 1000  # cells alias: the hash wraps
    assert big["side"] * 2 * big["radius"] == pytest.approx(2.0)
    for n in (1, 7, 8, 9, 999, 1000, 1001, 2 ** 30):
        s = ls.cube_side(n)
        assert s ** 3 >= n and (s == 1 or (s - 1) ** 3 < n)


def test_refusals_are_told_apart_from_errors():
    class OutOfMemoryError(MemoryError):  # cupy's is a MemoryError too
        pass
    assert ls.refusal(MemoryError("need 2 GiB")) == "memory"
    assert ls.refusal(OutOfMemoryError("out of memory allocating")) == "out of memory"
    try:
        grid.check_grid_size((8192, 4096, 1))
    except ValueError as exc:
        assert ls.refusal(exc) == "grid"
    assert ls.refusal(ValueError("spring must be >= 0")) is None
    assert ls.refusal(RuntimeError("illegal address")) is None


@pytest.mark.parametrize("bad", [["--models", "dem,foo"], ["--limit-gib", "0"],
                                 ["--steps", "-1"], ["--tolerance", "1.5"],
                                 ["--start-sph", "1"]])
def test_bad_arguments_exit_2_with_one_line(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        ls.parse_args(["--backend", "numpy", *bad])
    assert exc.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error: --" + bad[0].lstrip("-") in last


def test_the_cap_is_lifted_after_the_run(tmp_path):
    real = grid.available_memory
    run(tmp_path, "--limit-gib", "0.002", "--steps", "0", "--models", "dem")
    assert grid.available_memory is real
