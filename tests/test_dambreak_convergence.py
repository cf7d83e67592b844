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
