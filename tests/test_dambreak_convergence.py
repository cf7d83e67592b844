"""scripts/dambreak_convergence.py's analysis on synthetic fronts whose error is known:
the successive differences, the observed order, the extrapolated front."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

PATH = Path(__file__).resolve().parents[1] / "scripts" / "dambreak_convergence.py"
spec = importlib.util.spec_from_file_location("dambreak_convergence", PATH)
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)

T = np.linspace(0.0, 2.6, 53)
EXACT = 1.0 + 0.8 * T


def _run(res, order):
    z = EXACT + 0.5 * np.sin(T) / res ** order
    return {"resolution": res, "series": [{"T": float(t), "Z": float(v)} for t, v in zip(T, z)]}


@pytest.mark.parametrize("order", [1.0, 2.0])
def test_the_analysis_finds_the_order_and_the_limit(order):
    a = study.analyse([_run(r, order) for r in (10, 20, 40)])
    assert a["differences_shrink"] and a["observed_order"] == pytest.approx(order)
    keep = T <= study.T_MAX
    np.testing.assert_allclose(a["extrapolated"], EXACT[keep], atol=1e-12)
    assert [p["T"] for p in a["extrapolated_vs_ko"]][-1] == 2.323


def test_a_front_that_does_not_converge_says_so():
    runs = [_run(10, 1.0), _run(20, 1.0), _run(40, -1.0)]  # the last moves away
    a = study.analyse(runs)
    assert not a["differences_shrink"] and "extrapolated" not in a


def _validated(res, order, backend="cuda (card A)"):
    """A run as `particles validate dambreak --json` writes it."""
    return dict(_run(res, order), case="dambreak", geometry="2d", backend=backend,
                num_particles=res * res, worst_rel_error=0.1, points=[], wall_seconds=1.0)


def test_the_fronts_of_earlier_runs_are_read_from_their_json(tmp_path, monkeypatch, capsys):
    import json
    for name in ("JSON", "PNG", "PAGE"):
        monkeypatch.setattr(study, name, tmp_path / {"JSON": "c.json", "PNG": "c.png",
                                                     "PAGE": "SPH.md"}[name])
    chain = tmp_path / "chain.json"
    chain.write_text(json.dumps({"case": "dambreak", "runs": [_validated(r, 1.0)
                                                              for r in (10, 20, 40)]}))
    finer = tmp_path / "finer.json"
    finer.write_text(json.dumps(_validated(160, 1.0, backend="cuda (card B)")))
    assert study.main(["--from-json", str(chain), str(finer)]) == 0
    record = json.loads((tmp_path / "c.json").read_text())
    assert [r["resolution"] for r in record["runs"]] == [10, 20, 40, 160]
    assert record["analysis"]["observed_order"] == pytest.approx(1.0)
    assert record["sources"] == [
        {"file": "chain.json", "resolutions": [10, 20, 40], "backend": "cuda (card A)"},
        {"file": "finer.json", "resolutions": [160], "backend": "cuda (card B)"}]
    # 160, beyond the chain, is nearer the limit than 40: inside the band everywhere
    (other,) = record["analysis"]["beyond"]
    assert other["resolution"] == 160 and other["share_within_band"] == 1.0
    page = (tmp_path / "SPH.md").read_text()
    assert "L/dx 160, beyond the chain" in page and "finer.json (cuda (card B))" in page
    assert (tmp_path / "c.png").stat().st_size > 0


def test_runs_from_json_that_are_no_chain_are_refused(tmp_path, capsys):
    import json
    two = tmp_path / "two.json"
    two.write_text(json.dumps({"runs": [_validated(r, 1.0) for r in (10, 20)]}))
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"case": "hydrostatic", "series": []}))
    for files, words in (([two], "three resolutions each twice"),
                         ([other], "no 2D dam-break run"),
                         ([tmp_path / "missing.json"], "missing.json")):
        with pytest.raises(SystemExit) as stop:
            study.main(["--from-json", *map(str, files)])
        assert stop.value.code == 2 and words in capsys.readouterr().err
