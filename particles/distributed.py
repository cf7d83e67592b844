"""A scene's model stepped by several MPI processes, with the bits of one process.

``DistributedSimulation(scene, backend, transport)`` has Simulation's face (stepping,
frames, diagnostics, checkpoints). Each process owns the particles of one slab of
the global grid (decomposition.py) and holds them in global-id order. One step:

1. swap rows (transport.py): to each process the particles it now owns (the ones that
   left a slab migrate) and those within the halo depth of its slab;
2. merge what arrived by global id, so that within a cell the model visits its
   neighbours in the order a one-process run does (its sort is stable);
3. the model's own step on owned + halo particles; its global maxima (SPH's dt) over
   owned particles only, reduced with MPI_MAX (Model.owned, Model.allreduce_max);
4. keep the owned particles; stop everywhere if one crossed more cells than the halo
   allows, or if a check failed on any process.

The halo is as deep as the step's chain of neighbour stages (Model.halo_stages), so
every owned particle's result is the one-process result, bit for bit. The slab
boundaries move to balance the particle counts when the imbalance passes a threshold;
that changes who computes a particle, never what it gets.
"""
from __future__ import annotations

import math
import socket
import time
from typing import NamedTuple

import numpy as np

from .decomposition import CELLS_MOVED_PER_STEP, Slabs, halo_depth
from .grid import GROWTH
from .models.sph.system import SPHDivergence
from .params import params_bytes
from .simulation import CheckpointError, Simulation, read_checkpoint, write_checkpoint
from .transport import (
    LINKS,
    LoneFailure,
    Pending,
    Transport,
    blocks_of,
    choose_link,
    chunk_offsets,
    nccl_status,
    pack,
    pack_blocks,
    row_layout,
    row_width,
    unpack,
    world,
)

# the slabs are recut when the fullest holds this much more than the mean (checked every
# BALANCE_EVERY steps)
BALANCE_THRESHOLD = 1.2
BALANCE_EVERY = 20
# the device's checks are read this often where the model names no period of its own
CHECK_EVERY = 20
# the exchange's cost, split: the rows gathered into chunks (with the counts swapped),
# the transfer (the blocking MPI_Alltoallv, or only its posting with overlap), the wait
# for it after the interior's step was queued (overlap), and the merge by id with the
# hand-over to the model
EXCHANGE_PARTS = ("pack", "transfer", "wait", "unpack")


def open_simulation(scene, backend: str = "auto", cuda_graph: bool = True,
                    link: str = "auto", overlap: bool = False):
    """The scene's Simulation: a DistributedSimulation when started by an MPI launcher
    with more than one process (``link``: transport.LINKS; ``overlap``: see
    DistributedSimulation), else the one-process Simulation."""
    if link not in LINKS:
        raise ValueError(f"--transport {link!r}: allowed: {', '.join(LINKS)}")
    comm = world()
    if comm is None:
        return Simulation(scene, backend, cuda_graph=cuda_graph)
    return DistributedSimulation(scene, backend, Transport(comm), link=link, overlap=overlap,
                                 cuda_graph=cuda_graph)


def device_for(local_rank: int, local_size: int, gpus: int) -> tuple[int, bool]:
    """(the GPU process ``local_rank`` of the ``local_size`` on its host takes, whether
    processes share GPUs there): GPU local_rank mod gpus, so that each has its own where
    the host has as many GPUs as processes."""
    if gpus < 1:
        raise ValueError("no GPU to select")
    return local_rank % gpus, local_size > gpus


class Placement(NamedTuple):
    """Where the processes run: a note for the run's header where the processes of a host
    share its GPUs (empty otherwise), whether any do, and each process's host."""
    note: str
    shared: bool
    hosts: tuple


def select_device(transport: Transport, backend: str) -> Placement:
    """Give each process of a host its own GPU (process i of a host, by MPI's split of the
    processes sharing memory: GPU i mod count); every process learns if one has none, so
    that all stop with the same line."""
    if backend not in ("cuda", "auto"):
        hosts = tuple(transport.allgather(socket.gethostname()))
        return Placement("", False, hosts)
    try:  # the device chosen before anything makes a context (on GPU 0 by default)
        import cupy
        count = cupy.cuda.runtime.getDeviceCount()
    except Exception:  # noqa: BLE001 - no cupy, no driver, no device: cuda_status says which
        count = 0
    shared = False
    if count:
        local = transport.comm.Split_type(transport.MPI.COMM_TYPE_SHARED)
        device, shared = device_for(local.Get_rank(), local.Get_size(), count)
        cupy.cuda.Device(device).use()
    from .backends import cuda_status
    usable, reason = cuda_status()
    reports = transport.allgather((usable, socket.gethostname(), reason, shared, count))
    missing = [(r, host, why) for r, (ok, host, why, _, _) in enumerate(reports) if not ok]
    if backend == "cuda" and missing:
        r, host, why = missing[0]
        raise RuntimeError(f"process {r} on {host} has no usable GPU for --backend cuda ({why})"
                           f"; allowed: a GPU on every host for its processes to share, or "
                           f"--backend numpy")
    hosts = tuple(rep[1] for rep in reports)
    crowded = sorted({(host, gpus) for _, host, _, shared, gpus in reports if shared})
    if not crowded or missing:
        return Placement("", bool(crowded), hosts)
    where = ", ".join(f"{host} ({gpus} GPU{'s' if gpus > 1 else ''} for "
                      f"{sum(1 for rep in reports if rep[1] == host)} processes)"
                      for host, gpus in crowded)
    return Placement(f"processes share GPUs on {where}", True, hosts)


class DistributedSimulation(Simulation):
    """One scene over ``transport.size`` processes (see the module docstring).

    ``overlap``: each step's exchange is posted, not waited for; the model steps the
    interior (owned particles further from every face than anything that arrives can
    reach) while the rows travel, then the boundary (the rest of the owned, with every
    particle they read) once they are in. Each particle's step is still computed from
    all the particles it reads in global-id order, so the bits stay one process's; the
    particles within two halo depths of a face are stepped twice (once kept). Only for
    a model whose step has no global reduction in its middle (Model.interior_first).

    ``cuda_graph``: such a model's step (between exchanges) is replayed as a CUDA graph
    per process. What a graph bakes in must stay: the buffers do (held at a capacity),
    but the count changes every step, so the rows handed to the model are padded to
    its capacity with stand-ins in a column of cells no particle of the step reads
    (Slabs.padding_column); the graph is captured again only when the capacity grows
    or the slabs move. ``pad``: pad the rows where graphs run (None), always (True:
    the CPU's check of the logic) or never.
    """

    _timing = False  # timed_advance under way: the exchange's parts are timed

    def __init__(self, scene, backend: str, transport: Transport,
                 balance_threshold: float = BALANCE_THRESHOLD,
                 balance_every: int = BALANCE_EVERY, link: str = "auto",
                 overlap: bool = False, cuda_graph: bool = True, pad: bool | None = None):
        self.transport = t = transport
        placement = select_device(t, backend)
        self.scene = scene
        self._n = n = int(scene.num_particles)
        # this process builds its share of the ids alone (all of them where some share
        # would be empty); a CUDA graph only for a step that does not talk to the other
        # processes in its middle
        self._share = share_of(n, t.size, t.rank)
        from .scene.scene import MODEL_CLASSES
        graphs = bool(cuda_graph) and MODEL_CLASSES[scene.model].interior_first
        self.model = model = t.agree(scene.create_model, backend, cuda_graph=graphs,
                                     part=self._share if n >= t.size else None,
                                     grid_window=True)
        if model.num_particles == n:
            self._share = (0, n)
        model.params.numBodies = n  # the one-process parameters, but for the grid's window
        names = t.allgather(model.backend_name)
        if len(set(names)) > 1:
            raise RuntimeError(f"the processes run on different backends ({names}); allowed: "
                               f"one backend for all (name it with --backend)")
        usable = t.allgather(nccl_status() if model.backend_name == "cuda" else (False, ""))
        failing = [u for u in usable if not u[0]]
        if choose_link(link, model.backend_name, placement.shared, placement.hosts,
                       failing[0] if failing else (True, "")) == "nccl":
            t.agree(t.use_nccl)
        if getattr(getattr(model, "scene", None), "static", False):
            raise ValueError(f"scene {scene.name!r} is static (one evaluation of the initial "
                             f"state); it runs on one process")
        self.overlap = bool(overlap)
        if self.overlap and not getattr(model, "interior_first", False):
            raise ValueError(f"--overlap: scene {scene.name!r} ({model.frame_metadata()['model']}) "
                             f"reduces over every process in the middle of its step (its time "
                             f"step), so its interior cannot go ahead of the halo; allowed: "
                             f"--overlap with DEM scenes, or no --overlap")
        self.padded = bool(model.grid.capture.active if pad is None else pad) and \
            model.interior_first
        self._pad_column, self._pad_rows, self._captures = None, None, [None, 0, 0]
        origin, cell, sides = model.grid_geometry()
        self.global_sides = tuple(int(v) for v in sides)
        self.depth = halo_depth(model.halo_stages())
        # each window within the cells the model's hash holds: 2^24, or 2^31 where the
        # domain's cells made it hash in 32 bits (a domain within 2^24 is cut as before)
        self.slabs = Slabs(origin, cell, sides, model.periodic_axes, t.size, self.depth,
                           model.grid.max_cells)
        self.balance_threshold = float(balance_threshold)
        self.balance_every = int(balance_every)
        model.allreduce_max = self._allreduce_max
        self._reductions = 0  # the model's reductions made in the present step
        self._check = getattr(model, "check", None)
        # the device's checks (SPH's record, the cells a particle crossed) are read every
        # check_every steps as on one process, and after each advance(), by every process
        # alike; a Python exception on a process is told to all after every step
        self.check_every = int(getattr(model, "check_every", 0) or CHECK_EVERY)
        if hasattr(model, "check_every"):
            model.check_every = 0
        self._most_moved = None  # on the device: the most cells crossed since the last read
        self.backend_note = (f"{model.backend_note}; {t.size} MPI processes, slabs along "
                             f"{'xyz'[self.slabs.axis]}, halo {self.depth} cells, "
                             f"{self._link_note()}"
                             + ("; overlap: the interior stepped while the halo travels"
                                if self.overlap else "")
                             + (f"; {placement.note}" if placement.note else ""))
        self._started = False
        self._distribute(dict(model.particle_arrays()), self._share)
        self.halo_particles = 0  # of this process, at the last step
        self.migrated = 0  # particles that came to this process from another, in all
        self.rebalances = 0  # times the slab boundaries moved
        self._halo_total = 0
        self._timing = False
        self.exchange_seconds = 0.0  # in the exchange (its parts summed) in timed_advance
        self.exchange_parts = dict.fromkeys(EXCHANGE_PARTS, 0.0)  # its split, while timing
        self.exchange_split = dict.fromkeys(EXCHANGE_PARTS, 0.0)  # per step, timed_advance's
        self.interior_particles = 0  # stepped ahead of the halo (overlap), in all

    # -- description -----------------------------------------------------------------
    def _link_note(self) -> str:
        t = self.transport
        if t.link_name == "nccl":
            return "exchange through NCCL"
        if self.model.backend_name != "cuda":
            return "exchange through MPI"
        return "exchange through MPI, " + ("device buffers (CUDA-aware)" if t.cuda_aware else
                                           "pinned host buffers")

    @property
    def is_root(self) -> bool:
        return self.transport.is_root

    @property
    def num_particles(self) -> int:
        return self._n

    @property
    def backend_note(self) -> str:
        return self._note

    @backend_note.setter
    def backend_note(self, value: str) -> None:
        self._note = value

    @property
    def owned_count(self) -> int:
        return int(len(self._owned["id"]))

    # -- the particles -------------------------------------------------------------------
    def _xp(self):
        return self.model.backend.xp

    def _distribute(self, arrays: dict, share: tuple[int, int]) -> None:
        """Own this process's part of the whole set, from the ids ``share`` (lo, hi) this
        process holds in ``arrays`` (of the scene's initial state or a checkpoint's; the
        shares of all processes cover every id once): the slabs are balanced for the
        whole set's cell counts (summed over the processes) and each row goes to its
        owner in one exchange."""
        xp, t, slabs = self._xp(), self.transport, self.slabs
        lo, hi = share
        whole = (lo, hi) == (0, self._n)  # every process holds every particle

        def prepare():  # what each process does alone is agreed on before the next call
            if len(arrays["position"]) != hi - lo:
                raise RuntimeError(f"process {t.rank} holds {len(arrays['position'])} "
                                   f"particles for the ids {lo}..{hi - 1}")
            rows = {k: xp.asarray(v) for k, v in arrays.items()}
            rows["id"] = xp.arange(lo, hi, dtype=np.int64)
            self._layout = row_layout(rows)
            self._width = row_width(self._layout)
            self.buffers = ExchangeBuffers(xp, self._layout)
            self._phantom = {k: v[:1].copy() for k, v in rows.items()}
            self._phantom["id"][...] = -1
            cells = slabs.cell_of(xp, rows["position"])
            return rows, cells, slabs.counts(xp, cells)
        arrays, cells, counts = t.agree(prepare)
        counts = counts if whole else t.sum_int(counts)
        slabs.rebalance(counts)
        self._check_memory(counts)
        owner = t.agree(slabs.owner, xp, cells)
        came = None if whole else \
            self._swap(arrays, [xp.nonzero(owner == r)[0] for r in range(t.size)])[0]

        def adopt():
            if whole:
                mine = xp.nonzero(owner == t.rank)[0]
                own = self.buffers.rows("own", len(mine))
                for k, v in arrays.items():
                    xp.take(v, mine, axis=0, out=own[k])
            else:
                own = self.buffers.rows("own", sum(len(c["id"]) for c in came))
                at = 0  # in process order; each one's rows in id order, below the next's
                for c in came:
                    for k, v in c.items():
                        own[k][at:at + len(v)] = v
                    at += len(c["id"])
                if len(own["id"]) > 1 and not bool((own["id"][1:] > own["id"][:-1]).all()):
                    raise RuntimeError(f"process {t.rank} received its particles out of id "
                                       f"order")
            self._owned = own
            self._fit_grid()
        t.agree(adopt)

    def _check_memory(self, counts: np.ndarray) -> None:
        """Before the step's buffers are allocated: each process's need for the whole run
        (its slab and halo as now cut, from the whole set's counts per cell) against the
        free memory of its GPU (or host), the needs of processes sharing one summed; one
        line naming the first process that would not fit, raised on every process."""
        t, model = self.transport, self.model
        needs = [share_need(self.slabs, counts, r, model.grid.bytes_per_particle, self._width,
                            self.padded) for r in range(t.size)]
        free, where = model.backend.available_memory()
        held = int(sum(a.nbytes for a in model.device_arrays()))
        places = t.allgather((memory_place(model.backend), free + held, where))
        line = memory_shortfall(needs, places)
        if line is not None:
            raise MemoryError(line)

    def _fit_grid(self) -> None:
        """Hash into this process's window of the global grid (Slabs.window)."""
        sides = self.slabs.window(self.transport.rank)
        limit = self.slabs.limit
        if int(np.prod(sides)) > limit:  # the slabs are cut so that it never is
            raise RuntimeError(f"process {self.transport.rank}'s window {sides} of the grid "
                               f"holds more than {limit} cells")
        rank, axis = self.transport.rank, self.slabs.axis
        column = None
        if self.padded:
            margin, inside = self._padding_margin(), self._inside_box(axis, 0.25)
            column = self.slabs.padding_column(rank, sides[axis], margin, inside)
            wider = list(sides)
            wider[axis] = 2 * sides[axis]
            if column is None and wider[axis] < self.global_sides[axis] and \
                    int(np.prod(wider)) <= limit:
                # a window twice as wide (still a window) keys the same cells apart and
                # leaves room
                column = self.slabs.padding_column(rank, wider[axis], margin, inside)
                sides = tuple(wider) if column is not None else sides
            self._pad_rows = None
        self._pad_column = column
        self.model.set_grid_sides(sides)

    def whole_params(self):
        """The model's SimParams as one process holds them: the global grid, N bodies."""
        p = self.model.params.copy()
        p.gridSize = type(p.gridSize)(*self.global_sides)
        p.numCells = int(np.prod(self.global_sides))
        p.numBodies = self._n
        return p

    def _gather_whole(self) -> dict | None:
        """Every particle, in global-id order, on process 0 (host arrays); None elsewhere."""
        xp = self._xp()
        rows = self.transport.gather_rows(xp, pack(xp, self._owned, self._layout), self._width)
        if rows is None:
            return None
        whole = unpack(np, rows, self._layout)
        order = np.argsort(whole["id"], kind="stable")
        whole = {k: v[order] for k, v in whole.items()}
        if not np.array_equal(whole["id"], np.arange(self._n)):
            raise RuntimeError(f"the processes hold {len(whole['id'])} particles, not each of "
                               f"the {self._n} once")
        return whole

    # -- stepping ------------------------------------------------------------------------
    def step(self) -> float:
        self.advance(1)
        return self.last_dt

    def advance(self, count: int = 1) -> None:
        count = int(count)
        for k in range(count):
            self._step_once(last=k == count - 1)

    def _lap(self, part: str, t0: float, sync: bool = True) -> float:
        """While timing: the seconds since ``t0`` (the device drained first, unless
        ``sync`` is off) added to the exchange's ``part``; returns the time now."""
        if not self._timing:
            return t0
        if sync:
            self.model.synchronize()
        now = time.perf_counter()
        self.exchange_parts[part] += now - t0
        return now

    def _step_once(self, last: bool = True) -> None:
        """One step; whatever fails on a process on the way (outside the model's step as
        inside it) is told to every process at the step's agreement, and all raise it."""
        self._started = True
        read = last or (self.model.steps + 1) % self.check_every == 0
        self._flight = None  # how far the step's exchange went (for _catch_up)
        self._agreed = False  # the agreement before a model step that reduces in its middle
        self._told = False  # a failure agreed on: raised by every process alike
        try:
            kept, start_cells, failure = self._step_local(read)
        except LoneFailure:
            raise
        except Exception as exc:  # noqa: BLE001 - told to every process, raised by all
            if self._told:
                raise
            kept, start_cells, failure = None, None, self._failure_of(exc)
            self._catch_up(failure)
        self._finish_step(kept, start_cells, read, failure)

    def _failure_of(self, exc: Exception) -> tuple:
        return (self.model.steps + 1, -1, None, None,
                f"process {self.transport.rank}: {type(exc).__name__}: {exc}")

    def _catch_up(self, failure: tuple) -> None:
        """After ``failure`` on this process in the middle of a step: the collective calls
        its peers make before the step's agreement, made here too (the exchange as far
        as it was announced, its rows no longer read; the agreement before a model step
        that reduces over every process), so that every process meets at the next one."""
        t = self.transport
        if self._flight is None:  # nothing exchanged yet: nothing sent
            empty = [np.zeros(0, dtype=np.int64)] * t.size
            self._post_swap({}, empty, [0] * t.size if self.overlap else None,
                            wait=not self.overlap)
        if self._flight[0] == "counted":  # the counts told: the bytes announced
            self._transfer(*self._flight[1:])
        self._flight[1].wait()
        if not self._agreed and self._agree_first:
            self._agree_before_model(failure)

    @property
    def _agree_first(self) -> bool:
        """Whether the step agrees on failures before the model's step: one whose step
        reduces over every process in its middle (SPH's dt), where a process that failed
        before it would leave the others waiting in that reduction."""
        return not self.overlap and not getattr(self.model, "interior_first", False)

    def _agree_before_model(self, failure) -> None:
        failures, _ = self.transport.settle(failure, line=failure[-1] if failure else "")
        self._agreed = True
        self._told = any(f is not None for f in failures)
        self._raise_failures(failures)

    def _step_local(self, read: bool):
        """The step's own work, with its exchange: (the owned particles kept, their cells
        before the step, the model's failure or None)."""
        t, xp, slabs, model = self.transport, self._xp(), self.slabs, self.model
        t0 = time.perf_counter()
        own = self._owned
        cells = slabs.cell_of(xp, own["position"])
        owner = slabs.owner(xp, cells)
        wanted = [(owner == r) | (slabs.distance(xp, cells, r) <= self.depth)
                  for r in range(t.size)]
        # only the particles another process wants are packed; this process's stay put
        index_for = [xp.nonzero(wanted[r])[0] if r != t.rank else
                     xp.zeros(0, dtype=np.int64) for r in range(t.size)]
        if self.overlap:
            return self._step_overlapped(own, cells, wanted[t.rank], index_for, read, t0)
        came, lap = self._swap(own, index_for, t0)
        local = self._merge(own, xp.nonzero(wanted[t.rank])[0], came)
        if len(local["id"]) == 0:  # a stand-in particle, never owned: the step's
            local = {k: xp.asarray(v) for k, v in self._phantom.items()}  # reductions
        start_cells = slabs.cell_of(xp, local["position"])
        mine = (slabs.owner(xp, start_cells) == t.rank) & (local["id"] >= 0)
        self.halo_particles = int(len(local["id"]) - int(mine.sum()))
        self._halo_total += self.halo_particles
        ids = local.pop("id")
        for c in came:
            arrived = slabs.owner(xp, slabs.cell_of(xp, c["position"])) == t.rank
            self.migrated += int(arrived.sum())
        self._hand_over(local, mine)
        self._lap("unpack", lap)
        if self._agree_first:
            self._agree_before_model(None)
        failure = self._advance_model(read, ids, mine)
        after = model.particle_arrays()
        keep = xp.nonzero(mine)[0]
        kept = self.buffers.rows("own", len(keep))  # the old owned rows are in ``local``
        for k, v in after.items():
            xp.take(v, keep, axis=0, out=kept[k])
        xp.take(ids, keep, axis=0, out=kept["id"])
        return kept, start_cells[mine], failure

    def _hand_over(self, arrays: dict, owned) -> None:
        """The rows a step runs on (``owned``: the mask of those it keeps) to the model,
        padded to its capacity with stand-ins where its step is a graph (see the class
        docstring); the graph is replayed only for padded rows."""
        model = self.model
        count = len(arrays["position"])
        column = self._pad_column if self.padded else None
        if column is None:
            model.owned = owned
            model.set_particle_arrays(arrays)
            model.grid.capture.enabled = False  # a new count each step: launches
            return
        capacity = model.grid.capacity
        size = count if count > capacity else capacity  # a grown one pads from the next step
        rows = self.buffers.rows("padded", size)
        fill, mask = self._padding(size)
        for k, v in arrays.items():
            rows[k][:count] = v
            rows[k][count:] = fill[k][count:]
        mask[:count] = False if owned is None else owned
        mask[count:] = False
        model.owned = mask
        model.set_particle_arrays({k: rows[k] for k in arrays})
        model.grid.capture.enabled = True

    def _padding(self, size: int) -> tuple[dict, object]:
        """The stand-in rows for a step of ``size`` rows, and a mask of as many: a copy of
        a particle at rest, spread over the cells across the padding column (a quarter
        of a cell along the axis holds 64 layers apart), made once per size."""
        if self._pad_rows is not None and self._pad_rows[0] == size:
            return self._pad_rows[1], self._pad_rows[2]
        xp, axis = self._xp(), self.slabs.axis
        origin, cell, sides = self.model.grid_geometry()
        fill = {k: xp.empty((size,) + v.shape[1:], dtype=v.dtype)
                for k, v in self._phantom.items() if k != "id"}
        for k, v in fill.items():
            v[...] = self._phantom[k][0]
            if k != "position":
                v[...] = 0
        i = np.arange(size)
        a, b = [k for k in range(3) if k != axis]
        (a0, a1), (b0, b1) = self._inside_box(a, 0.0), self._inside_box(b, 0.0)
        na, nb = max(1, a1 - a0 + 1), max(1, b1 - b0 + 1)
        pos = np.empty((size, 3), dtype=np.float64)
        pos[:, axis] = origin[axis] + (self._pad_column + 0.5 + (i // (na * nb) % 64) / 256) \
            * cell[axis]
        pos[:, a] = origin[a] + (a0 + i % na + 0.5) * cell[a]
        pos[:, b] = origin[b] + (b0 + (i // na) % nb + 0.5) * cell[b]
        fill["position"][:, :3] = xp.asarray(pos.astype(fill["position"].dtype))
        mask = xp.zeros(size, dtype=bool)
        self._pad_rows = (size, fill, mask)
        return fill, mask

    def _inside_box(self, k: int, slack: float) -> tuple[int, int]:
        """(first, last) cells along axis ``k`` whose centre, and ``slack`` of a cell
        beyond it, lies where the model's walls leave a particle of its radius be."""
        model = self.model
        origin, cell, _ = model.grid_geometry()
        lo, hi = model.extent()
        r = float(model.particle_radius)
        first = math.ceil((float(lo[k]) + r - origin[k]) / cell[k] - 0.5)
        last = math.floor((float(hi[k]) - r - origin[k]) / cell[k] - 0.5 - slack)
        return first, last

    def _padding_margin(self) -> int:
        """Keys either side of the padding column kept free: none where stand-ins at
        rest, integrated once before the step's only search, move less than a quarter
        of a cell (gravity dt^2); one otherwise (a second search after the collisions
        pushed them)."""
        model = self.model
        p, dt = model.params, float(model.timestep or 0.0) / max(1, len(model.halo_stages()))
        g = float(np.linalg.norm(p.gravity.as_array().astype(np.float64)))
        cell = float(p.cellSize.as_array()[self.slabs.axis])
        return 0 if len(model.halo_stages()) == 1 and g * dt * dt < 0.25 * cell else 1

    def _count_captures(self) -> None:
        capture = self.model.grid.capture
        seen = self._captures
        if capture is not seen[0]:  # a new grid: its own count from zero
            seen[0], seen[2] = capture, seen[2] + seen[1]
        seen[1] = capture.captures

    @property
    def captures(self) -> int:
        """The times this process's step was captured as a graph, or would have been
        where none runs (its key changed)."""
        return self._captures[1] + self._captures[2]

    def _advance_model(self, read: bool, ids, mine, steps: int | None = None):
        """One step of the model on the particles it holds (``ids``, the owned ``mine``);
        the failure to tell every process, or None. ``steps``: the model's clock set first
        (the boundary's step of an overlapped step is the same step as the interior's)."""
        model, t = self.model, self.transport
        failure = None
        self._reductions = 0
        try:
            if steps is not None:
                model.steps = steps
            model.advance(1)
            self._count_captures()
            if self._check is not None and read:
                self._check()
        except SPHDivergence as exc:
            # the record's index is into the owned set of the failing step: this step's
            # ids name it only if it failed in this step (else the record was read later)
            exact = exc.index >= 0 and exc.step == model.steps
            gid = int(_host(ids if mine is None else ids[mine])[exc.index]) if exact else -1
            name = f"particle {gid} " if exact else f"a particle of process {t.rank} "
            failure = (exc.step, gid, exc.quantity, exc.value,
                       str(exc).replace(f"particle {exc.index} ", name, 1))
        except Exception as exc:  # noqa: BLE001 - told to every process, raised by all
            failure = (model.steps + 1, -1, None, None,
                       f"process {t.rank}: {type(exc).__name__}: {exc}")
            # the reductions its peers wait in, made with neutral values
            for stand_in in model.reduction_stand_ins()[self._reductions:]:
                t.allreduce_max_inplace(stand_in)
        return failure

    def _allreduce_max(self, array) -> None:
        """The model's reduction over every process, counted (for _advance_model)."""
        self.transport.allreduce_max_inplace(array)
        self._reductions += 1

    def _finish_step(self, kept: dict | None, start_cells, read: bool, failure) -> None:
        """The owned particles after the step (``kept``, in id order; ``start_cells``:
        their cells before it) kept; failures and the cells crossed agreed by all (a
        step that failed here keeps nothing)."""
        t, xp, slabs, model = self.transport, self._xp(), self.slabs, self.model
        most = 0
        if failure is None:
            try:
                moved = slabs.cells_moved(xp, start_cells, slabs.cell_of(xp, kept["position"]))
                if len(moved):
                    most = moved.max()
                    self._most_moved = most if self._most_moved is None else \
                        xp.maximum(self._most_moved, most)
                most = 0
                if read and self._most_moved is not None:
                    most, self._most_moved = int(_host(self._most_moved)), None
                self._owned = kept
            except Exception as exc:  # noqa: BLE001 - told to every process, raised by all
                failure = self._failure_of(exc)
        failures, reports = t.settle(failure, most, line=failure[-1] if failure else "")
        self._raise_failures(failures)
        most = max(reports)
        if most > CELLS_MOVED_PER_STEP:
            raise RuntimeError(f"by step {model.steps}: a particle crossed {most} cells along "
                               f"{'xyz'[slabs.axis]} in one step; the halo of a decomposed "
                               f"run allows at most {CELLS_MOVED_PER_STEP} (a smaller step, "
                               f"or one process)")
        if self.balance_every and model.steps % self.balance_every == 0:
            self._balance()

    @staticmethod
    def _raise_failures(failures: list) -> None:
        """Raise the earliest of the processes' failures (step, global id, quantity,
        value, line), if any: the same on every process."""
        failures = [f for f in failures if f is not None]
        if failures:
            step, gid, quantity, value, message = min(failures, key=lambda f: f[0])
            if quantity is None:
                raise RuntimeError(message)
            raise SPHDivergence(step, gid, quantity, value, message)

    def _swap(self, arrays: dict, index_for: list, lap: float = 0.0):
        """To each process r the particles ``index_for[r]`` of ``arrays`` (one chunk each,
        gathered into the send buffer); returns, per process that sent any, in process
        order, views of its particles in the receive buffer (valid until the next swap),
        and the time it ended (while timing: packing and transfer timed from ``lap``)."""
        pending, received, _, lap = self._post_swap(arrays, index_for, lap=lap, wait=True)
        pending.wait()
        return received(), self._lap("transfer", lap)

    def _post_swap(self, arrays: dict, index_for: list, values=None, lap: float = 0.0,
                   wait: bool = False):
        """_swap posted: (the pending transfer, a function giving what _swap returns once
        it is in, each process's ``values[this process]`` (a small host value per
        destination, sent with the counts) or None, the time the packing ended).
        ``wait``: the blocking MPI_Alltoallv instead (nothing left pending)."""
        xp, t, width, layout = self._xp(), self.transport, self._width, self._layout
        counts = np.array([len(ix) for ix in index_for], dtype=np.int64)
        if values is None:
            got, their = t.alltoall_counts(counts), None
        else:
            pairs = t.alltoall_values(list(zip(counts.tolist(), values)))
            got = np.array([c for c, _ in pairs], dtype=np.int64)
            their = [v for _, v in pairs]
        sdispl, sent = chunk_offsets(counts, width)
        rdispl, total = chunk_offsets(got, width)
        send, recv = self.buffers.bytes("send", sent), self.buffers.bytes("recv", total)
        self._flight = ("counted", (send, counts * width, sdispl, recv, got * width, rdispl),
                        wait)
        for r, ix in enumerate(index_for):
            if counts[r]:
                pack_blocks(xp, send[sdispl[r]:], arrays, layout, ix)
        lap = self._lap("pack", lap)
        pending = self._transfer(*self._flight[1:])

        def received():
            return [blocks_of(recv[rdispl[r]:], int(got[r]), layout)
                    for r in range(t.size) if got[r]]
        return pending, received, their, lap

    def _transfer(self, buffers: tuple, wait: bool) -> Pending:
        """The exchange's bytes (send, counts, displacements, receive, theirs): the
        blocking MPI_Alltoallv (``wait``; nothing left pending) or posted."""
        t, xp = self.transport, self._xp()
        if wait:
            t.alltoallv(xp, *buffers)
            pending = Pending(None)
        else:
            pending = t.ialltoallv(xp, *buffers)
        self._flight = ("posted", pending)
        return pending

    def _step_overlapped(self, own: dict, cells, stay_mask, index_for: list, read: bool,
                         t0: float):
        """One step with the exchange in flight while the interior is stepped (see the
        class docstring). A particle reads only those whose cells were within the halo
        depth of its own when the step began (decomposition.halo_depth), and whatever
        arrives lies outside the slab or at most ``reach`` cells inside a face (each
        sender says how deep, with its counts): an owned particle more than reach +
        depth cells from every face reads only particles this process already holds."""
        t, xp, slabs, model = self.transport, self._xp(), self.slabs, self.model
        reach_for = [int(_host(slabs.face_distance(xp, cells[ix], r).max()))
                     if r != t.rank and len(ix) else 0 for r, ix in enumerate(index_for)]
        pending, received, reach, lap = self._post_swap(own, index_for, reach_for, t0)
        limit = max(reach) + self.depth
        core = xp.nonzero(slabs.face_distance(xp, cells, t.rank) > limit)[0]
        steps = model.steps
        failure = None
        lap = self._lap("transfer", lap, sync=False)
        if len(core):  # the interior's step, queued before the wait
            self._hand_over({k: v for k, v in own.items() if k != "id"}, None)
            failure = self._advance_model(read, own["id"], None)
            rows = self.buffers.rows("core", len(core))
            for k, v in model.particle_arrays().items():
                xp.take(v, core, axis=0, out=rows[k])
            self.interior_particles += len(core)
        # the host's time from here on: the device may still be stepping the interior
        lap = time.perf_counter()
        pending.wait()
        lap = self._lap("wait", lap, sync=False)
        came = received()
        local = self._merge(own, xp.nonzero(stay_mask)[0], came)
        start_cells = slabs.cell_of(xp, local["position"])
        mine = (slabs.owner(xp, start_cells) == t.rank) & (local["id"] >= 0)
        near = slabs.face_distance(xp, start_cells, t.rank)
        self.halo_particles = int(len(local["id"]) - int(mine.sum()))
        self._halo_total += self.halo_particles
        for c in came:
            arrived = slabs.owner(xp, slabs.cell_of(xp, c["position"])) == t.rank
            self.migrated += int(arrived.sum())
        keep = xp.nonzero(mine)[0]
        inner = near[keep] > limit  # of the owned, in id order: stepped with the interior
        at_core, at_edge = xp.nonzero(inner)[0], xp.nonzero(~inner)[0]
        if len(at_core) != len(core):
            raise RuntimeError(f"process {t.rank}: {len(core)} particles stepped as its "
                               f"interior, {len(at_core)} owned there after the exchange")
        part = xp.nonzero(near <= limit + self.depth)[0]  # the boundary and all it reads
        edge_in_part = xp.searchsorted(part, keep[at_edge])
        if len(at_edge):
            rows = self.buffers.rows("part", len(part))
            for k, v in local.items():
                xp.take(v, part, axis=0, out=rows[k])
            ids = rows.pop("id")
            owned = xp.zeros(len(part), dtype=bool)
            owned[edge_in_part] = True
            self._hand_over(rows, owned)
            self._lap("unpack", lap, sync=False)
            failure = self._advance_model(read, ids, owned, steps) or failure
        else:
            self._lap("unpack", lap, sync=False)
        model.steps = steps + 1  # one step, whichever of its parts ran
        kept = self.buffers.rows("own", len(keep))  # the old owned rows are in ``local``
        if len(at_core):
            core_rows = self.buffers.rows("core", len(core))
            for k, v in core_rows.items():
                kept[k][at_core] = v
        if len(at_edge):
            for k, v in model.particle_arrays().items():
                kept[k][at_edge] = xp.take(v, edge_in_part, axis=0)
        xp.take(local["id"], keep, axis=0, out=kept["id"])
        return kept, start_cells[keep], failure

    def _merge(self, own: dict, stay, came: list[dict]) -> dict:
        """The particles ``stay`` of ``own`` (in id order) and those that came, in one id
        order, in the buffer of the local set: those that came are first copied behind the
        owned ones, then every array is gathered once in the merged order (merge_order)."""
        xp, n = self._xp(), len(own["id"])
        m = sum(len(c["id"]) for c in came)
        store = self.buffers.rows("own", n + m, keep=n)
        at = n
        for c in came:
            for k, v in c.items():
                store[k][at:at + len(v)] = v
            at += len(c["id"])
        order = merge_order(xp, store["id"][:n + m], stay, n)
        local = self.buffers.rows("local", len(order))
        for k, v in store.items():
            xp.take(v, order, axis=0, out=local[k])
        return local

    def summary(self) -> str:
        """One line on the decomposition so far (collective: every process calls it)."""
        steps = max(1, self.steps)
        parts = self.transport.allgather((self.migrated, self._halo_total, self.owned_count,
                                          self.interior_particles))
        halo = sum(p[1] for p in parts) / steps / len(parts)
        interior = sum(p[3] for p in parts) / steps / len(parts)
        return (f"decomposition: {sum(p[0] for p in parts)} particle moves between processes, "
                f"{self.rebalances} rebalances of the slabs, halo {halo:.1f} "
                f"particles per process and step; owned now "
                f"{', '.join(str(p[2]) for p in parts)}; bounds {self.slabs.bounds.tolist()}"
                + (f"; overlap: {interior:.1f} particles per process and step stepped while "
                   f"the halo travelled" if self.overlap else "")
                + (f"; the step captured {self.transport.allgather(self.captures)} times "
                   f"(padded to a fixed count)" if self.padded else ""))

    def timed_advance(self, count: int) -> tuple[float, float]:
        """``count`` steps timed: (seconds per step, seconds per step in the exchange of
        the process that spent the most there)."""
        self.transport.barrier()
        self._timing = True
        self.exchange_parts = dict.fromkeys(EXCHANGE_PARTS, 0.0)
        t0 = time.perf_counter()
        try:
            self.advance(count)
            self.model.synchronize()
            self.transport.barrier()
        finally:
            self._timing = False
        seconds = (time.perf_counter() - t0) / count
        self.exchange_seconds = sum(self.exchange_parts.values())
        exchange = max(self.transport.allgather(self.exchange_seconds)) / count
        parts = self.transport.allgather(self.exchange_parts)
        self.exchange_split = {k: max(p[k] for p in parts) / count for k in EXCHANGE_PARTS}
        return seconds, exchange

    def _balance(self) -> None:
        xp = self._xp()
        counts = self.transport.sum_int(
            self.slabs.counts(xp, self.slabs.cell_of(xp, self._owned["position"])))
        if self.slabs.imbalance(counts) > self.balance_threshold:
            if self.slabs.rebalance(counts):
                self.rebalances += 1
                self.transport.agree(self._fit_grid)

    # -- outputs ----------------------------------------------------------------------
    def _owned_host(self) -> dict:
        return {k: _host(v) for k, v in self._owned.items()}

    def fields(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """This process's piece of the frame: its owned particles, with their ``id``."""
        host = self._owned_host()
        points, data = self.model.fields_of(host)
        data["id"] = host["id"]
        return points, data

    def lost(self, points: np.ndarray) -> int:
        return int(self.transport.sum_int(
            np.array([self.model.lost_of(points, self._owned_host())]))[0])

    def diagnostics(self, points=None, data=None) -> dict:
        """The whole run's row (the same on every process), from each one's owned part."""
        host = self._owned_host()
        if points is None:
            points, data = self.model.fields_of(host)
        vel = data["velocity"].astype(np.float64)
        speed2 = (vel * vel).sum(axis=1)
        mass, use = self.model.diagnostic_masses(data)
        has_density = "density" in data  # a model without density (DEM): no such columns
        rho = data["density"][use].astype(np.float64) if has_density else np.zeros(0)
        part = (float(0.5 * (mass[use] * speed2[use]).sum()),
                float(speed2[use].max(initial=0.0)),
                float(rho.min()) if rho.size else math.inf,
                float(rho.max()) if rho.size else -math.inf,
                float(rho.sum()), int(rho.size), self.model.lost_of(points, host))
        parts = self.transport.allgather(part)
        count = sum(p[5] for p in parts)
        row = {"step": self.steps, "time": self.time, "dt": float(self.last_dt),
               "kinetic_energy": float(sum(p[0] for p in parts)),
               "max_speed": float(math.sqrt(max(p[1] for p in parts)))}
        if has_density:
            row.update(density_min=float(min(p[2] for p in parts)) if count else 0.0,
                       density_mean=float(sum(p[4] for p in parts) / count) if count else 0.0,
                       density_max=float(max(p[3] for p in parts)) if count else 0.0)
        row["particles_lost"] = int(sum(p[6] for p in parts))
        return row

    def whole_state(self) -> dict | None:
        """Every particle's state arrays in global-id order on process 0 (the one-process
        model's ``particle_arrays`` on the host); None elsewhere."""
        whole = self._gather_whole()
        if whole is not None:
            whole.pop("id")
        return whole

    # -- checkpoints: the one-process format, so any count of processes restarts -------
    def save_checkpoint(self, path):
        """The one-process checkpoint: every particle gathered to process 0, with this
        run's clock and the one-process parameters (collective)."""
        whole = self._gather_whole()

        def save():
            if whole is None:
                return None
            whole.pop("id")
            arrays = self.state_arrays()
            arrays.update(whole)
            arrays["params"] = params_bytes(self.whole_params())
            return write_checkpoint(path, arrays)
        return self.transport.bcast(self.transport.agree(save))

    def load_checkpoint(self, path) -> None:
        """Every process reads its share of the ids from the checkpoint (mapped: those
        rows alone), then the rows go to their owners."""
        if self._started:
            raise RuntimeError("a decomposed run loads a checkpoint before its first step")
        part = self.transport.agree(self._load_share, path)
        self._distribute(part, self._share)

    def _load_share(self, path) -> dict:
        data = read_checkpoint(path, mapped=True)  # the share's rows are all it reads
        self.check_checkpoint(path, data)
        lo, hi = self._share
        names = list(self.model.particle_arrays())
        for k in names:
            if k not in data or len(data[k]) != self._n:
                raise CheckpointError(f"checkpoint {path}: its {k!r} array does not hold "
                                      f"{self._n} particles")
        part = {k: np.array(data[k][lo:hi]) for k in names}
        self.model.set_particle_arrays(part)  # the share's count, before the model checks it
        self.load_checked(path, {**data, **part})
        self.model.params.numBodies = self._n
        return part


def share_need(slabs: Slabs, counts: np.ndarray, rank: int, bytes_per_particle: int,
               width: int, padded: bool = False) -> tuple[int, int, int]:
    """(bytes, particles stepped, cells of the window) process ``rank`` needs for a step:
    its slab's particles and its halo's (``counts``: the whole set's per cell along the
    axis), held by the model (``bytes_per_particle``) and twice more as rows of
    ``width`` bytes by the exchange, all at a capacity GROWTH beyond the count, and the
    grid's cells of its window; ``padded`` (a step padded for its graph): twice more
    rows, the padded ones and their stand-ins, and a window that may be twice as wide."""
    from .grid import BYTES_PER_CELL
    lo, hi = int(slabs.bounds[rank]), int(slabs.bounds[rank + 1])
    reach = np.arange(lo - slabs.depth, hi + slabs.depth)
    reach = np.unique(reach % slabs.cells) if slabs.periodic else \
        reach[(reach >= 0) & (reach < slabs.cells)]
    local = int(np.asarray(counts, dtype=np.int64)[reach].sum())
    capacity = local + int(local * GROWTH)
    cells = int(np.prod(slabs.window(rank)))
    rows = 4 if padded else 2
    need = capacity * (bytes_per_particle + rows * width) + \
        cells * BYTES_PER_CELL * (2 if padded else 1)
    return need, local, cells


def memory_place(backend) -> tuple[str, str]:
    """(host, device) of a backend's memory: processes with the same one share it."""
    host = socket.gethostname()
    if backend.xp is np:
        return host, "host"
    import cupy
    return host, cupy.cuda.Device().pci_bus_id


def memory_shortfall(needs: list, places: list) -> str | None:
    """The line for the first process whose memory cannot hold the needs of every process
    on it (``needs[r]``: share_need; ``places[r]``: ((host, device), bytes free to the
    run, what memory)), or None where all fit."""
    groups: dict = {}
    for r, (place, _, _) in enumerate(places):
        groups.setdefault(tuple(place), []).append(r)
    for r, (place, free, where) in enumerate(places):
        sharing = groups[tuple(place)]
        if sharing[0] != r:
            continue
        need = sum(needs[k][0] for k in sharing)
        if need > free:
            own, local, cells = needs[r]
            others = sharing[1:]
            with_others = f"; with process{'es' if len(others) > 1 else ''} " \
                          f"{', '.join(map(str, others))} on the same memory, {_size(need)} " \
                          f"in all" if others else ""
            return (f"process {r} on {place[0]} needs {_size(own)} of {where} for its share "
                    f"of the scene ({local} particles with its halo, a window of {cells} "
                    f"cells){with_others}; only {_size(free)} are free; allowed: more "
                    f"processes (or GPUs), or fewer particles")
    return None


def _size(nbytes: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20)):
        if nbytes >= scale:
            return f"{nbytes / scale:.2f} {unit}"
    return f"{nbytes / 2**10:.1f} KiB"


def share_of(n: int, ranks: int, rank: int) -> tuple[int, int]:
    """The ids (lo, hi) process ``rank`` builds or reads of ``n``: consecutive, even."""
    return (rank * n) // ranks, ((rank + 1) * n) // ranks


def merge_order(xp, ids, stay, n: int):
    """Indices into ``ids`` that put its entries ``stay`` (of its first ``n``, in id
    order) and all of its entries from ``n`` on (in any order) in one id order: each
    entry's place is its rank in its own set plus the entries of the other set with a
    smaller id (ids are unique), a search instead of a sort of the whole."""
    tail = xp.argsort(ids[n:]) + n
    ia, ib = ids[stay], ids[tail]
    order = xp.empty(len(ia) + len(ib), dtype=np.int64)
    order[xp.arange(len(ia)) + xp.searchsorted(ib, ia)] = stay
    order[xp.arange(len(ib)) + xp.searchsorted(ia, ib)] = tail
    return order


class ExchangeBuffers:
    """What a process's exchange keeps from step to step, each at a capacity that grows
    by GROWTH beyond the count that outgrew it (as the grid's): the flat byte buffers
    sent and received, and per-particle stores (name -> array per layout entry): "own"
    (the owned particles, with room behind them for those that arrive) and "local" (the
    merged set a step runs on). After the first steps a step allocates none of them;
    ``allocations`` counts the times one was (re)allocated."""

    def __init__(self, xp, layout):
        self.xp, self.layout = xp, layout
        self._bytes: dict[str, object] = {}
        self._rows: dict[str, dict] = {}
        self.allocations = 0

    def bytes(self, name: str, nbytes: int):
        """A flat uint8 buffer of at least ``nbytes`` (its content not kept on growth)."""
        buf = self._bytes.get(name)
        if buf is None or len(buf) < nbytes:
            buf = self._bytes[name] = self.xp.empty(_grown(nbytes), dtype=np.uint8)
            self.allocations += 1
        return buf

    def rows(self, name: str, count: int, keep: int = 0) -> dict:
        """Views of the first ``count`` particles of store ``name``; on growth its first
        ``keep`` particles are copied into the new store."""
        store = self._rows.get(name)
        if store is None or len(next(iter(store.values()))) < count:
            new = {k: self.xp.empty((_grown(count),) + shape, dtype=dtype)
                   for k, dtype, shape in self.layout}
            if store is not None and keep:
                for k, v in new.items():
                    v[:keep] = store[k][:keep]
            store = self._rows[name] = new
            self.allocations += 1
        return {k: v[:count] for k, v in store.items()}

    def held(self) -> list:
        """Every buffer held (identities stay while nothing grows)."""
        return list(self._bytes.values()) + [v for s in self._rows.values() for v in s.values()]


def _grown(count: int) -> int:
    return max(1, count + int(count * GROWTH))


def _host(a):
    return a.get() if hasattr(a, "get") else np.asarray(a)
