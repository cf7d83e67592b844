"""The exchange staged through host buffers (device buffers and an MPI that does not take
device pointers), on one process with stand-ins for the device arrays and the pinned
buffers: the bytes sent arrive, blocking and posted, and the buffers are kept."""
from __future__ import annotations

import numpy as np
import pytest

MPI = pytest.importorskip("mpi4py.MPI")


class _Device:
    """What the staging uses of a cupy array: slices, ``get(out=)`` and ``set()``."""

    def __init__(self, host: np.ndarray):
        self.host = host

    def __getitem__(self, key):
        return _Device(self.host[key])

    def get(self, out):
        out[...] = self.host

    def set(self, host):
        self.host[...] = host


class _Stream:
    def synchronize(self):
        pass


class _Xp:  # not NumPy: the device path; its stream only for the CUDA-aware branch
    class cuda:
        get_current_stream = staticmethod(lambda: _Stream())


def _transport():
    from particles.transport import Transport
    t = Transport(MPI.COMM_SELF)
    t.cuda_aware = False
    made = []

    def host_buffer(key, nbytes):  # pageable in place of pinned: no cupy here
        buf = t._pinned.get(key)
        if buf is None or buf.nbytes < nbytes:
            buf = t._pinned[key] = np.empty(max(nbytes, 1), np.uint8)
            made.append(key)
        return buf[:nbytes]
    t._host_buffer = host_buffer
    return t, made


@pytest.mark.parametrize("posted", [False, True], ids=["alltoallv", "ialltoallv"])
def test_a_staged_exchange_delivers_the_bytes_and_keeps_its_buffers(posted):
    t, made = _transport()
    rng = np.random.default_rng()
    for size in (96, 40, 0):  # the buffers of the first exchange serve the smaller ones
        data = rng.integers(0, 256, size + 8, dtype=np.uint8)
        recv = np.full(size + 8, 0xEE, np.uint8)
        counts, displ = [size], [0]
        if posted:
            t.ialltoallv(_Xp, _Device(data), counts, displ, _Device(recv), counts, displ).wait()
        else:
            t.alltoallv(_Xp, _Device(data), counts, displ, _Device(recv), counts, displ)
        assert recv[:size].tobytes() == data[:size].tobytes()
        assert (recv[size:] == 0xEE).all()  # nothing past the bytes received
    assert sorted(made) == ["recv", "send"]
    assert t.bytes_sent == 0  # nothing to other processes
