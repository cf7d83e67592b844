"""The particles command: the sample's benchmark line and clean refusals."""
import re
import subprocess
import sys

from particles.cli import main

BENCH = re.compile(r"^particles, Throughput = \d+\.\d{4} KParticles/s, Time = \d+\.\d{5} s, "
                   r"Size = (\d+) particles, NumDevsUsed = 1, Workgroup = 0$", re.MULTILINE)


def test_bench_prints_the_sample_line(capsys):
    assert main(["bench", "-n", "2048", "-i", "3", "--backend", "numpy"]) == 0
    out = capsys.readouterr().out
    m = BENCH.search(out)
    assert m and m.group(1) == "2048", out


def test_bench_with_another_grid_and_radius(capsys):
    assert main(["bench", "-n", "4096", "--grid", "128", "--radius", str(1 / 128), "-i", "2",
                 "--backend", "numpy"]) == 0
    assert BENCH.search(capsys.readouterr().out)


def test_bad_arguments_are_one_line_and_status_2():
    result = subprocess.run([sys.executable, "-m", "particles", "bench", "-n", "0", "--backend",
                             "numpy"], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "-n: '0' is not a whole number >= 1" \
        in result.stderr


def test_run_default_scene(capsys, tmp_path):
    assert main(["run", "default", "--steps", "4", "--backend", "numpy", "--out",
                 str(tmp_path), "--verbose"]) == 0
    err = capsys.readouterr().err
    assert "step 4/4" in err and "M particles/s" in err
    assert "model flags: -DPARTICLES_COLLIDER=1" in err
    assert "compiler options: --std=c++17 --fmad=false -DPARTICLES_COLLIDER=1" in err
