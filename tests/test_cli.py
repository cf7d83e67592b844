"""The particles command: the sample's benchmark line and clean refusals."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

import particles
from particles.cli import main

ROOT = Path(__file__).resolve().parents[1]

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


def test_top_level_help_is_plain_text_and_lists_every_command(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert "``" not in out and "`" not in out
    for command in ("scenes", "run", "bench", "gui", "snapshot", "validate", "doctor"):
        assert re.search(rf"^\s+{command}\s+\S", out, re.MULTILINE), (command, out)


def test_scenes_line_up_in_columns(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) >= 10
    # the model, count and description start at the same column on every line
    assert len({line.index(" DEM ") if " DEM " in line else line.index(" SPH ")
                for line in lines}) == 1
    assert len({line.index(" particles  ") for line in lines}) == 1


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"particles {particles.__version__}"


def test_bare_particles_prints_the_commands_and_exits_2(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: particles") and "validate" in err and "doctor" in err
    assert "error" not in err


@pytest.mark.parametrize("argv, message", [
    (["run", "default", "--steps", "abc"], "particles run: error: --steps: 'abc' is not a "
                                           "whole number >= 0"),
    (["run", "default", "--steps", "-3"], "--steps: '-3' is not a whole number >= 0"),
    (["run", "default", "--every", "0"], "--every: '0' is not a whole number >= 1"),
    (["run", "default", "--time", "soon"], "--time: 'soon' is not a finite number >= 0"),
    (["bench", "-n", "many"], "particles bench: error: -n: 'many' is not a whole number >= 1"),
    (["bench", "--radius", "nan"], "--radius: 'nan' is not a finite number > 0"),
    (["validate", "thesis", "--dt", "-1"], "--dt: '-1' is not a finite number > 0"),
])
def test_a_bad_number_names_the_option_and_what_is_allowed(argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "invalid" not in err, err


def test_ctrl_c_while_the_command_loads_is_one_line(monkeypatch, capsys):
    from particles import cli

    def interrupted():
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert main(["run", "default"]) == 130
    assert capsys.readouterr().err == "particles: interrupted\n"


@pytest.mark.parametrize("argv, ready", [
    (["validate", "dambreak", "--backend", "numpy"], "T = "),
    (["snapshot", "default", "--steps", "1000000", "--backend", "numpy", "--out", "x.png"], None),
])
def test_ctrl_c_on_validate_and_snapshot_says_interrupted_once(argv, ready, tmp_path):
    """As a terminal's Ctrl-C: SIGINT to the whole process group, once the command runs."""
    import os
    import signal
    import time
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # a terminal's child starts with SIGINT at its default; a test run started in the
    # background of a shell (`cmd &`) ignores SIGINT, and a child would inherit that
    proc = subprocess.Popen([sys.executable, "-m", "particles", *argv], cwd=tmp_path,
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    if ready:
        assert ready in proc.stderr.readline()
    else:
        time.sleep(4)  # the steps are under way (a million take hours)
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.count("interrupted") == 1 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == f"particles {argv[0]}: interrupted"


def test_the_cpu_install_does_not_pull_nvrtc():
    """pip install -e ".[dev,gl]" (the README's) brings no NVIDIA wheel; CI installs the
    nvrtc extra itself for the NVRTC tests."""
    tomllib = pytest.importorskip("tomllib")
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    for extra in ("dev", "gl"):
        assert not [r for r in extras[extra] if r.lower().startswith("nvidia")], extras[extra]
    assert any(r.startswith("nvidia-cuda-nvrtc") for r in extras["nvrtc"])
    ci = (ROOT / ".ci" / "run").read_text()
    assert '-e ".[nvrtc]"' in ci and '-e ".[dev,gl]"' in ci
    assert 'pip install -e ".[dev,gl]"' in (ROOT / "README.md").read_text()


def _documented_commands():
    """Every `particles ...` line of a code block in the README and docs/ (a synopsis with
    [optional] parts or ... left out), as argument lists."""
    import shlex
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        fence = None  # the open code block's language, None outside one
        for line in page.read_text().splitlines():
            if line.startswith("```"):
                fence = None if fence is not None else line[3:].strip()
                continue
            m = re.match(r"(?:\$ )?(?:mpiexec -n \d+ )?(?:python3 -m )?particles (.*)",
                         line.strip())
            if fence in ("bash", "console", "sh", "") and m:
                command = re.split(r"\s#|\s[>|]\s", m.group(1))[0].strip()  # no redirection
                if "[" not in command and "..." not in command:
                    yield page.name, shlex.split(command)


def test_the_documented_commands_parse_and_name_scenes_that_exist():
    """A newcomer copies these: each must be a command the program takes, with a scene it has."""
    from particles.cli import build_parser
    from particles.scene import builtin_names
    commands = list(_documented_commands())
    assert len(commands) >= 10 and any(page == "README.md" for page, _ in commands)
    for page, argv in commands:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit:
            pytest.fail(f"{page}: `particles {' '.join(argv)}` does not parse")
        scene = getattr(args, "scene", None)
        assert scene is None or scene in builtin_names() or scene.endswith(".toml"), (page, argv)


def test_scenes_with_a_name_prints_its_file(capsys):
    from particles.scene import builtin_text, parse_scene
    assert main(["scenes", "poiseuille"]) == 0
    text = capsys.readouterr().out
    assert text == builtin_text("poiseuille") and text.startswith("# Poiseuille")
    assert parse_scene(text).name == "poiseuille"  # a start for one's own file, as it is
    assert main(["scenes", "poiseuile"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'poiseuile' is not built in; allowed: couette" in err


def test_a_reader_that_leaves_early_stops_the_command_quietly():
    """`particles scenes | head -1`: no traceback, no error line; SIGPIPE's status."""
    script = ("import os, sys\n"
              "from particles.cli import main\n"
              "r, w = os.pipe()\n"
              "os.close(r)\n"  # the reader gone before anything is written
              "os.dup2(w, 1)\n"
              "sys.exit(main(['scenes']))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == 141 and result.stderr == "", result.stderr
