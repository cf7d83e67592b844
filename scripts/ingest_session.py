"""Put what one device call wrote (scripts/device_session.sh's session.tgz) into docs/.

    python3 scripts/ingest_session.py PATH/session.tgz [--docs docs] [--dry-run]

Copies, where the session produced them: the performance report (docs/PERFORMANCE.*),
the model-flag costs (docs/MODEL_FLAGS.md), the accuracy study (docs/ACCURACY.md,
docs/figures/accuracy_cuda.*), the GPU validations (docs/figures/<case>_cuda.{json,txt}
and their plots, drawn here from the JSON), and the suite's log lines
(docs/figures/gpu_suite_cuda.txt). Then prints the lines a closing note needs. Nothing is
copied from a session that did not run on a GPU (its card.txt names no NVIDIA card).
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_MARKERS = ("passed", "failed", "Throughput", "x floor", "target", "worst", "PASS",
                   "FAIL", "validation ", "preset ", "sanitizer", "ERROR SUMMARY")


def unpack_inner(tree: Path) -> None:
    """Archives inside the session (the accuracy phase packs its own) unpacked in place."""
    for inner in list(tree.rglob("*.tgz")):
        with tarfile.open(inner) as tar:
            tar.extractall(inner.parent, filter="data")


def card_of(tree: Path) -> str:
    for card in sorted(tree.rglob("card.txt")):
        lines = card.read_text().splitlines()
        if lines and any(name in lines[0] for name in ("NVIDIA", "H100", "H200")):
            return lines[0].strip()
    return ""


def plan(tree: Path, docs: Path) -> list[tuple[Path, Path]]:
    """(source, destination) pairs for what exists in the unpacked session."""
    figures = docs / "figures"
    wanted = [("perf/PERFORMANCE.md", docs / "PERFORMANCE.md"),
              ("perf/PERFORMANCE.json", docs / "PERFORMANCE.json"),
              ("flags/MODEL_FLAGS.md", docs / "MODEL_FLAGS.md"),
              ("accuracy/docs/ACCURACY.md", docs / "ACCURACY.md"),
              ("accuracy/docs/figures/accuracy_cuda.json", figures / "accuracy_cuda.json"),
              ("suite/gpu_suite.log", figures / "gpu_suite_cuda.txt"),
              ("suite/bench.log", figures / "bench_lines_cuda.txt"),
              ("sanitizer/sanitizer_summary.txt", figures / "sanitizer_cuda.txt"),
              ("collide/collide_study.md", figures / "collide_study_cuda.md")]
    for case in ("thesis", "hydrostatic", "dambreak_slab"):
        wanted += [(f"sph/{case}.json", figures / f"{case}_cuda.json"),
                   (f"sph/{case}.txt", figures / f"{case}_cuda.txt")]
    wanted += [("dambreak/dambreak_trend.json", figures / "dambreak_trend_cuda.json"),
               ("dambreak/dambreak_trend.txt", figures / "dambreak_trend_cuda.txt")]
    return [(tree / src, dst) for src, dst in wanted if (tree / src).is_file()]


def measured_nothing(src: Path) -> str:
    """Why a report that measured none of ours must not replace the one in docs/ ('' if it
    measured something): a performance run whose every variant failed (the first device
    run: every module failed to compile), an accuracy study without one finished point."""
    if src.stem == "PERFORMANCE":
        try:
            data = json.loads(src.with_name("PERFORMANCE.json").read_text())
        except (OSError, ValueError):
            return "no readable PERFORMANCE.json beside it"
        if not any("error" not in v for c in data.get("cases", []) for v in c.get("variants", [])):
            return "every variant of every case failed"
    if src.name in ("accuracy_cuda.json", "ACCURACY.md"):
        json_path = src.parent / "figures" / "accuracy_cuda.json" if src.suffix == ".md" else src
        try:
            data = json.loads(json_path.read_text())
        except (OSError, ValueError):
            return "no readable accuracy_cuda.json"
        if not any(p.get("status") == "ok" for p in data.get("points", [])):
            return "no point of the study finished"
    return ""


def plots(copied: list[Path]) -> list[list[str]]:
    """Commands that draw the plots from the copied JSON (the device may lack matplotlib)."""
    cmds = []
    for path in copied:
        if path.name == "accuracy_cuda.json":
            cmds.append([sys.executable, str(ROOT / "scripts" / "accuracy_study.py"),
                         "--from-json", str(path), "--out", str(path.parent.parent)])
        elif path.suffix == ".json" and path.parent.name == "figures" and \
                path.stem.split("_")[0] in ("thesis", "hydrostatic", "dambreak"):
            case = path.stem.split("_")[0]
            cmds.append([sys.executable, "-m", "particles", "validate", case, "--from-json",
                         str(path), "--plot", str(path.with_suffix(".png"))])
    return cmds


def summary_lines(tree: Path) -> list[str]:
    lines = []
    for log in sorted(tree.rglob("*")):
        if log.suffix not in (".log", ".txt", ".md") or not log.is_file():
            continue
        for line in log.read_text(errors="replace").splitlines():
            if any(m in line for m in SUMMARY_MARKERS) and len(line) < 300:
                lines.append(f"{log.relative_to(tree)}: {line.strip()}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archive", type=Path, help="session.tgz, or a folder it was unpacked into")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs")
    ap.add_argument("--dry-run", action="store_true", help="say what would be copied")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp)
        if args.archive.is_dir():
            shutil.copytree(args.archive, tree, dirs_exist_ok=True)
        else:
            with tarfile.open(args.archive) as tar:
                tar.extractall(tree, filter="data")
        unpack_inner(tree)
        card = card_of(tree)
        print(f"session card: {card or 'none (no NVIDIA card named in card.txt)'}")
        pairs = plan(tree, args.docs)
        if not card:
            print("not a GPU session: nothing copied")
            pairs = []
        copied = []
        for src, dst in pairs:
            why = measured_nothing(src)
            if why:
                print(f"not copied {src.relative_to(tree)}: {why} (docs keep {dst.name})")
                continue
            print(f"{'would copy' if args.dry_run else 'copy'} {src.relative_to(tree)} -> {dst}")
            if not args.dry_run:
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
                copied.append(dst)
        for cmd in plots(copied):
            done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
            print(f"plot ({'ok' if done.returncode == 0 else 'exit %d' % done.returncode}): "
                  f"{' '.join(cmd[1:])}")
        print("== for the closing note")
        for line in summary_lines(tree):
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
