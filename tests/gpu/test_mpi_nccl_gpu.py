"""Several GPUs of one host, one per process: ``--transport auto`` takes NCCL, each process
its own GPU, and the bits are one process's; MPI's staged path gives the same. Skips
unless the machine has at least two GPUs (and mpi4py, mpiexec, and NCCL in cupy)."""
from __future__ import annotations

import pytest

from tests.helpers.mpi import (
    assert_same_bits,
    cuda_run_args,
    final_checkpoint,
    mpiexec_or_skip,
    run_particles,
    small_scene_files,
)

pytestmark = pytest.mark.gpu
STEPS = 200


def _gpus() -> int:
    try:
        import cupy
        return int(cupy.cuda.runtime.getDeviceCount())
    except Exception:  # noqa: BLE001 - no cupy or no driver: no GPUs
        return 0


@pytest.fixture(scope="module")
def gpus():
    mpiexec_or_skip()
    count = _gpus()
    if count < 2:
        pytest.skip(f"{count} GPU(s): NCCL between processes needs at least 2")
    from particles.transport import nccl_status
    usable, why = nccl_status()
    if not usable:
        pytest.skip(why)
    return count


@pytest.mark.parametrize("kind", ["dem", "sph", "default"])
def test_nccl_between_gpus_gives_the_one_process_bits(tmp_path, gpus, kind):
    scene = "default" if kind == "default" else str(small_scene_files(tmp_path)[kind])
    ranks = 2 if kind != "default" else min(gpus, 4)
    runs = {}
    for name, count, extra in (("one", 0, []), ("auto", ranks, ["-v"]),
                               ("mpi", ranks, ["--transport", "mpi"])):
        out = tmp_path / name
        done = run_particles(count, cuda_run_args(scene, STEPS, out, *extra), tmp_path)
        assert done.returncode == 0, done.stderr
        runs[name] = (out, done.stderr)
    assert "exchange through NCCL" in runs["auto"][1], runs["auto"][1]
    assert "share GPUs" not in runs["auto"][1]
    assert "exchange through MPI" in runs["mpi"][1]
    one = final_checkpoint(runs["one"][0], STEPS)
    for how in ("auto", "mpi"):
        assert_same_bits(one, final_checkpoint(runs[how][0], STEPS),
                         f"{kind} on {ranks} GPUs through {how}")


def test_each_process_takes_its_own_gpu(tmp_path, gpus):
    """Under mpiexec -n 2 on a host of two GPUs or more, process i uses GPU i, and none
    is said to share."""
    import json
    import subprocess
    import sys

    from tests.helpers.mpi import environment
    code = ("import json, cupy; from particles.transport import Transport, world; "
            "from particles.distributed import select_device; t = Transport(world()); "
            "p = select_device(t, 'cuda'); "
            "print(json.dumps([t.rank, cupy.cuda.Device().id, p.shared]))")
    done = subprocess.run([mpiexec_or_skip(), "-n", "2", sys.executable, "-c", code],
                          cwd=tmp_path, env=environment(), capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    rows = sorted(json.loads(line) for line in done.stdout.splitlines() if line.strip())
    assert [r[1] for r in rows] == [0, 1] and not any(r[2] for r in rows), rows


def test_nccl_is_refused_for_two_processes_on_one_gpu(tmp_path, gpus):
    scene = str(small_scene_files(tmp_path)["dem"])
    done = run_particles(2, ["run", scene, "--steps", "2", "--backend", "cuda", "--out",
                             str(tmp_path / "o"), "--transport", "nccl"], tmp_path,
                         extra_env={"CUDA_VISIBLE_DEVICES": "0"})
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "processes share a GPU" in lines[0], done.stderr
