"""The cases with exact solutions on the GPU: a short run matches the reference's errors,
and over the whole run the error falls from one resolution to twice it."""
from __future__ import annotations

import pytest

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

from particles import validation  # noqa: E402

SHORT = {"taylor-green": (16, 0.04), "poiseuille": (16, 0.03), "couette": (12, 0.03),
         "drop": (6, 0.0015)}
# the coarse resolution; the finer run is twice it. Taylor-Green (the scene's transport
# shift on) to t = 0.1, which keeps the test short; its whole run is the study's
# (scripts/exact_study.py)
WHOLE = {"taylor-green": 32, "poiseuille": 20, "couette": 20, "drop": 20}
END = {"taylor-green": {"t_end": 0.1}}


@pytest.mark.parametrize("case", sorted(SHORT))
def test_a_short_run_on_the_gpu_has_the_references_errors(case):
    resolution, t_end = SHORT[case]
    runs = {b: validation.validate_exact(case, resolution, backend=b, samples=2,
                                         changes={"t_end": t_end}) for b in ("numpy", "cuda")}
    for key, ref in runs["numpy"]["errors"].items():
        assert abs(runs["cuda"]["errors"][key] - ref) <= 0.05 * ref + 1e-4, key


@pytest.mark.parametrize("case", sorted(WHOLE))
def test_the_error_falls_with_resolution_on_the_gpu(case):
    r = WHOLE[case]
    coarse, fine = (validation.validate_exact(case, k, backend="cuda", samples=4,
                                              changes=END.get(case))
                    for k in (r, 2 * r))
    key = validation.ORDER_OF[case]
    print(case, key, coarse["errors"][key], fine["errors"][key])
    assert fine["errors"][key] < coarse["errors"][key]
