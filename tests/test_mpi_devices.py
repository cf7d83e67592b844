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
        notes.append(select_device(_Transport(rank, hosts, {"a": 2, "b": 2}), "cuda"))
    assert used == [0, 1, 0, 1, 0]  # local ranks 0, 1 on a; 0, 1, 2 on b
    # host a has a GPU per process, b does not: one note, the same on every process
    assert set(notes) == {"processes share GPUs on b (2 GPUs for 3 processes)"}
    used.clear()
    state["gpus"] = 4
    assert select_device(_Transport(1, ["a", "a"], {"a": 4}), "cuda") == ""
    assert used == [1]


def test_the_numpy_backend_selects_no_gpu(fake_cuda):
    state, used = fake_cuda
    state["gpus"] = 2
    assert select_device(_Transport(1, ["a", "a"], {"a": 2}), "numpy") == ""
    assert used == []
