"""Running the ``particles`` command under mpiexec in tests, and the small scenes they use."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def mpiexec_or_skip() -> str:
    """The mpiexec to use; the test skips with the reason when mpi4py or mpiexec is missing."""
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        pytest.skip("mpi4py is not installed (pip install mpi4py mpich)")
    path = shutil.which("mpiexec")
    if path is None:
        pytest.skip("mpiexec is not on PATH (pip install mpich)")
    return path


def small_scene_files(folder: Path) -> dict[str, Path]:
    """The built-in scenes made small: DEM, the sample's block of 343 particles on a 16^3
    grid of one-diameter cells, thrown along x (so that it crosses slabs); SPH, the dam
    break at 8 particles across L (380), with three times the step (half the sound speed,
    CFL 0.3) so that its front crosses slabs within 200 steps."""
    from particles.scene.loader import builtin_text
    dem = builtin_text("default")
    for old, new in (("count = 16384", "count = 343"), ("grid_size = 64", "grid_size = 16"),
                     ("particle_radius = 0.015625 ", "particle_radius = 0.0625 "),
                     ("count = 343\n", "count = 343\nvelocity = [0.005, 0.0, 0.0]\n")):
        assert old in dem
        dem = dem.replace(old, new)
    sph = builtin_text("dambreak")
    for old, new in (("spacing = 0.007299999999999999", "spacing = 0.01825"),
                     ("cfl = 0.2", "cfl = 0.3"),
                     ("coef_sound = 14.142135623730951", "coef_sound = 7.0")):
        assert old in sph
        sph = sph.replace(old, new)
    out = {"dem": folder / "dem.toml", "sph": folder / "sph.toml"}
    out["dem"].write_text(dem)
    out["sph"].write_text(sph)
    return out


def environment(extra: dict | None = None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    # no launcher's variables from an outer run: mpiexec sets its own
    for name in ("PMI_SIZE", "PMI_RANK", "OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK",
                 "PMIX_RANK", "PMIX_SIZE", "MPI_LOCALNRANKS"):
        env.pop(name, None)
    env.update(extra or {})
    return env


def run_particles(ranks: int, args: list[str], cwd: Path, extra_env: dict | None = None,
                  timeout: float = 600, python_args: list[str] | None = None
                  ) -> subprocess.CompletedProcess:
    """``mpiexec -n ranks python -m particles ARGS`` (ranks 0: without mpiexec);
    ``python_args`` in place of ``-m particles`` (a script that runs the command)."""
    cmd = [sys.executable, *(python_args or ["-m", "particles"]), *args]
    if ranks:
        cmd = [mpiexec_or_skip(), "-n", str(ranks), *cmd]
    return subprocess.run(cmd, cwd=cwd, env=environment(extra_env), capture_output=True,
                          text=True, timeout=timeout)


def checkpoint_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def assert_same_bits(a: dict, b: dict, what: str) -> None:
    assert sorted(a) == sorted(b), what
    for key in a:
        assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape, (what, key)
        assert a[key].tobytes() == b[key].tobytes(), f"{what}: {key} differs"


def assert_one_error_line(done: subprocess.CompletedProcess, *words: str) -> None:
    """The run was refused (exit 2) with one line on stderr holding each of ``words``."""
    assert done.returncode == 2, (done.returncode, done.stderr)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    for word in words:
        assert word in lines[0], lines[0]


def first_gpu_env() -> dict:
    """The environment that puts every process on the first GPU this run may use."""
    return {"CUDA_VISIBLE_DEVICES": os.environ.get("CUDA_VISIBLE_DEVICES", "0").split(",")[0]}


def cuda_run_args(scene: str, steps: int, out: Path, *extra: str) -> list[str]:
    """``particles run`` of ``scene`` on the GPU for ``steps`` steps, one checkpoint at the
    end, into ``out``."""
    return ["run", scene, "--steps", str(steps), "--every", str(steps), "--backend", "cuda",
            "--out", str(out), *extra]


def final_checkpoint(out: Path, steps: int) -> dict[str, np.ndarray]:
    return checkpoint_arrays(out / f"checkpoint_{steps:08d}.npz")


def one_and_two_on_one_gpu(tmp_path: Path, scene: str, steps: int, extra=(), two_extra=(),
                           check_two=None) -> tuple[dict, dict]:
    """The final checkpoints of ``scene`` run on the GPU by one process and by two under
    mpiexec, both on the first GPU; ``two_extra``: the two processes' own arguments,
    ``check_two(stderr)``: what their log must say."""
    outs = {}
    for ranks in (0, 2):
        out = tmp_path / f"out_{ranks}"
        done = run_particles(ranks, cuda_run_args(scene, steps, out, *extra,
                                                  *(two_extra if ranks else ())),
                             tmp_path, extra_env=first_gpu_env())
        assert done.returncode == 0, done.stderr
        if ranks and check_two is not None:
            check_two(done.stderr)
        outs[ranks] = final_checkpoint(out, steps)
    return outs[0], outs[2]
