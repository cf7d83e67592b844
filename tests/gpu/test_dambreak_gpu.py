"""The dam-break line at the resolution users run: at L/dx 40 on the GPU the front stays
within 10 % of every Koshizuka & Oka point with T <= 2.5 (the CPU suite checks L/dx 10:
tests/test_sph_dynamic.py)."""
from __future__ import annotations

import pytest

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

from particles import validation  # noqa: E402


def test_the_front_at_40_stays_within_10_percent_of_koshizuka_and_oka():
    r = validation.validate_dambreak(40, backend="cuda")
    worst = max(r["points"], key=lambda p: abs(p["rel_error"]))
    print(f"L/dx 40: worst {worst['rel_error']:+.3f} at T = {worst['T']}")
    assert [p["T"] for p in r["points"]] == [0.0, 0.381, 0.769, 1.153, 1.537, 1.935, 2.323]
    assert r["worst_rel_error"] <= 0.10 and r["passed"]
