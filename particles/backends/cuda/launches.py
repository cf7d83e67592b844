"""CudaBackend: the step functions on device arrays (cupy), one kernel launch each."""
from __future__ import annotations

import ctypes

import cupy as cp
import numpy as np

from ...params import SimParams
from ..cellsort_plan import CELL_SCAN_THREADS, cell_scan_tiles
from ..cuda_source import BASE_OPTIONS
from ..flags import options as flag_options
from ..flags import real_dtype, resolve
from .graph import StepGraph
from .modules import blocks_for, device_name, load_module
from .sorters import SORTERS, CupySorter, RadixSorter

# launch shapes of the sample
HASH_BLOCK = 256
REORDER_BLOCK = 256
FIND_CELL_THREADS = 256  # findCellStartD's block, fixed (kernels/cellstart.cuh)
INTEGRATE_BLOCK = 256
COLLIDE_BLOCK = 64


class CudaBackend:
    """Step functions on device arrays (cupy), launched on the current stream."""

    name = "cuda"
    xp = cp

    def __init__(self, defines: dict[str, object] | None = None, kernel_dir=None,
                 params_bytes: int | None = None):
        self.defines = dict(defines or {})
        self.options = BASE_OPTIONS + flag_options(self.defines)
        # the SPH kernels' real (their arrays' dtype and their time step's type)
        self.real = real_dtype(resolve(self.defines))
        self.module = load_module(defines, kernel_dir)
        self._params = SimParams()
        self._params_symbol = self.module.get_global("cudaParams")
        # an older kernels/ (benchmarks) may have a shorter SimParams, whose fields are
        # the prefix of ours: then params_bytes says how many bytes to upload
        self._params_bytes = ctypes.sizeof(SimParams) if params_bytes is None else \
            min(int(params_bytes), ctypes.sizeof(SimParams))
        self._f = {name: self.module.get_function(name) for name in (
            "integrateD", "calcHashD", "reorderDataAndFindCellStartD", "collideD")}
        self.sorter: RadixSorter | CupySorter | None = None
        # sphMaxAccelerationD's grid's bound
        self._multiprocessors = cp.cuda.Device().attributes["MultiProcessorCount"]

    # -- memory ---------------------------------------------------------------
    def empty(self, shape, dtype):
        return cp.empty(shape, dtype=dtype)

    def to_host(self, array) -> np.ndarray:
        return cp.asnumpy(array)

    def copy_from_host(self, dst, src: np.ndarray, start: int = 0) -> None:
        dst[start:start + len(src)].set(np.ascontiguousarray(src))

    def synchronize(self) -> None:
        cp.cuda.get_current_stream().synchronize()

    def describe(self) -> str:
        return f"cuda ({device_name()})"

    def available_memory(self) -> tuple[int, str]:
        free, _total = cp.cuda.runtime.memGetInfo()
        return free + cp.get_default_memory_pool().free_bytes(), "GPU memory"

    def sort_arrays(self) -> list:
        """The sorter's scratch arrays (its second key/value buffers, counts, Thrust's)."""
        return self.sorter.arrays() if self.sorter is not None else []

    def new_step_graph(self):
        """(a StepGraph, "") for the step's capture, or (None, why not): a sort that
        allocates cannot be captured."""
        if self.sorter is not None and not self.sorter.graph_safe:
            return None, f"no CUDA graph: the sort ({self.sorter.path}) allocates"
        return StepGraph(), ""

    def prepare_sort(self, capacity: int, key_bits: int, kind: str = "radix") -> None:
        """The sorter of sort_particles: "radix" (ours, only the key bits in use),
        "radix-block" (the same in one block for small sorts), "onesweep" (ours, one
        kernel per digit) or "cupy"."""
        if kind not in SORTERS:
            raise ValueError(f"sort must be one of {tuple(SORTERS)}, got {kind!r}")
        self.sorter = SORTERS[kind](self.kernel, capacity, key_bits)

    # -- the sample's C wrappers ---------------------------------------------
    def set_parameters(self, params: SimParams) -> None:
        """cudaMemcpyToSymbol(cudaParams, ...), asynchronous on the current stream."""
        # keep our own copy alive until the copy has been issued from it
        self._params = params.copy()
        self._params_symbol.copy_from_host_async(ctypes.addressof(self._params),
                                                 self._params_bytes,
                                                 cp.cuda.get_current_stream())

    def integrate_system(self, pos, vel, delta_time: float, num_particles: int) -> None:
        blocks, threads = blocks_for(num_particles, INTEGRATE_BLOCK)
        self._f["integrateD"]((blocks,), (threads,), (pos, vel, np.float32(delta_time),
                                                      np.uint32(num_particles)))

    def integrate_and_hash(self, pos, vel, grid_particle_hash, grid_particle_index,
                           delta_time: float, num_particles: int) -> None:
        """integrate_system then calc_hash in one kernel (integrateAndHashD), the same bits."""
        blocks, threads = blocks_for(num_particles, INTEGRATE_BLOCK)
        self.kernel("integrateAndHashD")((blocks,), (threads,),
                                          (pos, vel, grid_particle_hash, grid_particle_index,
                                           np.float32(delta_time), np.uint32(num_particles)))

    def calc_hash(self, grid_particle_hash, grid_particle_index, pos, num_particles: int) -> None:
        blocks, threads = blocks_for(num_particles, HASH_BLOCK)
        self._f["calcHashD"]((blocks,), (threads,), (grid_particle_hash, grid_particle_index, pos,
                                                     np.uint32(num_particles)))

    def sort_particles(self, grid_particle_hash, grid_particle_index, num_particles: int,
                       reorder=None):
        """The sort; ``reorder`` (sorted_pos, sorted_vel, old_pos, old_vel), for a sorter that
        fuses_reorder: its last pass also writes pos and vel in sorted order (then
        find_cell_start, not reorder_data_and_find_cell_start)."""
        if reorder is None:
            return self.sorter.sort(grid_particle_hash, grid_particle_index, num_particles)
        if not getattr(self.sorter, "fuses_reorder", False):
            raise ValueError(f"sort {self.sorter.path!r} cannot fuse the reorder; only "
                             f"'onesweep' does")
        return self.sorter.sort(grid_particle_hash, grid_particle_index, num_particles,
                                reorder=reorder)

    def reorder_data_and_find_cell_start(self, cell_start, cell_end, sorted_pos, sorted_vel,
                                         grid_particle_hash, grid_particle_index, old_pos,
                                         old_vel, num_particles: int, num_cells: int) -> None:
        cell_start[:num_cells].fill(0xFFFFFFFF)  # a memset kernel, as the sample's cudaMemset
        blocks, threads = blocks_for(num_particles, REORDER_BLOCK)
        self._f["reorderDataAndFindCellStartD"](
            (blocks,), (threads,),
            (cell_start, cell_end, sorted_pos, sorted_vel, grid_particle_hash,
             grid_particle_index, old_pos, old_vel, np.uint32(num_particles)),
            shared_mem=(threads + 1) * 4)

    def find_cell_start(self, cell_start, cell_end, grid_particle_hash, num_particles: int,
                        num_cells: int) -> None:
        """reorderDataAndFindCellStartD's cell ranges alone (findCellStartD), after a sort
        that reordered pos and vel itself: only the sorted keys are read."""
        cell_start[:num_cells].fill(0xFFFFFFFF)
        blocks = -(-num_particles // FIND_CELL_THREADS)
        self.kernel("findCellStartD")((blocks,), (FIND_CELL_THREADS,),
                                      (cell_start, cell_end, grid_particle_hash,
                                       np.uint32(num_particles)))

    def cell_sort(self, cell_start, cell_end, sorted_pos, sorted_vel, grid_particle_index,
                  sorted_id, scratch, grid_particle_hash, old_pos, old_vel, old_id,
                  num_particles: int, num_cells: int) -> None:
        """The fast mode's counting sort (kernels/cellsort.cuh): five kernels and a memset,
        nothing allocated (``scratch``: counts, ranks, tile totals, held by the grid)."""
        counts, ranks, tiles = scratch
        n, cells = np.uint32(num_particles), np.uint32(num_cells)
        counts[:num_cells].fill(0)
        blocks, threads = blocks_for(num_particles, HASH_BLOCK)
        self.kernel("countCellsD")((blocks,), (threads,), (counts, ranks, grid_particle_hash, n))
        num_tiles = cell_scan_tiles(num_cells)
        self.kernel("scanCellsD")((num_tiles,), (CELL_SCAN_THREADS,),
                                  (cell_start, tiles, counts, cells))
        self.kernel("scanCellTotalsD")((1,), (CELL_SCAN_THREADS,), (tiles, np.uint32(num_tiles)))
        cell_blocks, cell_threads = blocks_for(num_cells, REORDER_BLOCK)
        self.kernel("cellRangesD")((cell_blocks,), (cell_threads,),
                                   (cell_start, cell_end, counts, tiles, cells))
        self.kernel("scatterCellsD")((blocks,), (threads,),
                                     (sorted_pos, sorted_vel, grid_particle_index, sorted_id,
                                      cell_start, ranks, grid_particle_hash, old_pos, old_vel,
                                      old_id, n))

    def copy_array(self, dst, src) -> None:
        """dst[...] = src as one device-to-device copy on the current stream (capturable)."""
        if dst.nbytes != src.nbytes:
            raise ValueError(f"copy of {src.nbytes} bytes into an array of {dst.nbytes}")
        dst.data.copy_from_device_async(src.data, src.nbytes, cp.cuda.get_current_stream())

    def collide(self, new_vel, sorted_pos, sorted_vel, grid_particle_index, cell_start, cell_end,
                num_particles: int, num_cells: int) -> None:
        blocks, threads = blocks_for(num_particles, COLLIDE_BLOCK)
        self._f["collideD"]((blocks,), (threads,), (new_vel, sorted_pos, sorted_vel,
                                                    grid_particle_index, cell_start, cell_end,
                                                    np.uint32(num_particles)))

    # -- probes ---------------------------------------------------------------
    def simparams_layout(self) -> list[int]:
        out = cp.full(64, 0xFFFFFFFF, dtype=cp.uint32)
        self.module.get_function("reportSimParamsLayoutD")((1,), (1,), (out,))
        n_fields = len(SimParams._fields_)
        return [int(v) for v in cp.asnumpy(out[:1 + n_fields])]

    # -- SPH (kernels/sph_kernels.cuh, sph_step.cuh) ---------------------------
    SPH_BLOCK = 64

    def kernel(self, name: str):
        """A kernel of the module, looked up on first use (an older kernels/ may lack it)."""
        f = self._f.get(name)
        if f is None:
            f = self._f[name] = self.module.get_function(name)
        return f

    def _check_real(self, name: str, args) -> None:
        """Refuse a float array of another dtype than the module's real (the kernel would
        misread its bytes): float32, float64 with PARTICLES_SPH_FLOAT64=1."""
        for a in args:
            if isinstance(a, cp.ndarray) and a.dtype.kind == "f" and a.dtype != self.real:
                raise TypeError(f"{name} of this module takes {np.dtype(self.real).name} arrays "
                                f"(PARTICLES_SPH_FLOAT64={int(self.real is np.float64)}), got "
                                f"{a.dtype}")

    def _launch(self, name: str, n: int, args, block: int = 256, clock=None) -> None:
        """One thread per particle; ``clock``: the step's float64 clock among ``args``,
        which is not of the state's dtype."""
        self._check_real(name, [a for a in args if a is not clock])
        blocks, threads = blocks_for(n, block)
        self.kernel(name)((blocks,), (threads,), args)

    def sph_max_acceleration(self, max_bits, acc, num_particles: int) -> None:
        """sphMaxAccelerationD: max |a|^2 and max acc.w into max_bits (ordered bit patterns,
        zero beforehand), one pass over acc; nothing is read back."""
        self._check_real("sphMaxAccelerationD", (acc,))
        threads = 256  # a few blocks per multiprocessor, each thread striding over the rest
        blocks = max(1, min(-(-num_particles // threads), 4 * self._multiprocessors))
        self.kernel("sphMaxAccelerationD")((blocks,), (threads,),
                                            (max_bits, acc, np.uint32(num_particles)))

    def sph_reorder(self, sorted_rho, sorted_mass, sorted_type, sorted_press,
                    grid_particle_index, rho, mass, ptype, num_particles: int) -> None:
        self._launch("reorderSPHD", num_particles,
                     (sorted_rho, sorted_mass, sorted_type, sorted_press, grid_particle_index,
                      rho, mass, ptype, np.uint32(num_particles)))

    def sph_density(self, densidad, kernel_sum, sorted_pos, sorted_mass, sorted_rho,
                    grid_particle_index, cell_start, cell_end, num_particles: int) -> None:
        self._launch("Densidad_updateD", num_particles,
                     (densidad, kernel_sum, sorted_pos, sorted_mass, sorted_rho,
                      grid_particle_index, cell_start, cell_end, np.uint32(num_particles)),
                     self.SPH_BLOCK)

    def sph_eos(self, press, rho, num_particles: int) -> None:
        self._launch("eosD", num_particles, (press, rho, np.uint32(num_particles)))

    def sph_wall_pressure(self, sorted_press, sorted_rho, sorted_vel, sorted_pos, sorted_type,
                          cell_start, cell_end, num_particles: int) -> None:
        self._launch("wallPressureD", num_particles,
                     (sorted_press, sorted_rho, sorted_vel, sorted_pos, sorted_type, cell_start,
                      cell_end,
                      np.uint32(num_particles)), self.SPH_BLOCK)

    def sph_forces(self, acc, drho, sorted_pos, sorted_vel, sorted_rho, sorted_press, sorted_mass,
                   sorted_type, grid_particle_index, cell_start, cell_end,
                   num_particles: int) -> None:
        self._launch("collideSPHD", num_particles,
                     (acc, drho, sorted_pos, sorted_vel, sorted_rho, sorted_press, sorted_mass,
                      sorted_type, grid_particle_index, cell_start, cell_end,
                      np.uint32(num_particles)), self.SPH_BLOCK)

    def sph_predictor(self, pos_h, vel_h, rho_h, pos, vel, rho, acc, drho, ptype, clock,
                      num_particles: int) -> None:
        self._launch("sphPredictorD", num_particles,
                     (pos_h, vel_h, rho_h, pos, vel, rho, acc, drho, ptype, clock,
                      np.uint32(num_particles)), clock=clock)

    def sph_corrector(self, pos, vel, rho, rho_h, acc_h, drho_h, ptype, clock,
                      num_particles: int) -> None:
        self._launch("sphCorrectorD", num_particles,
                     (pos, vel, rho, rho_h, acc_h, drho_h, ptype, clock, np.uint32(num_particles)),
                     clock=clock)

    def sph_verlet(self, pos, vel, rho, vel_m1, rho_m1, acc, drho, ptype, clock,
                   num_particles: int) -> None:
        """sphVerletD (in the module only with the model flag PARTICLES_SPH_VERLET=1)."""
        self._launch("sphVerletD", num_particles,
                     (pos, vel, rho, vel_m1, rho_m1, acc, drho, ptype, clock,
                      np.uint32(num_particles)), clock=clock)

    # -- the neighbour list with a skin (kernels/neighbour_list.cuh) ------------------------
    def sph_list_count(self, list_count, sorted_pos, cell_start, cell_end, radius: float,
                       num_particles: int) -> None:
        self._launch("sphListCountD", num_particles,
                     (list_count, sorted_pos, cell_start, cell_end, self.real(radius),
                      np.uint32(num_particles)), self.SPH_BLOCK)

    def sph_list_offsets(self, offsets, list_count, tiles, num_particles: int) -> None:
        """The exclusive scan of n + 1 counts (cellsort.cuh's scan, then sphListOffsetsD);
        ``tiles``: the scan's tile totals (cell_scan_tiles(n + 1) of them)."""
        m = num_particles + 1
        num_tiles = cell_scan_tiles(m)
        self.kernel("scanCellsD")((num_tiles,), (CELL_SCAN_THREADS,),
                                  (offsets, tiles, list_count, np.uint32(m)))
        self.kernel("scanCellTotalsD")((1,), (CELL_SCAN_THREADS,), (tiles, np.uint32(num_tiles)))
        blocks, threads = blocks_for(m, REORDER_BLOCK)
        self.kernel("sphListOffsetsD")((blocks,), (threads,), (offsets, tiles, np.uint32(m)))

    def sph_list_fill(self, neighbour_list, offsets, sorted_pos, cell_start, cell_end,
                      radius: float, num_particles: int) -> None:
        self._launch("sphListFillD", num_particles,
                     (neighbour_list, offsets, sorted_pos, cell_start, cell_end,
                      self.real(radius), np.uint32(num_particles)), self.SPH_BLOCK)

    def sph_list_displacement(self, max_bits, pos, pos_built, vel, ptype, half_dt: float,
                              num_particles: int) -> None:
        """sphListDisplacementD into max_bits[0] (zero beforehand); nothing read back."""
        self._check_real("sphListDisplacementD", (pos, pos_built, vel))
        threads = 256  # as sphMaxAccelerationD: a few blocks per multiprocessor, striding
        blocks = max(1, min(-(-num_particles // threads), 4 * self._multiprocessors))
        self.kernel("sphListDisplacementD")((blocks,), (threads,),
                                             (max_bits, pos, pos_built, vel, ptype,
                                              self.real(half_dt), np.uint32(num_particles)))

    # -- the step's clock and checks (kernels/sph_step.cuh) --------------------------------
    def sph_shift_grad(self, grad_c, sorted_pos, sorted_mass, sorted_rho, sorted_type,
                       grid_particle_index, cell_start, cell_end, num_particles: int) -> None:
        self._launch("sphShiftGradD", num_particles,
                     (grad_c, sorted_pos, sorted_mass, sorted_rho, sorted_type,
                      grid_particle_index, cell_start, cell_end, np.uint32(num_particles)))

    def sph_shift(self, pos, vel, grad_c, ptype, clock, coef_h: float,
                  num_particles: int) -> None:
        self._launch("sphShiftD", num_particles,
                     (pos, vel, grad_c, ptype, clock, self.real(coef_h),
                      np.uint32(num_particles)), clock=clock)

    def sph_vel_grad(self, grad_v, sorted_pos, sorted_vel, sorted_mass, sorted_rho,
                     sorted_type, grid_particle_index, cell_start, cell_end,
                     num_particles: int) -> None:
        """sphVelGradD (in the module only with PARTICLES_SPH_TRANSPORT=1); grad_v: 3 arrays."""
        self._launch("sphVelGradD", num_particles,
                     (grad_v[0], grad_v[1], grad_v[2], sorted_pos, sorted_vel, sorted_mass,
                      sorted_rho, sorted_type, grid_particle_index, cell_start, cell_end,
                      np.uint32(num_particles)))

    def sph_shift_vel(self, vel, grad_v, grad_c, ptype, clock, coef_h: float,
                      num_particles: int) -> None:
        self._launch("sphShiftVelD", num_particles,
                     (vel, grad_v[0], grad_v[1], grad_v[2], grad_c, ptype, clock,
                      self.real(coef_h), np.uint32(num_particles)), clock=clock)

    def sph_time_step(self, clock, max_bits, status, status_value, h: float, c0: float,
                      cfl: float, viscous_dt: float, fixed_dt: float, settle_time: float,
                      settle_tau: float, corrective_every: int) -> None:
        f = np.float64
        self.kernel("sphTimeStepD")((1,), (1,), (
            clock, max_bits, status, status_value, f(h), f(c0), f(cfl), f(viscous_dt),
            f(fixed_dt), f(settle_time), f(settle_tau), np.uint32(corrective_every)))

    def sph_settle(self, vel, clock, num_particles: int) -> None:
        self._launch("sphSettleD", num_particles, (vel, clock, np.uint32(num_particles)),
                     clock=clock)

    def sph_summation(self, rho, densidad, ptype, num_particles: int) -> None:
        self._launch("sphSummationD", num_particles,
                     (rho, densidad, ptype, np.uint32(num_particles)))

    def sph_check(self, status, clock, pos, vel, rho, ptype, rho_lo: float, rho_hi: float,
                  speed_max2: float, lo, hi, axes: int, num_particles: int) -> None:
        r = self.real
        self._launch("sphCheckD", num_particles,
                     (status, clock, pos, vel, rho, ptype, r(rho_lo), r(rho_hi), r(speed_max2),
                      r(lo[0]), r(lo[1]), r(lo[2]), r(hi[0]), r(hi[1]), r(hi[2]),
                      np.uint32(axes), np.uint32(num_particles)), clock=clock)

    def sph_check_record(self, status, status_value, clock, pos, vel, rho) -> None:
        self._check_real("sphCheckRecordD", (pos, vel, rho))
        self.kernel("sphCheckRecordD")((1,), (1,), (status, status_value, clock, pos, vel, rho))
