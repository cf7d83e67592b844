"""The scaling model of a decomposed run, on paper: writes docs/SCALING.md.

    python3 scripts/scaling_model.py [--out docs/SCALING.md]

Inputs: the one-GPU step times measured by scripts/bench.py (docs/PERFORMANCE.json: the
DEM sample's physics at 16 777 216 particles, the 2D dam break at about 8 M), the slab
decomposition of particles/decomposition.py applied to those scenes' initial states
(cells along the slab axis, the halo depth each model's step needs), the bytes per
particle row that transport.py sends, and link bandwidths. Output: the predicted step
time and efficiency for strong and weak scaling at 2, 4, 8 and 64 GPUs, and the step of
a dam break of a billion particles. Nothing here runs on a GPU.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from particles.decomposition import Slabs, halo_depth  # noqa: E402
from particles.grid import CUPY_SORT_EXTRA_BYTES  # noqa: E402

GPUS = (1, 2, 4, 8, 64)
# link bandwidths, bytes per second in one direction
NVLINK = 450e9      # H100 SXM: NVLink 4, 18 links, 900 GB/s both directions together
INFINIBAND = 50e9   # NDR: 400 Gb/s per port
HOST_STAGING = 25e9  # device -> pinned host -> device over PCIe 5 x16, each way (no CUDA-aware MPI)
GPUS_PER_HOST = 8
LATENCY = 10e-6     # per collective of a step (MPI over NVLink or InfiniBand, small messages)
# collectives per step: counts (alltoall), rows (alltoallv), the step's agreement on
# failures and cells crossed; SPH also its dt maxima and an agreement before its step
COLLECTIVES = {"dem": 3, "sph": 5}
# memory free on each card, assumed: an 80 GB H100 (79.1 GiB) less its CUDA context
CARD_FREE = 78 * 2 ** 30
# the exchange's own device work (distributed.py): over every local particle about three
# passes of its row at the device's copy bandwidth (the staying rows selected, the merge's
# scatter, the owned kept after the step); over the halo rows a sort of their 64-bit ids
# (about cupy's sort per key at 16 M, docs/PERFORMANCE.md) and three more passes (pack,
# select per destination, unpack)
SORT_NS = 0.06
PASSES = 3
HALO_PASSES = 3


def rows_bytes(kind: str) -> int:
    """Bytes of one particle's row: the model's particle arrays and the int64 id."""
    if kind == "dem":
        return 16 + 16 + 8  # position, velocity (float4), id
    return 16 + 16 + 4 + 4 + 4 + 8  # position, velocity (float4), rho, mass, type, id


def dem_layers(n: int, grid: int) -> np.ndarray:
    """Particles per cell along x of the sample's block (reset "grid"): s^3 lattice of one
    diameter (one cell) spacing from the corner; s = the grid side fills the box."""
    s = math.ceil(round(n ** (1 / 3), 9))
    counts = np.zeros(grid, dtype=np.int64)
    full = n // (s * s)
    counts[:min(full, grid)] = s * s
    if full < grid and n % (s * s):
        counts[full] = n % (s * s)
    return counts


def sph_layers(resolution: int):
    """Particles per cell along the slab axis of the dam break's initial state (fluid and
    walls) and the halo depth its step needs."""
    from particles.models.sph.setup import build_particles, grid_for
    from particles.models.sph.system import SPHSystem
    from particles.scene import cases
    scene = cases.dambreak(resolution)
    parts = build_particles(scene)
    origin, cell, sides = grid_for(scene, parts.pos)
    slabs = Slabs(origin, np.full(3, cell), sides, (False, False, False), 1)
    counts = slabs.counts(np, slabs.cell_of(np, parts.pos))
    stages = SPHSystem(cases.dambreak(6), backend="numpy").halo_stages()
    return counts, halo_depth(stages), slabs.axis, parts.n


def refined(counts: np.ndarray, scale: float) -> np.ndarray:
    """The layer counts of the same 2D scene ``scale`` times finer: ``scale`` times as
    many cells along the axis, each ``scale`` times as full."""
    cells = int(round(len(counts) * scale))
    source = np.minimum((np.arange(cells) / scale).astype(np.int64), len(counts) - 1)
    return np.rint(counts[source] * scale).astype(np.int64)


def decompose(counts: np.ndarray, ranks: int, depth: int) -> tuple[int, int]:
    """(owned, halo) particles of the fullest process: slabs balanced by count."""
    from particles.decomposition import balanced_bounds
    bounds = balanced_bounds(counts, ranks) if ranks > 1 else np.array([0, len(counts)])
    cum = np.concatenate([[0], np.cumsum(counts)])
    worst = (0, 0)
    for k in range(ranks):
        lo, hi = int(bounds[k]), int(bounds[k + 1])
        owned = int(cum[hi] - cum[lo])
        halo = int(cum[lo] - cum[max(0, lo - depth)] + cum[min(len(counts), hi + depth)]
                   - cum[hi]) if ranks > 1 else 0
        worst = max(worst, (owned + halo, owned), key=lambda w: w[0])
    total, owned = worst
    return owned, total - owned


def link(ranks: int) -> float:
    return NVLINK if ranks <= GPUS_PER_HOST else INFINIBAND


def step_time(ns_per_particle: float, owned: int, halo: int, row: int, ranks: int,
              copy_bw: float, staged: bool, kind: str) -> tuple[float, float]:
    """(step seconds, exchange seconds): the model's step on owned + halo particles, the
    exchange's device work on them, the halo rows over the link (both faces at once), the
    collectives' latency; with staging, the rows also cross PCIe twice."""
    if ranks == 1:
        return ns_per_particle * 1e-9 * owned, 0.0
    local = owned + halo
    device = local * PASSES * row / copy_bw + halo * (SORT_NS * 1e-9
                                                      + HALO_PASSES * row / copy_bw)
    wire = halo * row / link(ranks) + (2 * halo * row / HOST_STAGING if staged else 0.0)
    exchange = device + wire + COLLECTIVES[kind] * LATENCY
    return ns_per_particle * 1e-9 * local + exchange, exchange


def table(kind: str, ns: float, counts_for, depth: int, row: int, copy_bw: float,
          staged: bool) -> list[dict]:
    out = []
    for ranks in GPUS:
        counts = counts_for(ranks)
        owned, halo = decompose(counts, ranks, depth)
        t, x = step_time(ns, owned, halo, row, ranks, copy_bw, staged, kind)
        out.append({"gpus": ranks, "n": int(counts.sum()), "owned": owned, "halo": halo,
                    "ms": 1e3 * t, "exchange_ms": 1e3 * x, "halo_mib": halo * row / 2**20})
    base, weak = out[0]["ms"], out[-1]["n"] != out[0]["n"]
    for r in out:  # strong: t_1 / (R t_R); weak (N per GPU fixed): t_1 / t_R
        r["efficiency"] = base / r["ms"] if weak else base / (r["gpus"] * r["ms"])
    return out


def windows_need(sides, periodic, depth: int, limit: int | None = None) -> str:
    """The fewest processes whose windows of a grid of ``sides`` the hash holds (``limit``
    cells each: by default the model's, 2^24 or 2^31 where the grid's cells make it hash
    in 32 bits, as the models choose; decomposition.widest_slab), as a table cell."""
    from particles.decomposition import slab_axis, widest_slab
    from particles.grid import hash_cells, hash_defines
    axis = slab_axis(sides, periodic)
    limit = hash_cells(hash_defines(None, sides)) if limit is None else limit
    try:
        widest = widest_slab(sides, axis, bool(periodic[axis]), depth, limit)
    except ValueError:
        return "none"
    return str(max(1, -(-int(sides[axis]) // widest)))


def memory_need(sides, counts, axis: int, depth: int, kind: str, windows: str,
                most: int = 4096) -> str:
    """The fewest processes, from ``windows`` up, whose shares (slabs balanced for the
    particles per cell ``counts`` along ``axis``) each fit CARD_FREE by the run's own
    check (distributed.share_need: the model's and the grid's bytes per particle with
    cupy's sort, the exchange's rows, the window's cells), as a table cell."""
    from particles.decomposition import Slabs
    from particles.distributed import share_need
    from particles.grid import CUPY_SORT_EXTRA_BYTES, hash_cells, hash_defines
    if not windows.isdigit():
        return "none"
    per_particle, width = model_bytes(kind)
    per_particle += CUPY_SORT_EXTRA_BYTES
    layers = np.zeros(int(sides[axis]), dtype=np.int64)
    layers[:min(len(counts), len(layers))] = counts[:len(layers)]
    limit = hash_cells(hash_defines(None, sides))
    for ranks in range(int(windows), min(most, len(layers)) + 1):
        slabs = Slabs(np.zeros(3), np.ones(3), sides, (False,) * 3, ranks, depth, limit)
        slabs.rebalance(layers)
        if all(share_need(slabs, layers, r, per_particle, width)[0] <= CARD_FREE
               for r in range(ranks)):
            return str(ranks)
    return f"more than {most}"


def model_bytes(kind: str) -> tuple[int, int]:
    """(device bytes per particle the model and its grid hold, bytes of its exchange row)
    of a small model of each kind (the numpy backend: no sort scratch)."""
    from particles.models.dem import ParticleSystem
    from particles.models.sph.system import SPHSystem
    from particles.scene import cases
    from particles.transport import row_layout, row_width
    model = ParticleSystem(8, 16, backend="numpy") if kind == "dem" else \
        SPHSystem(cases.dambreak(6), backend="numpy")
    rows = dict(model.particle_arrays(), id=np.zeros(model.num_particles, dtype=np.int64))
    return int(model.grid.bytes_per_particle), row_width(row_layout(rows))


def dem_sides(n: int) -> tuple[int, int, int]:
    """The grid of the box filled by the sample's block of ``n`` (a power of two)."""
    side = math.ceil(round(n ** (1 / 3), 9))
    return (1 << (side - 1).bit_length(),) * 3


def sph_sides(resolution: float):
    """(the dam break's grid at ``resolution``, or None beyond the domain's cells; the
    scene): the grid from the corners of its particles, the wall layers' outside (no
    particle built: at a billion they would not fit here)."""
    from particles.models.sph.setup import grid_for
    from particles.scene import cases
    base = cases.dambreak(2000)  # the case's own resolution check stops there
    scene = base.replace(dx=base.fluid_size[0] / int(round(resolution)))
    reach = (scene.wall_layers - 0.5) * scene.dx  # the outer layer's centres
    dims = [k for k in range(3) if scene.tank_size[k] > 0]
    lo = [-reach if k in dims else 0.0 for k in range(3)]
    hi = [scene.tank_size[k] + reach if k in dims else 0.0 for k in range(3)]
    try:
        return grid_for(scene, None, (lo, hi))[2], scene
    except ValueError:
        return None, scene


def predictions(staged: bool = False) -> dict:
    """The model's four tables, {(model, mode): rows} (rows as ``table`` gives them), and
    what they rest on under the key "inputs"."""
    perf = json.loads((ROOT / "docs" / "PERFORMANCE.json").read_text())
    cases = {c["name"]: c for c in perf["cases"]}
    copy_bw = float(perf["bandwidth"]["bandwidth"])
    dem = cases["dem-16m"]
    dem_ms = min(v["ms_median"] for v in dem["variants"])
    dem_ns = dem_ms * 1e6 / dem["n"]
    sph = cases["sph-8m"]
    sph_ms = next(v["ms_median"] for v in sph["variants"] if v["variant"] == "cfl-dt-kernel")
    sph_ns = sph_ms * 1e6 / sph["n"]
    sph_counts, sph_depth, sph_axis, sph_n = sph_layers(int(sph["resolution"]))

    # DEM: the box filled by the block (256^3 at 16 M); weak scaling stretches the box
    # along x, R times the cells and the particles
    dem_grid = int(dem["grid"])
    dem_depth = halo_depth((True,))
    dem_strong = table("dem", dem_ns, lambda r: dem_layers(dem["n"], dem_grid), dem_depth,
                       rows_bytes("dem"), copy_bw, staged)
    dem_weak = table("dem", dem_ns, lambda r: np.tile(dem_layers(dem["n"], dem_grid), r),
                     dem_depth, rows_bytes("dem"), copy_bw, staged)
    sph_strong = table("sph", sph_ns, lambda r: sph_counts, sph_depth, rows_bytes("sph"),
                       copy_bw, staged)
    # SPH weak scaling: the dam break sqrt(R) times finer on R GPUs
    sph_weak = table("sph", sph_ns, lambda r: refined(sph_counts, math.sqrt(r)), sph_depth,
                     rows_bytes("sph"), copy_bw, staged)

    return {("dem", "strong"): dem_strong, ("dem", "weak"): dem_weak,
            ("sph", "strong"): sph_strong, ("sph", "weak"): sph_weak,
            "inputs": {"perf": perf, "copy_bw": copy_bw, "dem": dem, "dem_ms": dem_ms,
                       "dem_ns": dem_ns, "sph": sph, "sph_ms": sph_ms, "sph_ns": sph_ns,
                       "sph_counts": sph_counts, "sph_depth": sph_depth, "sph_axis": sph_axis,
                       "sph_n": sph_n, "dem_grid": dem_grid, "dem_depth": dem_depth}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "SCALING.md"))
    parser.add_argument("--staged", action="store_true",
                        help="the rows through pinned host buffers (MPI not CUDA-aware)")
    args = parser.parse_args(argv)
    tables = predictions(args.staged)
    dem_strong, dem_weak = tables[("dem", "strong")], tables[("dem", "weak")]
    sph_strong, sph_weak = tables[("sph", "strong")], tables[("sph", "weak")]
    inputs = tables["inputs"]
    perf, copy_bw, dem, dem_ms, dem_ns = (inputs[k] for k in ("perf", "copy_bw", "dem",
                                                               "dem_ms", "dem_ns"))
    sph, sph_ms, sph_ns, sph_counts = (inputs[k] for k in ("sph", "sph_ms", "sph_ns",
                                                           "sph_counts"))
    sph_depth, sph_axis, sph_n, dem_grid, dem_depth = (
        inputs[k] for k in ("sph_depth", "sph_axis", "sph_n", "dem_grid", "dem_depth"))

    # a billion-particle dam break: the same 2D case at resolution r (N ~ r^2), its cell
    # layers r / r0 times as full and r / r0 times as many
    res0 = int(sph["resolution"])
    scale = math.sqrt(1e9 / sph_n)
    big_counts = refined(sph_counts, scale)
    big = []
    for ranks in (8, 64, 128):
        owned, halo = decompose(big_counts, ranks, sph_depth)
        t, x = step_time(sph_ns, owned, halo, rows_bytes("sph"), ranks, copy_bw, args.staged,
                         "sph")
        big.append({"gpus": ranks, "owned": owned, "halo": halo, "ms": 1e3 * t,
                    "exchange_ms": 1e3 * x,
                    "gib": (owned + halo) * 217.5 / 2**30})

    # what the hash's windows and the cards' memory allow: the fewest processes for each
    # weak-scaling scene and the billion-particle runs
    def need(kind, sides, counts, axis, depth):
        if sides is None:
            return "beyond 2^31 cells | none | none"
        windows = windows_need(sides, (False,) * 3, depth)
        return (f"{'x'.join(map(str, sides))} | {windows} | "
                f"{memory_need(sides, counts, axis, depth, kind, windows)}")

    def sph_need(resolution):
        sides, _ = sph_sides(resolution)
        return need("sph", sides, refined(sph_counts, resolution / res0), sph_axis, sph_depth)

    need_rows = []
    for ranks in GPUS[1:]:
        dem_n = int(dem["n"]) * ranks
        grid = dem_sides(dem_n)
        need_rows.append(f"| {ranks} | {dem_n:,} | "
                         f"{need('dem', grid, dem_layers(dem_n, grid[0]), 0, dem_depth)} | "
                         f"{sph_need(res0 * math.sqrt(ranks))} |")
    billion = 1_000_000_000
    big_dem = dem_sides(billion)
    big_rows = [f"| DEM, {billion:,} | "
                f"{need('dem', big_dem, dem_layers(billion, big_dem[0]), 0, dem_depth)} |",
                f"| dam break, {sph_n * scale * scale:,.0f} | {sph_need(res0 * scale)} |"]

    dem_bytes, sph_bytes = model_bytes("dem"), model_bytes("sph")

    def rows(data):
        lines = ["| GPUs | N | owned (fullest) | halo | halo MiB | ms/step | exchange ms | "
                 "efficiency |", "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in data:
            lines.append(f"| {r['gpus']} | {r['n']:,} | {r['owned']:,} | {r['halo']:,} | "
                         f"{r['halo_mib']:.1f} | {r['ms']:.3f} | {r['exchange_ms']:.3f} | "
                         f"{100 * r['efficiency']:.0f} % |")
        return "\n".join(lines)

    staging = (f"rows staged through pinned host memory at {HOST_STAGING / 1e9:.0f} GB/s "
               f"each way (PCIe 5 x16)" if args.staged
               else "CUDA-aware MPI (rows straight from device memory)")
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = "python3 scripts/scaling_model.py" + (" --staged" if args.staged else "")
    text = f"""# Scaling over several GPUs: the model on paper

Written by `scripts/scaling_model.py`: a prediction from one-GPU measurements, not a
measurement of several GPUs.

- date: {now}; machine: {platform.node()} (no GPU used); command: `{cmd}`
- one-GPU steps (docs/PERFORMANCE.json, {perf['meta']['device']}, {perf['meta']['date']}):
  DEM {dem['n']:,} particles {dem_ms:.3f} ms ({dem_ns:.3f} ns per particle-step, its fastest
  variant); SPH dam break {sph['n']:,} particles (resolution {res0}, symplectic, CFL dt on
  the device) {sph_ms:.3f} ms ({sph_ns:.3f} ns per particle-step)
- device copy bandwidth {copy_bw / 1e9:.0f} GB/s (the same run)
- links, one direction: NVLink 4 on one host (H100 SXM5: 18 links, 900 GB/s both
  directions together, {NVLINK / 1e9:.0f} GB/s each way; NVIDIA H100 Tensor Core GPU
  datasheet), up to {GPUS_PER_HOST} GPUs; InfiniBand NDR between hosts, 400 Gb/s =
  {INFINIBAND / 1e9:.0f} GB/s per port (NVIDIA ConnectX-7 / Quantum-2 NDR);
  {staging}

## The decomposition it models (particles/decomposition.py, distributed.py)

Slabs along the longest axis, balanced by particle count, each process owning one. Every
step a process receives the particles within the halo depth of its slab and steps owned
and halo together, so the halo costs compute as well as bytes. The depth is the step's
chain of neighbour stages: one cell per stage, three for a stage on positions that moved
in the step, one for rounding: DEM {dem_depth} cells (collideD after integrateD), the dam
break {sph_depth} cells (per evaluation the wall pressures then the forces; the second
evaluation on the half step's positions). A row is {rows_bytes('dem')} B per DEM particle
and {rows_bytes('sph')} B per SPH particle (state and the 64-bit id).

Per process and step:

    t = t_p (N_own + N_halo) + t_x,
    t_x = (N_own + N_halo) {PASSES} B_row / BW_copy
          + N_halo (t_sort + {HALO_PASSES} B_row / BW_copy) + N_halo B_row / BW_link
          [+ 2 N_halo B_row / BW_PCIe staged] + C x {LATENCY * 1e6:.0f} us

t_p the one-GPU ns per particle-step, C the step's collective calls (DEM
{COLLECTIVES['dem']}, SPH {COLLECTIVES['sph']}), the fullest process sets the pace. Efficiency:
strong, t_1 / (R t_R); weak, t_1 / t_R with N per GPU fixed (DEM: the box R times
longer along the slab axis; SPH: the dam break sqrt(R) times finer).

## DEM, the sample's physics: {dem['n']:,} particles, the box filled (grid {dem_grid}^3)

Strong scaling ({dem['n']:,} particles in all):

{rows(dem_strong)}

Weak scaling ({dem['n']:,} particles per GPU):

{rows(dem_weak)}

## SPH dam break (2D), resolution {res0}: {sph_n:,} particles

Slab axis {'xyz'[sph_axis]}, {len(sph_counts)} cells; the initial state (the column at the
left end holds nearly all particles; the balance cuts it).

Strong scaling:

{rows(sph_strong)}

Weak scaling (about {sph_n:,} particles per GPU: the dam break sqrt(R) times finer):

{rows(sph_weak)}

## A billion-particle dam break

The same 2D case at resolution {res0 * scale:.0f} ({scale:.1f} times finer): layers
{scale:.1f} times as full and as many. Memory: 217.5 B per particle held (docs/PERFORMANCE.md).

| GPUs | owned (fullest) | halo | GiB per GPU | ms/step | exchange ms |
| ---: | ---: | ---: | ---: | ---: | ---: |
""" + "\n".join(f"| {r['gpus']} | {r['owned']:,} | {r['halo']:,} | {r['gib']:.1f} | "
                f"{r['ms']:.1f} | {r['exchange_ms']:.2f} |" for r in big) + f"""

In all {1e9 * 217.5 / 1e9:.0f} GB: at least 3 GPUs of 80 GB before the halo; at 8 the
fullest process holds {big[0]['gib']:.0f} GiB.

## What the model says, and what limits it

- The exchange's device work is mostly passes over the whole local set (selecting
  what stays, the merge's gather, keeping the owned after the step): only the particles
  that cross a face are packed, sent and sorted. Stepping the model in place on
  persistent arrays, with the halo appended, would remove most of those passes; the
  measured exchange share (scripts/mpi_exchange.py, scripts/mpi_scaling.py) says whether
  it is worth it.
- Slabs are cheap to cut and keep neighbour order trivially, but the halo per process
  does not shrink as processes are added: from the point where the slab is as thin as
  a few halo depths, every process steps about as many halo particles as its own, and
  strong scaling stops (DEM at 64 GPUs: slabs of {dem_grid // 64} cells against a halo of
  {dem_depth} on each side). Blocks (cuts along two or three axes) would shrink the
  halo with the process count; they are the next step where measurements ask for it.
- The halo is deep because the whole step runs on it (the model's own step,
  unchanged, for bit identity): DEM's depth {dem_depth} could be 2 if the halo were
  exchanged after integrateD, at the price of a second exchange per step.
- Each process builds only its share of the particle ids (the scene's blocks, lattices
  and rand() draws evaluated for those ids, with the bits the whole scene gives them),
  sends them to their owners, and hashes into a window of the global grid: along the
  slab axis its slab, the halo and two cells each side, the hash wrapping at the
  window's power-of-two side (the same cells and within-cell order as one process). So
  a process holds about its share plus its halo, and a grid of its slab's cells; before
  its step's buffers are allocated it checks its share and halo against its GPU's free
  memory, and a checkpoint is gathered to process 0 (a restart maps the file and each
  process reads its share's rows alone).
- The sample's hash (calcGridHash's `__umul24`) holds 2^24 cells; the build with the
  model flag PARTICLES_WIDE_HASH multiplies in 32 bits (the same keys up to 2^24 cells,
  so the same bits) and holds 2^31. DEM and SPH set it wherever one process's grid, or a
  decomposed run's domain, holds more than 2^24 cells, and a decomposed run cuts its
  slabs so that each window holds at most the cells of the model's hash: a domain within
  2^24 cells is cut as the sample's hash needs (the same slabs, bits and PTX), one
  beyond it into windows of up to 2^31 cells, so any window of a domain the scene
  allows (2^31 cells). Memory then sets the count of processes. The fewest processes for
  each weak-scaling scene as scripts/mpi_scaling.py runs it (the DEM box filled finer,
  its cubic grid a power of two: the sample's walls stand at -1 and 1, so the box
  cannot be stretched as the DEM weak rows above assume; the dam break sqrt(R) times
  finer) and for the billion-particle runs: for the windows (`decomposition.widest_slab`
  with the model's hash), and for the memory too, each process's share of the initial
  state (slabs balanced by count) held as the run's own check counts it
  (`distributed.share_need`: {dem_bytes[0]} + {CUPY_SORT_EXTRA_BYTES} B per DEM particle and
  {sph_bytes[0]} + {CUPY_SORT_EXTRA_BYTES} B per SPH particle with cupy's sort, the
  exchange's rows of {dem_bytes[1]} and {sph_bytes[1]} B twice, all a quarter beyond the
  count, and 8 B per cell of its window) on cards with {CARD_FREE / 2**30:.0f} GiB free (an
  80 GB H100 less its context):

  | GPUs | DEM: N | its grid | processes: windows | and memory | SPH: grid | windows | memory |
  | ---: | ---: | --- | ---: | ---: | --- | ---: | ---: |
{chr(10).join("  " + row for row in need_rows)}

  | run | grid | processes: windows | and memory |
  | --- | --- | ---: | ---: |
{chr(10).join("  " + row for row in big_rows)}

  Where a row needs more processes than it has GPUs, the run is refused in one line
  (scripts/mpi_scaling.py lists it as not run).
- A decomposed step reuses its buffers (the grid and the model's per-particle arrays,
  and the exchange's send and receive buffers and its owned and local sets, each held
  at a capacity that grows by a quarter when a count passes it) and reads the device's
  checks (SPH's record, the cells a particle crossed) every 20 steps as one process
  does; only index arrays and masks come from cupy's pool each step.
- Not modelled: the loss of the CUDA graph in a decomposed step (a few launches' worth
  at these sizes, docs/PERFORMANCE.md's small-N table), imbalance as the flow moves
  between rebalances.
"""
    out = Path(args.out)
    old = out.read_text() if out.exists() else ""
    start, end = "<!-- mpi_scaling.py: measured", "<!-- mpi_scaling.py: end"
    if start in old and end in old:  # the measurements beside the model stay
        last = old.index("-->", old.rindex(end)) + 3
        text = text.rstrip("\n") + "\n\n" + old[old.index(start):last] + "\n"
    out.write_text(text)
    print(text.split("## DEM")[0][-400:])
    for name, data in (("DEM strong", dem_strong), ("DEM weak", dem_weak),
                       ("SPH strong", sph_strong), ("SPH weak", sph_weak)):
        print(name + ": " + ", ".join(f"{r['gpus']} GPUs {100 * r['efficiency']:.0f} %"
                                      for r in data[1:]))
    print("1e9 dam break: " + ", ".join(f"{r['gpus']} GPUs {r['ms']:.1f} ms/step" for r in big))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
