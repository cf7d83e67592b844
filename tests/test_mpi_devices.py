"""One GPU per process: under mpiexec each process of a host takes GPU local rank mod
count (MPI's split of the processes sharing memory gives the local rank); with fewer GPUs
than processes they share, and the run's header says so once. CuPy, the driver and MPI
are faked: the selection is plain logic, the same on a machine without a GPU."""
from __future__ import annotations

import sys
import types

import pytest

from particles import backends
from particles.distributed import device_for, select_device


def test_each_process_of_a_host_takes_its_own_gpu_while_there_are_enough():
    assert [device_for(r, 4, 4) for r in range(4)] == [(0, False), (1, False), (2, False),
                                                       (3, False)]
    assert [device_for(r, 4, 2) for r in range(4)] == [(0, True), (1, True), (0, True),
                                                       (1, True)]
    assert device_for(0, 2, 1) == (0, True)  # two processes on one GPU, as before
    with pytest.raises(ValueError, match="no GPU"):
        device_for(0, 1, 0)


class _Local:
    def __init__(self, rank, size):
        self.rank, self.size = rank, size

    def Get_rank(self):  # noqa: N802 - mpi4py's names
        return self.rank

    def Get_size(self):  # noqa: N802
        return self.size


class _Transport:
    """Process ``rank`` of a world whose processes are on ``hosts`` (one name each) with
    ``gpus`` per host: what select_device asks of MPI (the local split, an allgather)."""

    def __init__(self, rank, hosts, gpus):
        self.rank, self.hosts, self.gpus = rank, hosts, gpus
        self.MPI = types.SimpleNamespace(COMM_TYPE_SHARED="shared")
        host = hosts[rank]
        local = [r for r, h in enumerate(hosts) if h == host]
        self.comm = types.SimpleNamespace(
            Split_type=lambda kind: _Local(local.index(rank), len(local)))

    def allgather(self, value):
        if isinstance(value, str):  # the host names
            return list(self.hosts)
        ok, _, why, _, _ = value
        out = []
        for r, host in enumerate(self.hosts):
            count = sum(1 for h in self.hosts if h == host)
            out.append((ok, host, why, count > self.gpus[host], self.gpus[host]))
        return out


@pytest.fixture
def fake_cuda(monkeypatch):
    """A cupy whose runtime counts ``gpus`` devices and records the one used."""
    used = []
    state = {"gpus": 0}

    class Device:
        def __init__(self, k):
            self.k = k

        def use(self):
            used.append(self.k)

    cupy = types.ModuleType("cupy")
    cupy.cuda = types.SimpleNamespace(
        runtime=types.SimpleNamespace(getDeviceCount=lambda: state["gpus"]), Device=Device)
    monkeypatch.setitem(sys.modules, "cupy", cupy)
    monkeypatch.setattr(backends, "cuda_status", lambda: (True, ""))
    return state, used


def test_a_process_selects_its_gpu_and_the_header_says_when_gpus_are_shared(fake_cuda):
    state, used = fake_cuda
    hosts = ["a", "a", "b", "b", "b"]
    state["gpus"] = 2
    notes = []
    for rank in range(5):
        notes.append(select_device(_Transport(rank, hosts, {"a": 2, "b": 2}), "cuda").note)
    assert used == [0, 1, 0, 1, 0]  # local ranks 0, 1 on a; 0, 1, 2 on b
    # host a has a GPU per process, b does not: one note, the same on every process
    assert set(notes) == {"processes share GPUs on b (2 GPUs for 3 processes)"}
    used.clear()
    state["gpus"] = 4
    placement = select_device(_Transport(1, ["a", "a"], {"a": 4}), "cuda")
    assert placement == ("", False, ("a", "a")) and used == [1]


def test_the_numpy_backend_selects_no_gpu(fake_cuda):
    state, used = fake_cuda
    state["gpus"] = 2
    assert select_device(_Transport(1, ["a", "a"], {"a": 2}), "numpy").note == ""
    assert used == []


def test_nccl_is_chosen_where_every_process_has_a_gpu_of_its_own_on_one_host():
    from particles.transport import choose_link
    ok, missing = (True, ""), (False, "cupy was built without NCCL")
    one_host = ("a", "a", "a", "a")
    assert choose_link("auto", "cuda", False, one_host, ok) == "nccl"
    assert choose_link("mpi", "cuda", False, one_host, ok) == "mpi"
    assert choose_link("nccl", "cuda", False, one_host, ok) == "nccl"
    # auto falls back to MPI (pinned host buffers or CUDA-aware MPI) where NCCL cannot go
    assert choose_link("auto", "cuda", True, one_host, ok) == "mpi"  # two on one GPU
    assert choose_link("auto", "numpy", False, one_host, ok) == "mpi"
    assert choose_link("auto", "cuda", False, one_host, missing) == "mpi"
    assert choose_link("auto", "cuda", False, ("a", "b"), ok) == "mpi"
    assert choose_link("nccl", "cuda", False, ("a", "b"), ok) == "nccl"  # asked: NCCL's net
    for backend, shared, nccl, words in (
            ("cuda", True, ok, "processes share a GPU"), ("numpy", False, ok, "on the host"),
            ("cuda", False, missing, "built without NCCL")):
        with pytest.raises(ValueError, match=words) as err:
            choose_link("nccl", backend, shared, one_host, nccl)
        assert str(err.value).startswith("--transport nccl: ")
        assert str(err.value).endswith("allowed: --transport auto or mpi")
    with pytest.raises(ValueError, match="allowed: auto, mpi, nccl"):
        choose_link("tcp", "cuda", False, one_host, ok)


def test_the_command_refuses_nccl_on_the_host_in_one_line(tmp_path):
    from tests.helpers.mpi import run_particles, small_scene_files
    scene = small_scene_files(tmp_path)["dem"]
    done = run_particles(2, ["run", str(scene), "--steps", "2", "--backend", "numpy", "--out",
                             str(tmp_path / "o"), "--transport", "nccl"], tmp_path)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    assert "--transport nccl: the numpy backend's arrays are on the host" in lines[0]
    auto = run_particles(2, ["run", str(scene), "--steps", "2", "--backend", "numpy", "--out",
                             str(tmp_path / "a")], tmp_path)
    assert auto.returncode == 0 and "exchange through MPI" in auto.stderr, auto.stderr
