"""scripts/accuracy_study.py on the NumPy reference at toy sizes (no timings checked): its
arguments, the sweep (every point run or listed), the outputs with the front and the preset
verdicts, the summary, and the page rewritten from a saved JSON."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _study():
    spec = importlib.util.spec_from_file_location("accuracy_study",
                                                  ROOT / "scripts" / "accuracy_study.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


SMALL = ["--backend", "numpy", "--levels", "4,5", "--time-scale", "0.02"]


def test_the_arguments():
    study = _study()
    args = study.parse_args([])
    assert (args.backend, args.seconds, args.out, args.levels, args.time_scale,
            args.from_json) == ("auto", 300.0, "docs", [10, 20, 40, 80], 1.0, None)
    args = study.parse_args(SMALL + ["--seconds", "60", "--out", "x"])
    assert args.levels == [4, 5] and args.seconds == 60.0 and args.argv[-2:] == ["--out", "x"]


def test_the_study_runs_small_and_writes_its_table(tmp_path, capsys):
    study = _study()
    args = study.parse_args(SMALL + ["--seconds", "60", "--out", str(tmp_path)])
    measured, meta = study.run_study(args)
    assert meta["finished"] and meta["command"].endswith(" ".join(args.argv))
    data = json.loads((tmp_path / "figures" / "accuracy_numpy.json").read_text())
    assert [p["status"] for p in data["points"]] == [p.status for p in measured]
    points = data["points"]
    assert {p["case"] for p in points} == {"hydrostatic", "dambreak"}
    ok = [p for p in points if p["status"] == "ok"]
    assert len(ok) >= 20 and all(p["error"] >= 0 and p["cost_s_per_simulated_s"] > 0 for p in ok)
    assert {p["precision"] for p in ok} == {"float32", "mixed", "float64"}  # float64 is built
    assert all(data["pareto"][case] for case in ("hydrostatic", "dambreak"))
    assert len(data["preset_verdicts"]) == 6
    doc = (tmp_path / "ACCURACY.md").read_text()
    assert "numpy (CPU reference)" in doc and "**F**" in doc and "## Quality presets" in doc
    lines = study.summary_lines(measured, meta, tmp_path)
    assert lines[0] == "== accuracy study summary" and sum("preset " in ln for ln in lines) == 6
    assert lines[-1].endswith(str(tmp_path / "ACCURACY.md"))
    capsys.readouterr()
    # the JSON replotted elsewhere (e.g. where matplotlib is) gives the same table
    # and keeps the exact cases' section (scripts/exact_study.py's) of the page it rewrites
    again = tmp_path / "again"
    again.mkdir()
    exact = f"{study.studies.EXACT_BEGIN}\n## Exact cases\n\nkept\n{study.studies.EXACT_END}"
    (again / "ACCURACY.md").write_text("# old page\n\n" + exact + "\n")
    assert study.replot(study.parse_args(["--from-json", str(tmp_path / "figures" /
                                                             "accuracy_numpy.json"),
                                          "--out", str(again)])) == 0
    assert "preset fast" in capsys.readouterr().out
    text = (again / "ACCURACY.md").read_text()
    assert "# old page" not in text and text.endswith("\n\n" + exact + "\n")
    assert text[:-len(exact) - 1].rstrip("\n").split("\n")[4:] == doc.rstrip("\n").split("\n")[4:]


def test_the_summary_names_the_fronts_and_the_presets():
    study = _study()
    P = study.Point
    fast = P("hydrostatic", 10, "wendland", "continuity", "symplectic", 0.4, "float32",
             labels=["preset fast"], status="ok", error=0.009, cost=0.35)
    slow = P("hydrostatic", 20, "wendland", "continuity", "symplectic", 0.2, "float32",
             labels=["baseline"], status="ok", error=0.02, cost=1.5)
    skipped = P("dambreak", 10, "wendland", "continuity", "symplectic", 0.2, "float32",
                status="skipped: budget spent")
    lines = study.summary_lines([fast, slow, skipped], {"used_s": 12.3}, "docs")
    assert lines[0] == "== accuracy study summary"
    assert lines[1].startswith("hydrostatic front: hydrostatic r10 ") and "r20" not in lines[1]
    assert lines[2] == "dambreak front: "
    assert any(ln.startswith("preset fast     hydrostatic error 0.0090 cost 0.35: on the front")
               for ln in lines)
    assert lines[-1] == f"2 of 3 points measured in 12 s; {Path('docs') / 'ACCURACY.md'}"


def test_a_tiny_budget_skips_and_says_so(tmp_path):
    study = _study()
    points, _meta = study.run_study(study.parse_args(SMALL + ["--seconds", "0.5", "--out",
                                                              str(tmp_path)]))
    assert any(p.status.startswith("skipped") for p in points)
    data = json.loads((tmp_path / "figures" / "accuracy_numpy.json").read_text())
    assert any(p["status"].startswith("skipped") for p in data["points"])


def test_a_redefined_preset_is_found_among_the_measured_points(monkeypatch):
    """--from-json marks today's presets: a preset redefined as a measured configuration
    takes that point, the old preset's label goes, one that matches no point stays absent."""
    study = _study()
    from particles.models import sph
    P = study.Point
    cubic = P("hydrostatic", 20, "cubic", "continuity", "symplectic", 0.2, "float32",
              labels=["kernel cubic"], status="ok", error=0.003, cost=1.4)
    old = P("hydrostatic", 40, "wendland", "continuity", "symplectic", 0.2, "mixed",
            labels=["preset accurate", "precision mixed"], status="ok", error=0.004, cost=3.8)
    presets = {q: dict(v) for q, v in sph.QUALITY_PRESETS.items()}
    presets["accurate"].update(resolution_factor=1.0, kernel="cubic", precision="float32",
                               integrator="symplectic", cfl=0.2)
    monkeypatch.setattr(sph, "QUALITY_PRESETS", presets)
    study.relabel_presets([cubic, old], 20)
    assert cubic.labels == ["preset accurate", "kernel cubic"]
    assert old.labels == ["precision mixed"]
    verdicts = {(v["case"], v["preset"]): v for v in study.preset_verdicts([cubic, old])}
    assert verdicts["hydrostatic", "accurate"]["on_front"] is True
    assert verdicts["hydrostatic", "fast"]["verdict"] == "not measured"
