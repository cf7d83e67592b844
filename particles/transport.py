"""MPI for a decomposed run: finding the world, and moving particle rows between processes.

``world()`` is the MPI world when this process was started by an MPI launcher with more
than one process (None otherwise; mpi4py is imported only then). ``Transport`` packs
each destination's particles into one chunk of bytes (a block per array, gathered into a
buffer the caller keeps) and swaps chunks with MPI_Alltoallv: NumPy arrays directly;
CuPy arrays directly with a CUDA-aware MPI, else through pinned host buffers. A whole
set gathered to process 0 (checkpoints) goes as rows, one per particle. Maxima reduce
with MPI_MAX, which is exact in any order.
"""
from __future__ import annotations

import ctypes
import os
import time

import numpy as np

from .grid import GROWTH

# what launchers set in each process they start: MPICH's Hydra and Slurm (PMI), Open MPI,
# PMIx
_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")
_RANK_VARIABLES = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK")


class MPIUnavailable(RuntimeError):
    """Started by an MPI launcher, but mpi4py cannot be imported."""


class SharedFailure(RuntimeError):
    """An error one process met, raised on every process with the same line (so that
    none waits for the others in a collective call that will never come)."""


class LoneFailure(RuntimeError):
    """An error this process met that its peers did not come to agree on within
    LONE_FAILURE_GRACE (they wait in another collective call): this process says its line
    and stops every process (abort_world)."""


# a process holding a failure waits this long for its peers at an agreement before it
# stops the whole run alone: a peer may still be in the step's work, never this long
LONE_FAILURE_GRACE = 60.0
_current = None  # this process's Transport, for the command's last word on an error


def launched_size() -> int:
    """The processes the launcher says it started (1 when none says so)."""
    for name in _SIZE_VARIABLES:
        value = os.environ.get(name, "")
        if value.isdigit():
            return int(value)
    return 1 if not any(os.environ.get(n) for n in _RANK_VARIABLES) else 2


def launched_rank() -> int:
    """This process's rank as the launcher numbers it (0 without a launcher)."""
    for name in _RANK_VARIABLES:
        value = os.environ.get(name, "")
        if value.isdigit():
            return int(value)
    return 0


def world():
    """The MPI world communicator of a run of several processes, or None."""
    if launched_size() <= 1:
        return None
    try:
        from mpi4py import MPI
    except ImportError as exc:
        from .deps import PACKAGES
        raise MPIUnavailable(f"started by an MPI launcher but mpi4py is not usable ({exc}); "
                             f"install it with {PACKAGES['mpi4py'].install} (MPICH's wheel "
                             f"too where the machine has no MPI), or run without mpiexec") \
            from None
    comm = MPI.COMM_WORLD
    return comm if comm.Get_size() > 1 else None


def cuda_aware() -> bool:
    """Whether MPI takes device pointers: $PARTICLES_MPI_CUDA_AWARE (0 or 1) if set, else
    MPIX_Query_cuda_support of the MPI library where it has one (MPICH, Open MPI)."""
    forced = os.environ.get("PARTICLES_MPI_CUDA_AWARE")
    if forced in ("0", "1"):
        return forced == "1"
    try:
        query = ctypes.CDLL(None).MPIX_Query_cuda_support
    except (OSError, AttributeError):
        return False
    query.restype = ctypes.c_int
    return bool(query())


def row_layout(arrays: dict) -> list[tuple[str, np.dtype, tuple[int, ...]]]:
    """(name, dtype, shape of one particle's entry) per array: the widest items first
    (so that in a chunk of blocks each block starts aligned for its dtype), then by name."""
    names = sorted(arrays, key=lambda k: (-np.dtype(arrays[k].dtype).itemsize, k))
    return [(k, np.dtype(arrays[k].dtype), tuple(arrays[k].shape[1:])) for k in names]


def pack(xp, arrays: dict, layout) -> object:
    """(n, width) uint8 rows: each particle's entries of every array, bytes as they are."""
    n = len(arrays[layout[0][0]])
    if n == 0:
        return xp.zeros((0, row_width(layout)), np.uint8)
    parts = [xp.ascontiguousarray(arrays[k]).reshape(n, -1).view(np.uint8)
             for k, _, _ in layout]
    return xp.concatenate(parts, axis=1)


def unpack(xp, rows, layout) -> dict:
    out, at = {}, 0
    n = rows.shape[0]
    for name, dtype, shape in layout:
        width = dtype.itemsize * int(np.prod(shape, dtype=np.int64))
        piece = xp.ascontiguousarray(rows[:, at:at + width])
        out[name] = piece.view(dtype).reshape((n,) + shape)
        at += width
    return out


def row_width(layout) -> int:
    return sum(_entry_bytes(d, s) for _, d, s in layout)


def _entry_bytes(dtype, shape) -> int:
    return dtype.itemsize * int(np.prod(shape, dtype=np.int64))


# chunks of blocks start at multiples of this many bytes (the widest item, and then some)
CHUNK_ALIGN = 16


def chunk_offsets(counts, width: int) -> tuple[np.ndarray, int]:
    """Where each destination's (or source's) chunk of ``counts[r]`` particles starts in
    a flat buffer (bytes, each aligned to CHUNK_ALIGN), and the bytes they span."""
    sizes = (np.asarray(counts, dtype=np.int64) * width + CHUNK_ALIGN - 1) // CHUNK_ALIGN \
        * CHUNK_ALIGN
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    return starts, int(sizes.sum())


def pack_blocks(xp, out, arrays: dict, layout, index) -> None:
    """The particles ``index`` of ``arrays`` into the flat uint8 ``out`` (len(index) *
    width bytes, aligned) as one block per array in layout order: gathered straight
    into place (take with out), no array allocated."""
    k, at = len(index), 0
    for name, dtype, shape in layout:
        width = k * _entry_bytes(dtype, shape)
        xp.take(arrays[name], index, axis=0,
                out=out[at:at + width].view(dtype).reshape((k,) + shape))
        at += width


def blocks_of(flat, count: int, layout) -> dict:
    """Views of the blocks of ``count`` particles packed by pack_blocks at ``flat``."""
    out, at = {}, 0
    for name, dtype, shape in layout:
        width = count * _entry_bytes(dtype, shape)
        out[name] = flat[at:at + width].view(dtype).reshape((count,) + shape)
        at += width
    return out


# how the particles' bytes and the device's maxima travel: "auto" takes NCCL where every
# process has a GPU of its own on one host, else MPI
LINKS = ("auto", "mpi", "nccl")


def nccl_status() -> tuple[bool, str]:
    """(usable, why not): whether cupy's NCCL binding is there."""
    try:
        from cupy.cuda import nccl
    except Exception as exc:  # noqa: BLE001 - no cupy, or a cupy built without NCCL
        return False, f"cupy.cuda.nccl cannot be imported ({exc})"
    if not getattr(nccl, "available", False):
        return False, "cupy was built without NCCL"
    return True, ""


def choose_link(asked: str, backend_name: str, shared_gpu: bool, hosts, nccl: tuple) -> str:
    """The link a run takes (LINKS): "nccl" where asked or, for "auto", where the arrays
    are on GPUs, no two processes share one (NCCL refuses that), all are on one host and
    NCCL is usable on every process (``nccl``: (usable, why not) of the first that is
    not); else "mpi". ValueError where "nccl" is asked and cannot be."""
    if asked not in LINKS:
        raise ValueError(f"--transport {asked!r}: allowed: {', '.join(LINKS)}")
    if asked == "mpi":
        return "mpi"
    problem = None
    if backend_name != "cuda":
        problem = f"the {backend_name} backend's arrays are on the host"
    elif shared_gpu:
        problem = "processes share a GPU, and NCCL takes one process per GPU"
    elif not nccl[0]:
        problem = nccl[1]
    if asked == "nccl":
        if problem:
            raise ValueError(f"--transport nccl: {problem}; allowed: --transport auto or mpi")
        return "nccl"
    return "mpi" if problem or len(set(hosts)) > 1 else "nccl"


class NcclLink:
    """Device buffers between the processes through NCCL (cupy.cuda.nccl), MPI only to
    broadcast the communicator's unique id: the exchange's bytes as grouped send and
    receive pairs, the maxima as an all-reduce, both on the current stream (no wait for
    the device in between)."""

    def __init__(self, comm, rank: int, size: int):
        from cupy.cuda import nccl
        self.nccl = nccl
        uid = comm.bcast(nccl.get_unique_id() if rank == 0 else None, root=0)
        self.comm = nccl.NcclCommunicator(size, uid, rank)
        self.rank, self.size = rank, size

    def alltoallv(self, send, scounts, sdispl, recv, rcounts, rdispl) -> None:
        import cupy
        stream = cupy.cuda.get_current_stream().ptr
        nccl, me = self.nccl, self.rank
        if scounts[me]:  # its own bytes: a copy on the device
            recv[rdispl[me]:rdispl[me] + rcounts[me]] = send[sdispl[me]:sdispl[me] + scounts[me]]
        nccl.groupStart()
        try:
            for r in range(self.size):
                if r == me:
                    continue
                if scounts[r]:
                    self.comm.send(send.data.ptr + int(sdispl[r]), int(scounts[r]),
                                   nccl.NCCL_UINT8, r, stream)
                if rcounts[r]:
                    self.comm.recv(recv.data.ptr + int(rdispl[r]), int(rcounts[r]),
                                   nccl.NCCL_UINT8, r, stream)
        finally:
            nccl.groupEnd()

    def allreduce_max(self, array) -> None:
        import cupy
        kinds = {np.dtype(np.uint32): self.nccl.NCCL_UINT32,
                 np.dtype(np.uint64): self.nccl.NCCL_UINT64}
        if np.dtype(array.dtype) not in kinds or not array.flags.c_contiguous:
            raise TypeError(f"NCCL's maximum takes contiguous uint32 or uint64, got "
                            f"{array.dtype}")
        self.comm.allReduce(array.data.ptr, array.data.ptr, int(array.size),
                            kinds[np.dtype(array.dtype)], self.nccl.NCCL_MAX,
                            cupy.cuda.get_current_stream().ptr)


class Transport:
    """The collective operations a decomposed run needs, over ``comm`` (mpi4py); device
    buffers through ``link`` where one is set (use_nccl), else MPI."""

    def __init__(self, comm):
        from mpi4py import MPI
        self.MPI = MPI
        self.comm = comm
        self.rank = comm.Get_rank()
        self.size = comm.Get_size()
        self.cuda_aware = cuda_aware()
        self._pinned: dict[str, np.ndarray] = {}
        self.bytes_sent = 0  # this process's rows sent to others, for the measurements
        self.link = None  # NcclLink for device buffers, else MPI
        self.link_name = "mpi"
        # failures are agreed on over a communicator of their own: a process waiting
        # there for peers that wait in another collective call matches none of theirs
        self._agreement = comm.Dup()
        self._last_word = comm.Dup()  # met_alone's barrier, apart from any agreement
        global _current
        _current = self

    def close(self) -> None:
        """Free the agreements' communicators (a script that makes a Transport per run)."""
        global _current
        for comm in (self._agreement, self._last_word):
            comm.Free()
        if _current is self:
            _current = None

    def use_nccl(self) -> None:
        """Device buffers through NCCL from now on (collective: every process calls it)."""
        self.link = NcclLink(self.comm, self.rank, self.size)
        self.link_name = "nccl"

    @property
    def is_root(self) -> bool:
        return self.rank == 0

    def _host_buffer(self, key: str, nbytes: int) -> np.ndarray:
        """A pinned host buffer of at least ``nbytes``, kept for the next step."""
        buf = self._pinned.get(key)
        if buf is None or buf.nbytes < nbytes:
            import cupyx
            buf = cupyx.empty_pinned(max(nbytes + int(nbytes * GROWTH), 1 << 20),
                                     dtype=np.uint8)
            self._pinned[key] = buf
        return buf[:nbytes]

    def alltoall_counts(self, counts) -> np.ndarray:
        """Each process's count for this one (host ints, one per process)."""
        return np.array(self.comm.alltoall([int(c) for c in counts]), dtype=np.int64)

    def alltoallv(self, xp, send, scounts, sdispl, recv, rcounts, rdispl) -> None:
        """MPI_Alltoallv of bytes between flat uint8 buffers of ``xp`` (counts and
        displacements in bytes, host ints): device buffers directly with a CUDA-aware
        MPI, else staged through pinned host buffers kept from step to step."""
        scounts, sdispl = np.asarray(scounts, np.int64), np.asarray(sdispl, np.int64)
        rcounts, rdispl = np.asarray(rcounts, np.int64), np.asarray(rdispl, np.int64)
        self.bytes_sent += int(scounts.sum() - scounts[self.rank])
        if xp is np:
            self._alltoallv(send, scounts, sdispl, recv, rcounts, rdispl)
            return
        if self.link is not None:
            self.link.alltoallv(send, scounts, sdispl, recv, rcounts, rdispl)
            return
        if not self.cuda_aware:
            host_send, host_recv, got = self._staged(send, scounts, sdispl, rcounts, rdispl)
            self._alltoallv(host_send, scounts, sdispl, host_recv, rcounts, rdispl)
            if got:
                recv[:got].set(host_recv)
            return
        xp.cuda.get_current_stream().synchronize()
        self._alltoallv(send, scounts, sdispl, recv, rcounts, rdispl)

    def ialltoallv(self, xp, send, scounts, sdispl, recv, rcounts, rdispl) -> Pending:
        """alltoallv posted, not waited for: MPI_Ialltoallv of the host buffers (or of
        device buffers with a CUDA-aware MPI, the device drained first), the pinned
        staging copied in by ``wait()``; NCCL's grouped pairs are queued on the stream
        (ordered with the kernels queued after them), so ``wait()`` has nothing left."""
        scounts, sdispl = np.asarray(scounts, np.int64), np.asarray(sdispl, np.int64)
        rcounts, rdispl = np.asarray(rcounts, np.int64), np.asarray(rdispl, np.int64)
        if xp is not np and self.link is not None:
            self.alltoallv(xp, send, scounts, sdispl, recv, rcounts, rdispl)
            return Pending(None)
        self.bytes_sent += int(scounts.sum() - scounts[self.rank])
        byte = self.MPI.BYTE
        if xp is np or self.cuda_aware:
            if xp is not np:
                xp.cuda.get_current_stream().synchronize()
            return Pending(self.comm.Ialltoallv(
                [send, (scounts.tolist(), sdispl.tolist()), byte],
                [recv, (rcounts.tolist(), rdispl.tolist()), byte]))
        host_send, host_recv, got = self._staged(send, scounts, sdispl, rcounts, rdispl)
        request = self.comm.Ialltoallv([host_send, (scounts.tolist(), sdispl.tolist()), byte],
                                       [host_recv, (rcounts.tolist(), rdispl.tolist()), byte])

        def arrived():
            if got:
                recv[:got].set(host_recv)
        return Pending(request, arrived)

    def alltoall_values(self, values) -> list:
        """Each process's value for this one (small host objects, one per process)."""
        return self.comm.alltoall(list(values))

    def _staged(self, send, scounts, sdispl, rcounts, rdispl):
        """The pinned host buffers of an exchange staged through the host, ``send``'s bytes
        copied into the first; and how many bytes the second will hand back."""
        sent = int((sdispl + scounts).max(initial=0))
        got = int((rdispl + rcounts).max(initial=0))
        host_send = self._host_buffer("send", sent)
        if sent:
            send[:sent].get(out=host_send)
        return host_send, self._host_buffer("recv", got), got

    def _alltoallv(self, send, scounts, sdispl, recv, rcounts, rdispl) -> None:
        byte = self.MPI.BYTE
        self.comm.Alltoallv([send, (scounts.tolist(), sdispl.tolist()), byte],
                            [recv, (rcounts.tolist(), rdispl.tolist()), byte])

    def allreduce_max_inplace(self, array) -> None:
        """Element-wise maximum over the processes, written back into ``array`` (of
        unsigned ordered bits: the maximum is the same in any order)."""
        if self.link is not None and not isinstance(array, np.ndarray):
            self.link.allreduce_max(array)
            return
        host = array.get() if hasattr(array, "get") else array
        out = np.empty_like(host)
        self.comm.Allreduce(np.ascontiguousarray(host), out, op=self.MPI.MAX)
        array[...] = _to_backend(array, out)

    def sum_int(self, values: np.ndarray) -> np.ndarray:
        """Element-wise sum of int64 arrays (exact)."""
        values = np.ascontiguousarray(values, dtype=np.int64)
        out = np.empty_like(values)
        self.comm.Allreduce(values, out, op=self.MPI.SUM)
        return out

    def agree(self, action, *args, **kwargs):
        """``action(*args, **kwargs)`` here, then one collective call: if it raised on
        any process, every process raises SharedFailure with the first one's line
        (process and error); else its result. Wraps every local part of a run that
        the processes meet again in a collective (files written, checkpoints read)."""
        failure, result = None, None
        try:
            result = action(*args, **kwargs)
        except LoneFailure:
            raise
        except Exception as exc:  # noqa: BLE001 - told to every process, raised by all
            failure = self.failure_line(exc)
        failures = [f for f in self.settle(failure, line=failure)[0] if f is not None]
        if failures:
            raise SharedFailure(failures[0])
        return result

    def failure_line(self, exc: Exception) -> str:
        """The line naming this process and the error (a shared one's as it came)."""
        return str(exc) if isinstance(exc, SharedFailure) else \
            f"process {self.rank}: {type(exc).__name__}: {exc}"

    def settle(self, failure=None, value: int = 0, line: str = "") -> tuple[list, list]:
        """(every process's ``failure``, None where it had none; every process's int
        ``value``), one agreement of all (collective). A process with a failure waits
        for the others at most LONE_FAILURE_GRACE seconds, then raises LoneFailure with
        ``line``: they are waiting in another collective call and would never come."""
        mine = np.array([failure is not None, int(value)], dtype=np.int64)
        every = np.empty((self.size, 2), dtype=np.int64)
        request = self._agreement.Iallgather(mine, every)
        if failure is None:
            request.Wait()
        elif not _completes(request, LONE_FAILURE_GRACE):
            raise LoneFailure(line or str(failure))
        failures = self._agreement.allgather(failure) if every[:, 0].any() else \
            [None] * self.size
        return failures, every[:, 1].tolist()

    def allgather(self, value) -> list:
        return self.comm.allgather(value)

    def bcast(self, value):
        return self.comm.bcast(value, root=0)

    def barrier(self) -> None:
        self.comm.Barrier()

    def gather_rows(self, xp, rows, width: int):
        """Every process's rows to process 0 (in process order); None elsewhere."""
        host = rows.get() if hasattr(rows, "get") else np.ascontiguousarray(rows)
        counts = np.array(self.comm.allgather(int(host.shape[0])), dtype=np.int64)
        recv = np.empty((int(counts.sum()), width), dtype=np.uint8) if self.is_root else None
        displ = np.concatenate([[0], np.cumsum(counts)[:-1]]) * width
        self.comm.Gatherv(host, [recv, ((counts * width).tolist(), displ.tolist()),
                                 self.MPI.BYTE] if self.is_root else None, root=0)
        return recv


def _completes(request, seconds: float) -> bool:
    """Whether the MPI request completes within ``seconds`` (polled)."""
    end = time.monotonic() + seconds
    while not request.Test():
        if time.monotonic() > end:
            return False
        time.sleep(0.001)
    return True


def met_alone(exc: Exception) -> bool:
    """At the end of a command that failed with ``exc``: whether this process met it
    alone (its peers wait in a collective call), so that it must say its line and stop
    the run (abort_world). Every process that failed comes to one barrier; those that
    meet there within LONE_FAILURE_GRACE all failed and stop as one. False outside a
    decomposed run."""
    if isinstance(exc, LoneFailure):
        return True
    if _current is None:
        return False
    return not _completes(_current._last_word.Ibarrier(), LONE_FAILURE_GRACE)


def abort_world(code: int) -> None:
    """Stop every process of the run with exit status ``code`` (MPI_Abort)."""
    _current.comm.Abort(code)


class Pending:
    """A posted exchange: ``wait()`` blocks until its bytes are in the receive buffer."""

    def __init__(self, request, then=None):
        self.request, self.then = request, then

    def wait(self) -> None:
        if self.request is not None:
            self.request.Wait()
            self.request = None
        if self.then is not None:
            self.then()
            self.then = None


def _to_backend(like, host: np.ndarray):
    """``host`` as an array of ``like``'s module (NumPy, or CuPy on the device)."""
    if isinstance(like, np.ndarray):
        return host
    import cupy
    return cupy.asarray(host)
