"""The native sample's driver (.native/particles_native, scripts/native/build.sh) on the
GPU: its initial state is ours bit for bit (the checksum), and a short run prints every
line bench.py reads, with finite times."""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.gpu

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import bench  # noqa: E402

from particles.models.dem import grid_positions  # noqa: E402

BINARY = Path(os.environ.get("PARTICLES_NATIVE", ROOT / ".native" / "particles_native"))

needs_binary = pytest.mark.skipif(not os.access(BINARY, os.X_OK),
                                  reason=f"no native driver at {BINARY} (scripts/native/build.sh)")


def native(*args):
    result = subprocess.run([str(BINARY), *map(str, args)], capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    return bench.parse_native(result.stdout)


@needs_binary
@pytest.mark.parametrize("n, grid, radius", [(16384, 64, 1 / 64), (100_000, 64, 1 / 64),
                                             (2097152, 128, 1 / 128)])
def test_the_initial_state_is_ours(n, grid, radius):
    out = native(n, grid, repr(radius), 0)
    ours = int(grid_positions(n, radius).view(np.uint32).sum(dtype=np.uint64))
    assert out["init_checksum"] == ours and out["n"] == n


@needs_binary
def test_a_short_run_prints_what_bench_reads():
    case = bench.ALL_CASES["dem-test"]
    out = bench.run_native(str(BINARY), case, steps=30, seconds=20)
    assert "error" not in out, out
    assert out["steps"] == 30 and out["warmup"] == 10
    assert 0 < out["ms_min"] <= out["ms_median"] <= out["ms_max"]
    assert math.isfinite(out["ms_mean"])
    kernels = out["kernels_ms"]
    assert kernels["steps"] == case.kernel_steps
    assert all(kernels[k] > 0 for k in ("integrateSystem", "calcHash", "sortParticles",
                                        "reorderDataAndFindCellStart", "collide"))
