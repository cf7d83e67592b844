"""scripts/ingest_session.py: a device session's files into docs/, only from a GPU run."""
import json
import subprocess
import sys
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _session(tmp_path: Path, card: str) -> Path:
    work = tmp_path / "work"
    for name, text in {"suite/card.txt": card + "\n", "suite/gpu_suite.log": "66 passed in 90.0s\n",
                       "perf/PERFORMANCE.md": "# Performance\n- dem-16k: 2.10x; target 2x: met\n",
                       "perf/PERFORMANCE.json": json.dumps({"cases": []}),
                       "flags/MODEL_FLAGS.md": "# flags\n"}.items():
        (work / name).parent.mkdir(parents=True, exist_ok=True)
        (work / name).write_text(text)
    archive = tmp_path / "session.tgz"
    with tarfile.open(archive, "w:gz") as tar:
        tar.add(work, arcname=".")
    return archive


def _ingest(archive: Path, docs: Path) -> str:
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "ingest_session.py"),
                           str(archive), "--docs", str(docs)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_a_gpu_session_lands_in_docs(tmp_path):
    out = _ingest(_session(tmp_path, "NVIDIA H100 80GB HBM3, 550.54, 81559 MiB"), tmp_path / "docs")
    assert (tmp_path / "docs" / "PERFORMANCE.md").read_text().startswith("# Performance")
    assert (tmp_path / "docs" / "MODEL_FLAGS.md").exists()
    assert (tmp_path / "docs" / "figures" / "gpu_suite_cuda.txt").read_text() == "66 passed in 90.0s\n"
    assert "suite/gpu_suite.log: 66 passed in 90.0s" in out and "target 2x: met" in out


def test_a_session_without_a_gpu_changes_nothing(tmp_path):
    out = _ingest(_session(tmp_path, "CPU (x86_64)"), tmp_path / "docs")
    assert "nothing copied" in out and not (tmp_path / "docs").exists()
