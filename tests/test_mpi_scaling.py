"""scripts/mpi_scaling.py at its tiny scale on the numpy backend, under ``mpiexec -n 2``:
every configuration measured (strong and weak, DEM and SPH, on 1 and 2 processes), the
strong runs with the one-process bits, the largest runs found (a candidate whose grid
windows cannot be cut refused with its line), their frames as .pvtu, the JSON and the
section of the page written (and rewritten in place), the summary last. Seconds."""
from __future__ import annotations

import json
import subprocess
import sys

from particles.output import read_pvd
from tests.helpers.mpi import ROOT, environment, mpiexec_or_skip


def _run(tmp_path, doc, *more):
    return subprocess.run(
        [mpiexec_or_skip(), "-n", "2", sys.executable, str(ROOT / "scripts" / "mpi_scaling.py"),
         "--backend", "numpy", "--scale", "tiny", "--largest", "--figures",
         str(tmp_path / "figures"), "--doc", str(doc), "--largest-out",
         str(tmp_path / "largest"), *more], cwd=tmp_path, env=environment(),
        capture_output=True, text=True, timeout=600)


def test_the_scaling_script_measures_every_configuration_at_the_tiny_scale(tmp_path):
    doc = tmp_path / "SCALING.md"
    doc.write_text("# Scaling\n\nThe model's text.\n")
    done = _run(tmp_path, doc)
    assert done.returncode == 0, done.stderr
    data = json.loads((tmp_path / "figures" / "scaling_numpy_tiny.json").read_text())
    largest = json.loads((tmp_path / "figures" / "largest_numpy_tiny.json").read_text())
    assert data["meta"]["processes"] == 2 and data["meta"]["backend"] == "numpy"
    assert data["meta"]["command"].startswith("mpiexec -n 2 python3 scripts/mpi_scaling.py")
    runs = {(r["model"], r["mode"], r["gpus"]): r for r in data["runs"]}
    assert set(runs) == {(m, k, g) for m in ("dem", "sph") for k in ("strong", "weak")
                         for g in (1, 2)}
    for key, r in runs.items():
        assert "skipped" not in r, (key, r)
        assert r["ms"] > 0 and 0 < r["efficiency"] and 0 <= r["exchange_share"] < 1, key
        if key[2] == 1:
            assert r["exchange_ms"] == 0 and r["efficiency"] == 1.0
    for model in ("dem", "sph"):
        assert runs[(model, "strong", 2)]["same_bits"] is True
        assert runs[(model, "strong", 2)]["n"] == runs[(model, "strong", 1)]["n"]
        assert runs[(model, "weak", 2)]["n"] > runs[(model, "weak", 1)]["n"]  # N per GPU
    big = {r["model"]: r for r in largest["largest"]}
    assert big["dem"]["n"] == 32768 and big["dem"]["gpus"] == 2
    assert [t["n"] for t in big["dem"]["refused"]] == [4096]
    assert "at most 2147483648" in big["dem"]["refused"][0]["why"]
    for model, name in (("dem", "default"), ("sph", "dambreak")):
        frames = read_pvd(tmp_path / "largest" / model / f"{name}.pvd")
        assert [f.name for _, f in frames] == ["frame_00000.pvtu", "frame_00001.pvtu"], model
        assert all(f.exists() for _, f in frames)
    text = doc.read_text()
    assert text.startswith("# Scaling\n\nThe model's text.\n")
    assert text.count("## Measured: scaling over the GPUs of one host") == 1
    assert text.count("## Measured: the largest runs") == 1
    assert "- command: `mpiexec -n 2 python3 scripts/mpi_scaling.py" in text
    assert "| 2 | 2,048 |" in text and "| same |" in text
    lines = done.stdout.strip().splitlines()
    at = next(k for k, line in enumerate(lines) if line.startswith("summary ("))
    assert [line.split(":")[0].strip() for line in lines[at + 1:]] == \
        ["DEM strong", "DEM weak", "SPH strong", "SPH weak", "largest DEM", "largest SPH"]
    # a run of the largest alone replaces its section, the rest stays
    again = _run(tmp_path, doc, "--modes", "", "--models", "sph")
    assert again.returncode == 0, again.stderr
    text = doc.read_text()
    assert text.startswith("# Scaling\n\nThe model's text.\n")
    assert text.count("## Measured: scaling over the GPUs of one host") == 1
    assert "| 2 | 2,048 |" in text  # the scaling section as it was
    largest = text[text.index("## Measured: the largest runs"):]
    assert "SPH: 1,836 particles" in largest and "DEM:" not in largest
