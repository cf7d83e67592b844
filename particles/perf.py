"""Speed measurements: step and kernel times, the bytes each kernel must move, the floor.

Used by ``particles bench --kernels`` and scripts/bench.py (which writes
docs/PERFORMANCE.md). Timing follows the GPU's own clock where there is one:
CUDA events around each step (or each launch, in an instrumented step) on
the current stream, the median of many after a warm-up; on the numpy backend
the same code reads ``time.perf_counter``.

The bytes model (``dem_bytes``, ``sph_bytes``) counts, for each kernel, every
array it reads and writes once per step: what it must move through device
memory at the least, re-reads of neighbours (which the caches serve) not
counted. Divided by the device-to-device copy bandwidth measured in the same
run (bytes read plus bytes written) it gives the kernel's floor, the time no
version of it can beat by much. Per kernel:

DEM (N particles, C cells, K occupied cells, P radix passes):
  integrateD               pos, vel read and written (float4 each)        64 N
  calcHashD                pos read; hash, index written                  24 N
  integrateAndHashD        the two fused: pos read once                   72 N
  sort, ours (radix)       per pass: keys read twice (histogram, scatter),
                           values once, both written; digit counts        20 N P + counts
  sort, ours in one block  N <= 16384: the same per pass of 4 bits, the
    (radix-block)          counts in shared memory                         20 N P4
  sort, ours in one sweep  keys read once for every pass's histogram; per
    (onesweep)             pass keys and values read and written once; the
                           status words zeroed, then written twice (S words)  4 N + 16 N P + 12 S
  sort, cupy (Thrust/CUB)  one histogram pass, then 4 passes of 8 bits over
                           the 32 key bits with 64-bit values; the gather  4 N + 96 N + 16 N
  reorderDataAndFind...    cellStart memset; hash, index read; pos, vel
                           gathered and written sorted; start/end of each
                           occupied cell                                  72 N + 4 C + 8 K
  (fused reorder)          sort "onesweep" with fuse_reorder: its last pass
                           also gathers pos, vel and writes them sorted   sort + 64 N
    findCellStartD         then, in place of the reorder: cellStart memset;
                           hash read; start/end of each occupied cell     4 N + 4 C + 8 K
  collideD                 own sorted pos, vel; index; new vel written;
                           cellStart of the occupied cells and their
                           neighbours, cellEnd of the occupied     52 N + 4 min(C, 27 K) + 4 K
  cellSort                 (grid mode fast, in place of the sort and the reorder) counts
                           zeroed, counted (hash read, an atomic, rank written), scanned,
                           the ranges written; the scatter: hash, rank, cellStart, pos,
                           vel, id read, pos, vel, index, id written       104 N + 28 C
  adoptSorted              (grid mode fast, DEM) sorted pos and ids copied to the state 40 N
                           (SPH, symplectic: sorted pos, vel, rho, mass, type, ids)  96 N
SPH (N = Nf fluid + Nw wall particles; two evaluations per step, 9 cells in 2D):
  calcHashD, sort, reorder as above, each twice
  reorderSPHD              index read; rho, mass, type gathered; written;
                           the pressure of each gathered density written  32 N
  Densidad_updateD         (summation scenes) pos, mass, rho, index read;
                           two sums written                               36 N
  wallPressureD            type of all; pos of the walls read; press, rho,
                           vel of the walls written                       4 N + 40 Nw
  collideSPHD              index, type, pos, vel, rho, press, mass read;
                           acc, drho written; cells as collideD           72 N + cells
  sphPredictorD            fluid: pos, vel, rho, acc, drho, type read and
                           the half state written; walls copy theirs      96 Nf + 76 Nw
  sphCorrectorD            type of all; fluid: state, half state, its
                           derivatives read, state written                4 N + 96 Nf
  sphVerletD               (integrator "verlet": one evaluation per step, no
                           predictor/corrector) type of all; fluid: state,
                           previous state, derivatives read, both written  4 N + 132 Nf
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from .backends.radix_plan import (
    FUSED_REORDER_SORTS,
    RADIX_BLOCK_MAX_KEYS,
    block_passes,
    digit_plan,
    items_per_thread,
    num_tiles,
    onesweep_items,
    onesweep_plan,
)

EMPTY_CELL = 0xFFFFFFFF

# backend method -> the kernel it launches (the label of its time and bytes)
KERNEL_OF = {
    "integrate_system": "integrateD",
    "calc_hash": "calcHashD",
    "integrate_and_hash": "integrateAndHashD",
    "sort_particles": "sort",
    "reorder_data_and_find_cell_start": "reorderDataAndFindCellStartD",
    "find_cell_start": "findCellStartD",
    "collide": "collideD",
    "cell_sort": "cellSort",
    "copy_array": "adoptSorted",
    "sph_reorder": "reorderSPHD",
    "sph_density": "Densidad_updateD",
    "sph_eos": "eosD",
    "sph_wall_pressure": "wallPressureD",
    "sph_forces": "collideSPHD",
    "sph_predictor": "sphPredictorD",
    "sph_corrector": "sphCorrectorD",
    "sph_verlet": "sphVerletD",
    "sph_max_acceleration": "sphMaxAccelerationD",
    "sph_list_count": "sphListCountD",
    "sph_list_offsets": "sphListOffsetsD",  # with the counting sort's scan before it
    "sph_list_fill": "sphListFillD",
    "sph_list_displacement": "sphListDisplacementD",
}


# -- the bytes model -------------------------------------------------------------------
def radix_passes(key_bits: int) -> int:
    """Passes of our radix sort: digits of at most 8 bits (backends/radix_plan.py)."""
    return len(digit_plan(key_bits))


def sort_bytes(n: int, key_bits: int, kind: str = "radix") -> int:
    """Bytes one sort of n (uint32 key, uint32 value) pairs moves (see the module doc)."""
    if n <= 1:
        return 0
    if kind == "radix":
        plan = digit_plan(key_bits)
        tiles = num_tiles(n, items_per_thread(n))
        # counts written, scanned (read + write), read: per pass, over its digits
        counts = sum(4 * 4 * (1 << bits) * tiles for _, bits in plan)
        return len(plan) * 20 * n + counts
    if kind == "radix-block":
        if n > RADIX_BLOCK_MAX_KEYS:
            return sort_bytes(n, key_bits, "radix")
        return block_passes(key_bits) * 20 * n  # keys read twice, values once, both written
    if kind == "onesweep":
        plan = onesweep_plan(n, key_bits, onesweep_items(n))
        words = plan.zero_words - plan.hist  # the status words (counters, histograms: few)
        return 4 * n + 16 * n * len(plan.passes) + 12 * words
    if kind == "cupy":
        return 4 * n + 4 * 24 * n + 16 * n
    raise ValueError(f"sort kind must be 'radix', 'radix-block', 'onesweep' or 'cupy', "
                     f"got {kind!r}")


def cell_sort_bytes(n: int, n_cells: int) -> int:
    """Bytes the fast mode's counting sort moves (kernels/cellsort.cuh; the module doc)."""
    return 104 * n + 28 * n_cells


def _cell_reads(n_cells: int, occupied: int, neighbours: int) -> int:
    return 4 * min(n_cells, neighbours * occupied) + 4 * occupied


def reorder_bytes(n: int, n_cells: int, occupied: int) -> int:
    return 72 * n + 4 * n_cells + 8 * occupied


FUSED_GATHER_BYTES = 64  # per particle: pos, vel read (gathered) and written sorted


def find_cell_start_bytes(n: int, n_cells: int, occupied: int) -> int:
    return 4 * n + 4 * n_cells + 8 * occupied


def dem_bytes(n: int, n_cells: int, key_bits: int, occupied: int | None = None,
              fused: bool = False, sort: str = "radix",
              fuse_reorder: bool = False) -> dict[str, int]:
    """Bytes per kernel of one DEM step; ``occupied`` cells default to min(N, C);
    ``fuse_reorder`` (with a sort of FUSED_REORDER_SORTS): the sort's last pass moves pos
    and vel, findCellStartD in place of the reorder."""
    k = min(n, n_cells) if occupied is None else int(occupied)
    out: dict[str, int] = {}
    if fused:
        out["integrateAndHashD"] = 72 * n
    else:
        out["integrateD"] = 64 * n
        out["calcHashD"] = 24 * n
    if sort == "counting":  # grid mode fast: the state kept in cell order
        out["cellSort"] = cell_sort_bytes(n, n_cells)
        out["collideD"] = 52 * n + _cell_reads(n_cells, k, 27)
        out["adoptSorted"] = 40 * n
        return out
    out["sort"] = sort_bytes(n, key_bits, sort)
    if fuse_reorder and sort in FUSED_REORDER_SORTS:
        out["sort"] += FUSED_GATHER_BYTES * n
        out["findCellStartD"] = find_cell_start_bytes(n, n_cells, k)
    else:
        out["reorderDataAndFindCellStartD"] = reorder_bytes(n, n_cells, k)
    out["collideD"] = 52 * n + _cell_reads(n_cells, k, 27)
    return out


def sph_bytes(n_fluid: int, n_wall: int, n_cells: int, key_bits: int, dim: int = 2,
              occupied: int | None = None, walls: bool = True, summation: bool = False,
              sort: str = "radix", integrator: str = "symplectic",
              stencil: int = 1, list_entries: int | None = None) -> dict[str, int]:
    """Bytes per kernel of one SPH step, summed per kernel: two evaluations, predictor and
    corrector (symplectic), or one evaluation and sphVerletD (verlet). ``stencil``: the
    pair kernels' reach in cells (2: the 125 cells, 25 in 2D, of half the support).
    ``list_entries``: the pair kernels walk a neighbour list of that many entries (the
    skin's) instead of the cells, and a step without a rebuild: the displacement's pass
    and, per evaluation, vel copied and rho, mass, type gathered through the identity (a
    rebuild's sort and list build are not counted)."""
    n = n_fluid + n_wall
    k = min(n, n_cells) if occupied is None else int(occupied)
    neighbours = (2 * stencil + 1) ** (3 if dim == 3 else 2)
    if list_entries is not None:
        walk = 4 * (n + 1) + 4 * int(list_entries)  # the offsets and the entries
        # vel copied (device copies go by the adopt's label) and gathered through the identity
        evaluation = {"adoptSorted": 32 * n, "reorderSPHD": 32 * n}
        if summation:
            evaluation["Densidad_updateD"] = 36 * n + walk
            evaluation["reorderSPHD"] += 32 * n
        if walls:
            evaluation["wallPressureD"] = 4 * n + 40 * n_wall + walk
        evaluation["collideSPHD"] = 72 * n + walk
        out = {name: 2 * b for name, b in evaluation.items()}
        out["sphListDisplacementD"] = 52 * n  # pos, pos_built, vel, type
        out["sphPredictorD"] = 96 * n_fluid + 76 * n_wall
        out["sphCorrectorD"] = 4 * n + 96 * n_fluid
        return out
    if sort == "counting":  # grid mode fast
        evaluation = {"calcHashD": 24 * n, "cellSort": cell_sort_bytes(n, n_cells),
                      "reorderSPHD": 32 * n}
    else:
        evaluation = {"calcHashD": 24 * n, "sort": sort_bytes(n, key_bits, sort),
                      "reorderDataAndFindCellStartD": reorder_bytes(n, n_cells, k),
                      "reorderSPHD": 32 * n}
    if summation:
        evaluation["Densidad_updateD"] = 36 * n + _cell_reads(n_cells, k, neighbours)
        evaluation["reorderSPHD"] += 32 * n  # reordered again with the new densities
    if walls:
        evaluation["wallPressureD"] = 4 * n + 40 * n_wall + _cell_reads(n_cells, k, neighbours)
    evaluation["collideSPHD"] = 72 * n + _cell_reads(n_cells, k, neighbours)
    if integrator == "verlet":
        out = dict(evaluation)
        # type of all; fluid: pos, vel, rho, v^{n-1}, rho^{n-1}, acc, drho read (76),
        # pos, vel, rho, v^{n-1}, rho^{n-1} written (56)
        out["sphVerletD"] = 4 * n + 132 * n_fluid
        return out
    out = {name: 2 * b for name, b in evaluation.items()}
    if sort == "counting":  # the state taken in cell order once a step
        out["adoptSorted"] = 96 * n
    out["sphPredictorD"] = 96 * n_fluid + 76 * n_wall
    out["sphCorrectorD"] = 4 * n + 96 * n_fluid
    return out


def floor_ms(nbytes: float, bandwidth: float) -> float:
    """Milliseconds to move ``nbytes`` at ``bandwidth`` bytes/s."""
    return 1e3 * nbytes / bandwidth if bandwidth > 0 else float("nan")


# -- clocks ------------------------------------------------------------------------------
class Clock:
    """Marks on the device timeline (CUDA events) or the host's (perf_counter)."""

    def __init__(self, backend_name: str):
        self.cuda = backend_name == "cuda"
        if self.cuda:
            import cupy as cp
            self._cp = cp

    def mark(self):
        if self.cuda:
            event = self._cp.cuda.Event()
            event.record()
            return event
        return time.perf_counter()

    def sync(self) -> None:
        if self.cuda:
            self._cp.cuda.Device().synchronize()

    def elapsed_ms(self, a, b) -> float:
        if self.cuda:
            return float(self._cp.cuda.get_elapsed_time(a, b))
        return 1e3 * (b - a)


def median(values) -> float:
    values = list(values)
    return float(statistics.median(values)) if values else float("nan")


def time_steps(step, clock: Clock, warmup: int = 10, max_steps: int = 300, seconds: float = 10.0,
               min_steps: int = 10, batch: int = 50) -> list[float]:
    """Milliseconds of each of up to ``max_steps`` calls of ``step()``, a mark either side.

    Stops early (after at least ``min_steps``) once ``seconds`` of wall time
    have passed; the host waits for the device only between batches.
    """
    for _ in range(warmup):
        step()
    clock.sync()
    times: list[float] = []
    deadline = time.perf_counter() + seconds
    while len(times) < max_steps:
        marks = []
        for _ in range(min(batch, max_steps - len(times))):
            a = clock.mark()
            step()
            marks.append((a, clock.mark()))
        clock.sync()
        times += [clock.elapsed_ms(a, b) for a, b in marks]
        if len(times) >= min_steps and time.perf_counter() > deadline:
            break
    return times


# -- instrumented steps ---------------------------------------------------------------------
class KernelRecorder:
    """Stands in for a backend: a mark either side of every step function it passes on."""

    def __init__(self, backend, clock: Clock):
        self._backend = backend
        self._clock = clock
        self.calls: list[tuple[str, object, object]] = []

    def __getattr__(self, name):
        attr = getattr(self._backend, name)
        label = KERNEL_OF.get(name)
        if label is None or not callable(attr):
            return attr

        def timed(*args, **kwargs):
            a = self._clock.mark()
            out = attr(*args, **kwargs)
            self.calls.append((label, a, self._clock.mark()))
            return out
        return timed

    def take(self) -> dict[str, float]:
        """Milliseconds per kernel label since the last take (summed over repeats)."""
        self._clock.sync()
        out: dict[str, float] = {}
        for label, a, b in self.calls:
            out[label] = out.get(label, 0.0) + self._clock.elapsed_ms(a, b)
        self.calls = []
        return out


def time_kernels(model, clock: Clock, steps: int = 20,
                 seconds: float = 5.0) -> tuple[dict[str, float], int]:
    """Median ms per kernel over instrumented steps: each step is launched kernel by kernel
    (``model.step_launches()``, never a graph) with a KernelRecorder as the backend."""
    recorder = KernelRecorder(model.backend, clock)
    per: dict[str, list[float]] = {}
    deadline = time.perf_counter() + seconds
    done = 0
    with model.backend_swapped(recorder):
        while done < steps:
            model.step_launches()
            for label, ms in recorder.take().items():
                per.setdefault(label, []).append(ms)
            done += 1
            if done >= 3 and time.perf_counter() > deadline:
                break
    return {label: median(v) for label, v in per.items()}, done


# -- bandwidth, memory ------------------------------------------------------------------
def copy_bandwidth(backend_name: str, nbytes: int | None = None, repeats: int = 20) -> dict:
    """Device-to-device copy (cudaMemcpyAsync through cupy) or host copy (numpy), counting
    bytes read plus bytes written; the median of ``repeats`` after 3 warm-ups."""
    clock = Clock(backend_name)
    if backend_name == "cuda":
        import cupy as cp
        nbytes = int(nbytes or 2 ** 30)
        src = cp.ones(nbytes // 4, dtype=cp.uint32)
        dst = cp.empty_like(src)

        def copy():
            dst.data.copy_from_device_async(src.data, src.nbytes)
        method = "cupy MemoryPointer.copy_from_device_async (cudaMemcpyAsync D2D)"
    else:
        nbytes = int(nbytes or 2 ** 26)
        src = np.ones(nbytes // 4, dtype=np.uint32)
        dst = np.empty_like(src)

        def copy():
            np.copyto(dst, src)
        method = "numpy.copyto (host memory)"
    times = time_steps(copy, clock, warmup=3, max_steps=repeats, seconds=5.0, min_steps=3)
    ms = median(times)
    out = {"bytes_copied": int(src.nbytes), "ms": ms, "repeats": len(times), "method": method,
           "bandwidth": 2.0 * src.nbytes / (ms * 1e-3) if ms > 0 else float("nan")}
    src = dst = None  # freed before the pool is emptied
    if backend_name == "cuda":
        import cupy as cp
        cp.get_default_memory_pool().free_all_blocks()
    return out


def array_bytes(model, device_only: bool = False) -> int:
    """Bytes of the distinct arrays a model holds on its backend (its grid's and its sort's
    included): the memory a system keeps (``device_only``: cupy arrays only)."""
    seen: set[int] = set()
    total = 0
    for value in model.device_arrays():
        if device_only and not type(value).__module__.startswith("cupy"):
            continue
        key = _address(value)
        if key not in seen:
            seen.add(key)
            total += int(value.nbytes)
    return total


def _address(array) -> int:
    data = getattr(array, "data", None)
    ptr = getattr(data, "ptr", None)  # cupy
    if ptr is None:
        ptr = array.__array_interface__["data"][0] if hasattr(array, "__array_interface__") \
            else id(array)
    return int(ptr)


def occupied_cells(model) -> int:
    """Non-empty cells after the last step (one small read-back)."""
    return model.grid.occupied_cells()


# -- one DEM configuration, as ``particles bench --kernels`` prints it -----------------------
def dem_kernel_report(system, step_ms: float, steps: int = 20, bandwidth: dict | None = None,
                      clock: Clock | None = None) -> dict:
    """Per-kernel times of ``steps`` instrumented steps, the bytes model and the floor."""
    clock = clock or Clock(system.backend_name)
    bandwidth = bandwidth or copy_bandwidth(system.backend_name)
    kernels, done = time_kernels(system, clock, steps)
    # the numpy backend sorts with NumPy, but runs the twins of a fused sort's kernels
    fused = system.grid.fuse_reorder
    sort = system.grid.sort if system.backend_name == "cuda" or system.grid.fast or fused \
        else "radix"
    model = dem_bytes(system.num_particles, system.num_cells, system.key_bits,
                      occupied_cells(system), system.fuse_integrate_hash, sort, fused)
    return {"kernels_ms": kernels, "kernel_steps": done, "bytes": model, "step_ms": step_ms,
            "bandwidth": bandwidth, "num_particles": system.num_particles,
            "array_bytes": array_bytes(system, device_only=system.backend_name == "cuda"),
            "num_cells": system.num_cells}


def kernel_rows(kernels_ms: dict[str, float], model: dict[str, int],
                bandwidth: float) -> list[tuple[str, float, int, float, float]]:
    """(kernel, ms, bytes, floor ms, ms over floor) in the model's order, then any others."""
    rows = []
    for name in list(model) + [k for k in kernels_ms if k not in model]:
        ms = kernels_ms.get(name, float("nan"))
        nbytes = model.get(name, 0)
        fl = floor_ms(nbytes, bandwidth) if nbytes else float("nan")
        rows.append((name, ms, nbytes, fl, ms / fl if fl and fl == fl and fl > 0 else float("nan")))
    return rows


def _num(value: float, digits: int = 4) -> str:
    if value is None or value != value:
        return "-"
    return f"{value:.{digits}f}"


def format_kernel_report(report: dict) -> str:
    """The lines ``particles bench --kernels`` prints after the benchmark line."""
    bw = report["bandwidth"]["bandwidth"]
    n = report["num_particles"]
    rows = kernel_rows(report["kernels_ms"], report["bytes"], bw)
    lines = [f"kernels: median of {report['kernel_steps']} instrumented steps (a mark either "
             f"side of each launch); copy bandwidth {bw / 1e9:.1f} GB/s (read + write, "
             f"{report['bandwidth']['method']})",
             f"{'kernel':<30} {'ms':>10} {'bytes':>14} {'B/particle':>11} {'floor ms':>10} "
             f"{'x floor':>8}"]
    for name, ms, nbytes, fl, ratio in rows:
        lines.append(f"{name:<30} {_num(ms):>10} {nbytes:>14d} {nbytes / n:>11.1f} "
                     f"{_num(fl, 5):>10} {_num(ratio, 1):>8}")
    total_ms = sum(ms for _, ms, _, _, _ in rows if ms == ms)
    total_bytes = sum(report["bytes"].values())
    total_floor = floor_ms(total_bytes, bw)
    lines.append(f"{'sum of kernels':<30} {_num(total_ms):>10} {total_bytes:>14d} "
                 f"{total_bytes / n:>11.1f} {_num(total_floor, 5):>10} "
                 f"{_num(total_ms / total_floor, 1):>8}")
    step = report["step_ms"]
    lines.append(f"{'step (benchmark above)':<30} {_num(step):>10} {'':>14} {'':>11} "
                 f"{_num(total_floor, 5):>10} {_num(step / total_floor, 1):>8}")
    lines.append(f"memory: {report['array_bytes'] / n:.1f} B per particle held "
                 f"({report['array_bytes']} B in all, {report['num_cells']} cells included)")
    return "\n".join(lines)
