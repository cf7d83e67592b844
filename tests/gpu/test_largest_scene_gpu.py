"""scripts/largest_scene.py on the GPU under a cap that fakes a small card: both models are
bracketed within the tolerance by our check or cupy's pool limit, the measured bytes per
particle are there, and the pool's limit and the check are as they were afterwards."""
import json
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import largest_scene as ls  # noqa: E402

from particles import grid  # noqa: E402


def test_a_capped_card_is_bracketed_and_measured(tmp_path):
    pool = cp.get_default_memory_pool()
    limit0, real = pool.get_limit(), grid.available_memory
    js = tmp_path / "largest_scene.json"
    ls.main(["--backend", "cuda", "--limit-gib", "0.25", "--steps", "2", "--seconds", "240",
             "--out", str(tmp_path / "PERFORMANCE.md"), "--json", str(js)])
    data = json.loads(js.read_text())
    for model, res in data["models"].items():
        ok, bad = res["largest"], res["refused"]
        assert res["bound"] in ("memory", "out of memory"), (model, res["bound"], bad)
        assert ok["steps"] == 2 and ok["n"] < bad["n"] <= 1.06 * ok["n"], model
        assert ok["n"] * ok["model_bytes_per_particle"] <= 0.25 * 2 ** 30
        # what the pool holds is at least what the model counts (cells apart)
        assert ok["held_per_particle"] >= 0.95 * ok["model_bytes_per_particle"], model
        assert ok["device_per_particle"] > 0 and ok["pool_total_bytes"] >= ok["held_bytes"]
    assert pool.get_limit() == limit0 and grid.available_memory is real
