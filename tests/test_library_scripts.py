"""scripts/bench_frames.py and scripts/compare_libraries.py on small inputs: the pages they
write carry the date, the command, every candidate, and what each one said."""
import datetime
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))  # as when a script there runs

import bench_frames
import compare_libraries


def test_bench_frames_writes_a_row_per_candidate(tmp_path):
    page = tmp_path / "FRAMES.md"
    assert bench_frames.main(["--dem-steps", "0", "--sph-steps", "2", "--repeat", "1",
                              "--out", str(page)]) == 0
    text = page.read_text()
    assert datetime.date.today().isoformat() in text
    assert "python3 scripts/bench_frames.py --dem-steps 0 --sph-steps 2" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert len(rows) == len(bench_frames.CANDIDATES)
    default = next(r for r in rows if "(default)" in r)
    before = next(r for r in rows if "earlier versions" in r)
    size = lambda row: float(row.split("|")[2].split(" B")[0])  # noqa: E731
    assert size(default) < size(before)  # compressed appended is smaller than inline base64
    if bench_frames._installed("vtkmodules"):
        assert default.rstrip(" |").endswith("yes")


def test_compare_libraries_shows_every_message(tmp_path):
    page = tmp_path / "LIBRARIES.md"
    assert compare_libraries.main(["--repeat", "1", "--out", str(page)]) == 0
    text = page.read_text()
    assert datetime.date.today().isoformat() in text
    for section in ("progress line", "VTK writer", "scene-file validation"):
        assert f"## The {section}" in text
    for what, _ in compare_libraries.BAD_SCENES:
        row = next(ln for ln in text.splitlines() if ln.startswith(f"| {what} |"))
        ours = row.split(" | ")[1]
        assert ours.startswith("scene.toml: [") and "allowed:" in ours, row
    assert "| ours (runner.Progress) | " in text
