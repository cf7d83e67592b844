"""scripts/bench.py and scripts/bench_report.py on the CPU: the report's tables from fake
timings, the native driver's lines, the arguments, and a whole run on the numpy backend with
small cases (each in its own process; a stand-in native binary, one failing)."""
import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))  # as when a script there runs

import bench
import bench_report as report

from particles import perf


def dem_variant(name, ms, n, cells=64 ** 3, fused=False, sort="radix"):
    model = bench._relabel_sort(perf.dem_bytes(n, cells, 18, 1000, fused, sort), sort)
    kernels = {k: ms / (2 * len(model)) for k in model}
    return {"variant": name, "ms_median": ms, "ms_mean": ms, "steps": 100, "bytes": model,
            "kernels_ms": kernels, "kernel_steps": 20, "array_bytes": n * 80 + cells * 8,
            "pool_bytes": n * 81 + cells * 8, "occupied": 1000}


def fake_data(native_ms=1.0):
    n = 16384
    dem = {"name": "dem-16k", "kind": "dem", "n": n, "grid": 64, "radius": 1 / 64,
           "num_cells": 64 ** 3, "key_bits": 18, "init_checksum": 7,
           "variants": [dem_variant("launches", 0.8, n),
                        dem_variant("graph", 0.4, n),
                        dem_variant("graph+fused", 0.3, n, fused=True),
                        dem_variant("graph+fused+cupy-sort", 0.35, n, fused=True, sort="cupy"),
                        ],
           "native": {"ms_median": native_ms, "steps": 100, "init_checksum": 7,
                      "command": "particles_native 16384 64 0.015625 100 10 5.0 20",
                      "kernels_ms": {"setParameters": 0.01, "integrateSystem": 0.05,
                                     "calcHash": 0.02, "sortParticles": 0.3,
                                     "reorderDataAndFindCellStart": 0.05, "collide": 0.2}}}
    big = {"name": "dem-2m", "kind": "dem", "n": 2 ** 21, "grid": 128, "radius": 1 / 128,
           "num_cells": 128 ** 3, "key_bits": 21,
           "variants": [{"variant": "launches", "error": "CUDARuntimeError: out of memory\n..."}],
           "native": {"error": "exit 1: no device"}}
    sph_model = perf.sph_bytes(1000, 100, 4096, 12, occupied=400)
    sph = {"name": "sph-1m", "kind": "sph", "resolution": 20, "n": 1100, "n_fluid": 1000,
           "n_wall": 100, "sides": [64, 64, 1], "num_cells": 4096, "key_bits": 12,
           "array_bytes": 1100 * 196, "pool_bytes": None, "model_bytes_per_particle": 196,
           "variants": [{"variant": "cfl-dt-kernel", "ms_median": 0.11, "steps": 50,
                         "bytes": sph_model, "kernels_ms": {k: 0.01 for k in sph_model},
                         "kernel_steps": 5},
                        {"variant": "fixed-dt", "error": "skipped: 0.5 s of the case's budget"}]}
    return {"meta": {"device": "Fake GPU", "date": "2026-12-15 00:00 UTC",
                     "command": "python3 scripts/bench.py", "commit": "abc", "seconds": 210,
                     "elapsed_s": 200.0, "backend": "cuda", "native": ".native/particles_native"},
            "bandwidth": {"bandwidth": 3e12, "method": "copy", "bytes_copied": 2 ** 30,
                          "repeats": 20, "ms": 0.7},
            "cases": [dem, big, sph]}


def test_the_speed_table_puts_ours_over_native_last():
    rows = report.speed_rows(fake_data(native_ms=1.2))
    graph_fused = next(r for r in rows if r[0] == "dem-16k" and r[2] == "graph+fused")
    assert graph_fused[3] == "0.3000" and graph_fused[-2] == "1.2000"
    assert graph_fused[-1] == "4.00x"
    n = 16384
    assert graph_fused[4] == f"{n / 0.3e-3 / 1e6:.1f}"
    floor = perf.floor_ms(sum(perf.dem_bytes(n, 64 ** 3, 18, 1000, True).values()), 3e12)
    assert graph_fused[5] == f"{floor:.4f}" and graph_fused[6] == f"{0.3 / floor:.1f}"
    failed = next(r for r in rows if r[0] == "dem-2m")
    assert failed[3].startswith("failed: CUDARuntimeError: out of memory")


def test_the_best_variant_and_the_targets():
    data = fake_data(native_ms=0.5)
    assert report.best_variant(data["cases"][0])["variant"] == "graph+fused"
    lines = report.target_lines(data)
    assert any("dem-16k: 1.67x the native" in ln and "missed by 1.20x" in ln for ln in lines)
    assert any("dem-2m: not measured" in ln for ln in lines)
    assert any("sph-1m" in ln and "target 3x" in ln for ln in lines)
    met = report.target_lines(fake_data(native_ms=0.9))
    assert any("dem-16k: 3.00x" in ln and ln.endswith(": met") for ln in met)


def test_the_fast_mode_has_targets_of_its_own_and_is_not_the_exact_best():
    data = fake_data(native_ms=1.0)
    n = 2 ** 18
    case = dict(data["cases"][0], name="dem-256k", n=n)
    case["variants"] = [dem_variant("graph+fused", 0.8, n, fused=True),
                        dem_variant("graph+fused+fast", 0.4, n, fused=True, sort="counting")]
    data["cases"][0] = case
    assert report.best_variant(case)["variant"] == "graph+fused"
    assert report.best_variant(case, fast=True)["variant"] == "graph+fused+fast"
    lines = report.target_lines(data)
    assert any(ln.startswith("- dem-256k: 1.25x the native") and "graph+fused)" in ln
               for ln in lines)
    assert any(ln.startswith("- dem-256k fast: 2.50x the native") and ln.endswith(": met")
               for ln in lines)


def test_sorts_compare_the_graph_fused_variants():
    """A row per case: each sort's kernel and step ms, "-" for a sort not timed."""
    data = fake_data()
    rows = report.sort_rows(data)
    assert rows == [["dem-16k", "16384", "18", f"{0.3 / 8:.4f}", "-", f"{0.35 / 8:.4f}",
                     "0.3000", "-", "0.3500", "radix"]]
    n = 16384
    data["cases"][0]["variants"].append(
        dem_variant("graph+fused+onesweep-sort", 0.25, n, fused=True, sort="onesweep"))
    rows = report.sort_rows(data)
    onesweep_sort_ms = 0.25 / (2 * len(data["cases"][0]["variants"][-1]["bytes"]))
    assert rows == [["dem-16k", "16384", "18", f"{0.3 / 8:.4f}", f"{onesweep_sort_ms:.4f}",
                     f"{0.35 / 8:.4f}", "0.3000", "0.2500", "0.3500", "onesweep"]]
    assert any(ln.startswith("sort dem-16k: radix") and ln.endswith("onesweep fastest")
               for ln in report.summary_lines(data))


def test_kernel_table_has_the_native_wrappers_beside_our_kernels():
    data = fake_data()
    table = report.kernel_table(data["cases"][0], 3e12)
    lines = table.splitlines()
    assert lines[0].startswith("| kernel | bytes | B/particle | floor ms | launches ms |")
    assert lines[0].endswith("native ms |")
    row = {ln.split("|")[1].strip(): ln for ln in lines[2:]}
    assert "0.0500" in row["integrateD"]  # native integrateSystem beside integrateD
    assert "0.3000" in row["sort (native: thrust::sort_by_key)"]
    assert set(row) >= {"integrateAndHashD", "sort (radix)", "sort (cupy)", "sum of kernels",
                        "step (median)", "floor of the step",
                        "setParameters (native: cudaMemcpyToSymbol)"}


def test_sph_against_dem_per_particle():
    rows = report.sph_rows(fake_data())
    (row,) = rows
    per_sph = 0.11 / 1100
    per_dem = 0.3 / 16384
    assert row[0] == "sph-1m" and row[2] == "cfl-dt-kernel"
    assert row[-1] == f"{per_sph / per_dem:.2f}x" and "(N = 16384)" in row[-2]


def test_the_whole_page_renders_and_survives_holes():
    data = fake_data()
    page = report.render_markdown(data)
    for heading in ("# Performance", "## Steps: ours against the native sample",
                    "## Sorts:", "## SPH dam break against DEM", "## Targets",
                    "## Kernels", "## Memory", "## The bytes model"):
        assert heading in page
    assert "- card: Fake GPU" in page and "3000.0 GB/s" in page
    assert "initial state the same as ours" in page
    data["cases"].append({"name": "dem-16m", "kind": "dem", "error": "timed out", "variants": []})
    data["bandwidth"] = {"bandwidth": float("nan"), "method": "failed", "bytes_copied": 0,
                         "repeats": 0, "ms": float("nan")}
    page = report.render_markdown(data)
    assert "## Kernels" in page and "timed out" in page
    lines = report.summary_lines(data)
    assert lines[0].startswith("== bench summary: Fake GPU")
    assert any(ln.startswith("dem-16m") and "FAILED" in ln for ln in lines)


def test_parse_native_lines():
    text = ("some noise\n"
            "native n=16384 grid=64 radius=0.015625 steps=300 warmup=10 ms_median=0.123456 "
            "ms_mean=0.13 ms_min=0.1 ms_max=0.2 init_checksum=124907836834526317 cudart=13000 "
            "thrust=300100 device=NVIDIA_H100_80GB_HBM3\n"
            "native_kernels n=16384 setParameters=0.010000 integrateSystem=0.020000 "
            "calcHash=0.005 sortParticles=0.1 reorderDataAndFindCellStart=0.03 collide=0.05 "
            "steps=20\n")
    out = bench.parse_native(text)
    assert out["ms_median"] == pytest.approx(0.123456) and out["steps"] == 300
    # exact: the 16M case's checksum is past 2^53, where a float would round it
    assert out["init_checksum"] == 124907836834526317 and isinstance(out["init_checksum"], int)
    assert out["device"] == "NVIDIA_H100_80GB_HBM3"
    assert out["kernels_ms"]["sortParticles"] == pytest.approx(0.1)
    assert out["radius"] == pytest.approx(1 / 64)


def test_init_checksum_is_the_sum_of_the_position_words():
    import numpy as np

    from particles.models.dem import grid_positions
    pos = grid_positions(16384, 1 / 64)
    # the value the native driver prints for `16384 64 0.015625 0` (C library rand, glibc)
    assert int(pos.view(np.uint32).sum(dtype=np.uint64)) == 174997851493649


FAKE_NATIVE = """#!/bin/sh
echo "native n=$1 grid=$2 radius=$3 steps=$4 warmup=$5 ms_median=9.5 ms_mean=9.6 ms_min=9 \
ms_max=10 init_checksum=1 cudart=13000 thrust=300100 device=Fake"
echo "native_kernels n=$1 setParameters=0.01 integrateSystem=1 calcHash=1 sortParticles=1 \
reorderDataAndFindCellStart=1 collide=1 steps=$7"
"""


def test_the_arguments():
    args = bench.parse_args(["--backend", "numpy", "--cases", "dem-test", "--seconds", "30"])
    assert (args.backend, args.cases, args.seconds, args.native, args.one) == \
        ("numpy", "dem-test", 30.0, None, None)
    assert Path(args.out) == ROOT / "docs" / "PERFORMANCE.md"
    assert args.argv == ["--backend", "numpy", "--cases", "dem-test", "--seconds", "30"]
    with pytest.raises(SystemExit):
        bench.parse_args(["--backend", "opencl"])
    args = bench.parse_args(["--cases", "dem-nope", "--backend", "numpy"])
    with pytest.raises(SystemExit, match="unknown case 'dem-nope'"):
        bench.run_all(args)


@pytest.mark.parametrize("native_ok", [True, False])
def test_a_whole_run_on_the_numpy_backend(tmp_path, capsys, native_ok):
    native = tmp_path / "native"
    native.write_text(FAKE_NATIVE if native_ok else "#!/bin/sh\necho no device >&2\nexit 1\n")
    native.chmod(0o755)
    out = tmp_path / "PERF.md"
    args = bench.parse_args(["--backend", "numpy", "--cases", "dem-test,sph-test", "--seconds",
                             "60", "--native", str(native), "--out", str(out)])
    written = []
    data = bench.run_all(args, written.append)  # each case in a child process
    assert len(written) == 2 and "bench: dem-test done" in capsys.readouterr().out
    json_path = bench.write_outputs(out, data)
    assert json_path == out.with_suffix(".json")
    assert json.loads(json_path.read_text()) == json.loads(json.dumps(data))
    dem, sph = data["cases"]
    assert [v["variant"] for v in dem["variants"]] == [v for v, _ in bench.DEM_VARIANTS]
    assert all("ms_median" in v and v["finite"] for v in dem["variants"])
    steps = {v["steps"] for v in dem["variants"]}
    assert len(steps) == 1  # every variant ran as many steps as the first
    assert set(dem["variants"][2]["kernels_ms"]) == {"integrateAndHashD", "sort (radix)",
                                                     "reorderDataAndFindCellStartD", "collideD"}
    by = {v["variant"]: v for v in dem["variants"]}
    fused = by["graph+fused+onesweep-sort+fused-reorder"]
    assert fused["options"]["fuse_reorder"] and not by["graph+fused+onesweep-sort"][
        "options"]["fuse_reorder"]
    assert set(fused["kernels_ms"]) == set(fused["bytes"]) == {
        "integrateAndHashD", "sort (onesweep+reorder)", "findCellStartD", "collideD"}
    assert sph["n"] == sph["n_fluid"] + sph["n_wall"]
    assert all("ms_median" in v for v in sph["variants"])
    assert "collideSPHD" in sph["variants"][0]["kernels_ms"]
    page = out.read_text()
    assert page == report.render_markdown(data)
    if native_ok:
        assert dem["native"]["ms_median"] == 9.5 and dem["native"]["steps"] == steps.pop()
        assert "| dem-test | 4096 | launches |" in page
    else:
        assert "error" in dem["native"] and "native sample not measured" in page
    assert math.isfinite(data["bandwidth"]["bandwidth"])
    lines = report.summary_lines(data)
    assert (lines[0].startswith("== bench summary")
            and any(ln.startswith("dem-test") for ln in lines))


def test_one_case_in_this_process_keeps_what_each_variant_measured(tmp_path):
    """What a child does with --one: one case, its result saved after each variant."""
    saved = []
    result = bench.run_one("sph-test", "numpy", 30.0, save=lambda r: saved.append(json.dumps(r)))
    assert result["name"] == "sph-test" and result["n"] == result["n_fluid"] + result["n_wall"]
    assert [v["variant"] for v in result["variants"]] == bench.SPH_VARIANTS
    assert len(saved) == len(bench.SPH_VARIANTS)
    listed = result["variants"][bench.SPH_VARIANTS.index("symplectic-fast-list")]
    assert "error" not in listed and listed["list_builds"] >= 1 and listed["list_entries"] > 0
    assert "sphListDisplacementD" in listed["kernels_ms"] and "cellSort" not in listed["bytes"]
    assert json.loads(saved[-1])["variants"] == json.loads(json.dumps(result["variants"]))
    args = bench.parse_args(["--one", "no-such-case", "--backend", "numpy",
                             "--json-out", str(tmp_path / "r.json")])
    assert bench.run_child(args) == 0  # a failure is the parent's to report
    failed = json.loads((tmp_path / "r.json").read_text())
    assert failed["name"] == "no-such-case" and failed["error"].startswith("KeyError")


def test_the_sph_steps_section_sets_each_version_beside_the_other():
    from bench_report import sph_steps_section
    steps = {"labels": ["before", "after"], "text": "The dam break.", "card": "card",
             "date": "today", "repeats": 2, "steps": 300,
             "commands": {"before": "python3 scripts/bench_sph.py ...", "after": "..."},
             "rows": [{"label": "before", "resolution": 100, "particles": 22736,
                       "ms_per_step": v} for v in (0.70, 0.72)] +
                     [{"label": "after", "resolution": 100, "particles": 22736,
                       "ms_per_step": v} for v in (0.20, 0.22)]}
    text = "\n".join(sph_steps_section(steps))
    assert "## SPH steps at small N" in text and "The dam break." in text
    assert "| 22 736 | 100 | 0.7100 | 0.2100 | 3.38x |" in text
    assert "- before: `python3 scripts/bench_sph.py ...`" in text


def test_the_page_keeps_the_largest_scene_section(tmp_path):
    from bench_report import LARGEST_SCENE_HEADING
    largest = {"meta": {"backend": "cuda", "steps": 3, "tolerance": 0.05, "limit_gib": None,
                        "device": "Fake GPU", "date": "today", "commit": "abc",
                        "command": "python3 scripts/largest_scene.py",
                        "device_free_bytes": 80 * 2 ** 30},
               "models": {
                   "dem": {"bound": "memory", "largest": {
                       "n": 700_000_000, "size": 700_000_000, "side": 888, "grid": 256,
                       "num_cells": 256 ** 3, "model_bytes_per_particle": 96,
                       "model_bytes_per_cell": 8, "held_per_particle": 97.5,
                       "device_per_particle": 99.0},
                       "refused": {"n": 730_000_000, "size": 730_000_000,
                                   "error": "MemoryError: 730000000 particles need ..."}},
                   "sph": {"bound": "grid", "largest": {
                       "n": 16_000_000, "size": 2800, "grid": [8192, 2048, 1],
                       "num_cells": 2 ** 24, "model_bytes_per_particle": 217,
                       "model_bytes_per_cell": 8, "held_per_particle": 230.0},
                       "refused": {"n": None, "size": 2900,
                                   "error": "ValueError: needs a grid of ... cells"}}}}
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "largest_scene.json").write_text(json.dumps(largest))
    out = tmp_path / "PERFORMANCE.md"
    bench.write_outputs(out, fake_data())
    page = out.read_text()
    assert page.count(LARGEST_SCENE_HEADING) == 1
    assert "| dem | block, radius 1/888, grid 256^3 | 700 000 000 | 730 000 000 |" in page
    assert "| sph | dam break 2D, resolution 2800, grid 8192x2048 | 16 000 000 | - |" in page
    # SPH stops at the grid: what memory alone would hold is a projection, said so
    fit = (80 * 2 ** 30 - 2 ** 24 * 8) // 217
    assert f"about {fit:,}".replace(",", " ") + " particles" in page and "not run" in page
