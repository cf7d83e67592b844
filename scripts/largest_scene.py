"""The largest scene one card holds, DEM and SPH: docs/PERFORMANCE.md, "The largest scene".

    python3 scripts/largest_scene.py                      # on the GPU, the whole card
    python3 scripts/largest_scene.py --backend numpy --limit-gib 0.05   # anywhere

Each model's scene is built and stepped (--steps, 3) at growing sizes, doubling the
particle count until a size is refused, then bisecting between the largest that ran and
the smallest refused until they are within --tolerance (5 %) of each other. A refusal is
our own memory check (MemoryError, before anything is allocated), cupy's OutOfMemoryError
(an allocation the check did not foresee), or the grid: one process hashes at most 2^24
cells, a bound the SPH dam break meets before memory.

- DEM: the sample's block (the default physics) of N particles of radius 1/s, s^3 >= N
  the least, so the block fills the box [-1, 1]^3; grid side min(next power of two of s,
  256): beyond 256^3 cells the hash wraps (the sample's design), cells alias and hold more
  particles. The jitter is the array library's generator (cupy's on the GPU) rather than
  the C library's rand(), which is too slow to draw for hundreds of millions.
- SPH: the 2D dam break (particles.scene.cases.dambreak) at growing resolution (the
  particles across the column), N growing with its square.

--limit-gib fakes a smaller card: our check sees at most that much free, and on the GPU
cupy's pool is capped there too. Bytes per particle: the model's (what the check adds up),
and measured: cupy's pool in use after the steps (on the numpy backend, tracemalloc's
count of NumPy's allocations) and the device memory taken (cudaMemGetInfo), both over N.
Writes docs/figures/largest_scene.json and its section of docs/PERFORMANCE.md (bench.py
keeps that section when it rewrites the page).
"""
from __future__ import annotations

import argparse
import datetime
import gc
import json
import math
import platform
import re
import shlex
import sys
import time
import tracemalloc
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
if str(HERE) not in sys.path:
    sys.path.insert(1, str(HERE))

import numpy as np
from bench import _card, _git_commit
from bench_report import LARGEST_SCENE_HEADING, largest_scene_section

from particles import grid as grid_module
from particles.backends import host_memory
from particles.grid import MAX_GRID_CELLS, MAX_PARTICLES

MODELS = ("dem", "sph")
WEIGHT = {"dem": 2.0, "sph": 1.0}  # shares of --seconds: DEM's largest sizes take longer
DEM_MAX_SIDE = round(MAX_GRID_CELLS ** (1 / 3))  # 256: the widest cube one process hashes
# rows of the DEM block made at a time: its scratch (about 40 B a row) stays far below the
# tolerance of the search
CHUNK = 1 << 22


# -- memory: the cap, what is held -----------------------------------------------------------
class Memory:
    """What the backend holds now, and the cap that fakes a smaller card."""

    def __init__(self, backend: str, limit: int | None):
        self.backend, self.limit = backend, limit
        self.baseline = 0  # held before a probe: modules and caches are not the scene's
        self._real = grid_module.available_memory
        if backend == "cuda":
            import cupy as cp
            self.cp = cp
            self._pool_limit = cp.get_default_memory_pool().get_limit()  # 0: none
            if limit is not None:
                cp.get_default_memory_pool().set_limit(size=limit)
        else:
            tracemalloc.start()  # NumPy reports its allocations to it

    def held(self) -> int:
        if self.backend == "cuda":
            return int(self.cp.get_default_memory_pool().used_bytes())
        return tracemalloc.get_traced_memory()[0]

    def device_used(self) -> int | None:
        if self.backend != "cuda":
            return None
        free, total = self.cp.cuda.runtime.memGetInfo()
        return int(total - free)

    def free_all(self) -> None:
        gc.collect()
        if self.backend == "cuda":
            self.cp.cuda.Device().synchronize()
            self.cp.get_default_memory_pool().free_all_blocks()
            self.cp.get_default_pinned_memory_pool().free_all_blocks()

    def available(self, backend) -> tuple[int, str]:
        """grid.available_memory with the cap: the check sees at most the cap less what
        the probe holds so far."""
        free, where = self._real(backend)
        if self.limit is None:
            return free, where
        return min(free, max(0, self.limit - (self.held() - self.baseline))), \
            f"{where} (capped at {self.limit / 2**30:.3g} GiB)"

    def __enter__(self):
        grid_module.available_memory = self.available
        return self

    def __exit__(self, *exc):
        grid_module.available_memory = self._real
        if self.backend == "cuda":
            self.cp.get_default_memory_pool().set_limit(size=self._pool_limit)
        else:
            tracemalloc.stop()


def refusal(exc: BaseException) -> str | None:
    """Why a size was refused ("memory", "out of memory", "grid"), or None for a failure
    that is no bound (reported as an error)."""
    name = type(exc).__name__
    text = str(exc)
    if isinstance(exc, MemoryError) and "OutOfMemory" not in name:
        return "memory"  # our check, before allocating (or the host's own)
    if "OutOfMemory" in name or ("memory" in text.lower() and "CUDA" in name):
        return "out of memory"
    if isinstance(exc, ValueError) and "cells" in text and ("allowed" in text or "at most" in text):
        return "grid"
    return None


# -- the scenes ----------------------------------------------------------------------------
def cube_side(n: int) -> int:
    """The least s with s^3 >= n, in integers (the sample's powf gives 65 for 64^3)."""
    s = max(1, round(n ** (1 / 3)))
    while s ** 3 < n:
        s += 1
    while s > 1 and (s - 1) ** 3 >= n:
        s -= 1
    return s


def dem_scene(n: int) -> dict:
    s = cube_side(n)
    side = min(1 << max(0, (s - 1).bit_length()), DEM_MAX_SIDE)
    return {"n": n, "side": s, "radius": 1.0 / s, "grid": side}


def block_rows(lo: int, hi: int, side: int, radius, xp):
    """Rows lo..hi-1 of the block as a host (k, 4) float32 array: the lattice of spacing
    one diameter from the corner (-1, -1, -1), jittered by 1 % of the radius; computed
    with ``xp`` (cupy on the GPU: the host is too slow for hundreds of millions)."""
    f = np.float32
    r = f(radius)
    i = xp.arange(lo, hi, dtype=np.int64)
    pos = xp.empty((hi - lo, 4), dtype=f)
    for k, axis in enumerate((i % side, (i // side) % side, i // (side * side))):
        pos[:, k] = axis.astype(f)
    del i
    jitter = xp.random.default_rng(1973 + lo).random((hi - lo, 3), dtype=f)
    pos[:, :3] = pos[:, :3] * (r * f(2)) + (r - f(1)) + (jitter * f(2) - f(1)) * (r * f(0.01))
    pos[:, 3] = 1
    return pos.get() if hasattr(pos, "get") else pos


def build_dem(n: int, backend: str):
    from particles.models.dem import ParticleSystem
    sc = dem_scene(n)
    ps = ParticleSystem(n, sc["grid"], backend=backend, particle_radius=sc["radius"])
    xp = ps.backend.xp
    for lo in range(0, n, CHUNK):
        ps.set_array("position", block_rows(lo, min(n, lo + CHUNK), sc["side"], sc["radius"],
                                            xp), lo)
    info = dict(sc, num_cells=ps.num_cells, sort=ps.sort,
                model_bytes_per_particle=ps.grid.bytes_per_particle,
                model_bytes_per_cell=grid_module.BYTES_PER_CELL)
    return ps, info


def build_sph(resolution: int, backend: str):
    from particles.models import sph
    from particles.scene import cases
    s = sph.SPHSystem(cases.dambreak(resolution), backend=backend)
    info = {"n": s.n, "resolution": resolution, "grid": list(s.sides), "num_cells": s.num_cells,
            "sort": s.sort, "model_bytes_per_particle": s.grid.bytes_per_particle,
            "model_bytes_per_cell": grid_module.BYTES_PER_CELL}
    return s, info


def probe(model: str, size: int, backend: str, steps: int, memory: Memory) -> dict:
    """Build the scene of ``size`` (DEM: N; SPH: resolution) and take ``steps`` steps."""
    memory.free_all()
    held0, device0 = memory.held(), memory.device_used()
    memory.baseline = held0
    t0 = time.perf_counter()
    out: dict = {"size": size}
    system = None
    try:
        system, info = (build_dem if model == "dem" else build_sph)(size, backend)
        out.update(info)
        out["build_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        system.advance(steps)
        system.backend.synchronize()
        out["steps_s"] = time.perf_counter() - t1
        n = out["n"]
        held = memory.held() - held0
        out.update(ok=True, steps=steps, held_bytes=held, held_per_particle=held / n)
        if device0 is not None:
            taken = memory.device_used() - device0
            # the pool's high water: blocks a step's sort freed stay cached in it
            pool = int(memory.cp.get_default_memory_pool().total_bytes())
            out.update(device_bytes=taken, device_per_particle=taken / n, pool_total_bytes=pool)
        if memory.backend != "cuda":
            out["peak_bytes"] = tracemalloc.get_traced_memory()[1] - held0
    except Exception as exc:  # noqa: BLE001 - a refusal is the answer; any other, reported
        out.update(ok=False, reason=refusal(exc) or "error",
                   error=f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
        if model == "dem":
            out.setdefault("n", size)
        elif "n" not in out:  # the check's message names the count it refused
            m = re.search(r"(\d+) particles", str(exc))
            out["n"] = int(m.group(1)) if m else None
    finally:
        system = None
        memory.free_all()
    out["wall_s"] = time.perf_counter() - t0
    return out


# -- the search ----------------------------------------------------------------------------
def search(model: str, backend: str, steps: int, tolerance: float, deadline: float,
           memory: Memory, start: int, log=print) -> dict:
    """Doubling the particle count from ``start`` until refused, then bisecting."""
    power = 1 if model == "dem" else 2  # N grows as the size (DEM) or its square (SPH)
    top = MAX_PARTICLES if model == "dem" else 1 << 20
    probes: list[dict] = []
    ok = bad = None

    def run(size):
        r = probe(model, size, backend, steps, memory)
        probes.append(r)
        log(f"largest_scene: {model} size {size}: "
            + (f"N {r['n']} ran ({r['wall_s']:.1f} s)" if r["ok"] else
               f"refused ({r['reason']}): {r['error'][:160]}"))
        return r

    def ratio(a, b):  # the particle counts' ratio from the sizes
        return (b / a) ** power

    stop = None
    size = start
    while True:
        if time.perf_counter() > deadline:
            stop = "time"
            break
        r = run(size)
        if not r["ok"]:
            bad = r
            break
        ok = r
        if size >= top:
            stop = "largest size tried"
            break
        size = min(top, max(size + 1, math.ceil(size * 2 ** (1 / power))))
    while ok and bad and bad["reason"] != "error" and ratio(ok["size"], bad["size"]) > \
            1 + tolerance and bad["size"] - ok["size"] > 1:
        if time.perf_counter() > deadline:
            stop = "time"
            break
        r = run((ok["size"] + bad["size"]) // 2)
        if r["ok"]:
            ok = r
        elif r["reason"] == "error":
            bad = r
            break
        else:
            bad = r
    bound = stop or (bad["reason"] if bad else "none")
    return {"model": model, "largest": ok, "refused": bad, "bound": bound,
            "probes": probes}


# -- the run -------------------------------------------------------------------------------
def run(args, log=print) -> dict:
    limit = None if args.limit_gib is None else int(args.limit_gib * 2 ** 30)
    start = time.perf_counter()
    deadline = start + args.seconds
    meta = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "command": "python3 scripts/largest_scene.py " + shlex.join(args.argv),
            "commit": _git_commit(), "backend": args.backend, "steps": args.steps,
            "tolerance": args.tolerance, "limit_gib": args.limit_gib}
    with Memory(args.backend, limit) as memory:
        if args.backend == "cuda":
            from particles.backends.cuda import device_name
            free, total = memory.cp.cuda.runtime.memGetInfo()
            meta.update(device=_card() or device_name(), device_total_bytes=int(total),
                        device_free_bytes=int(free))
        else:
            meta.update(device=f"CPU ({platform.processor() or platform.machine()})",
                        host_free_bytes=host_memory())
        results = {}
        models = args.models.split(",")
        for k, model in enumerate(models):
            weights = sum(WEIGHT[m] for m in models[k:])
            share = (deadline - time.perf_counter()) * WEIGHT[model] / weights
            first = args.start_dem if model == "dem" else args.start_sph
            results[model] = search(model, args.backend, args.steps, args.tolerance,
                                    time.perf_counter() + share, memory, first, log)
    meta["elapsed_s"] = time.perf_counter() - start
    return {"meta": meta, "models": results}


def write(data: dict, out: Path, json_path: Path) -> None:
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(data, indent=1))
    section = "\n".join(largest_scene_section(data)).rstrip() + "\n"
    page = out.read_text() if out.exists() else "# Performance\n"
    head, sep, rest = page.partition(LARGEST_SCENE_HEADING)
    if sep:  # the section replaced where it stands, up to the next one
        nxt = rest.find("\n## ")
        page = head + section + (rest[nxt + 1:] if nxt >= 0 else "")
    else:
        page = page.rstrip() + "\n\n" + section
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page)


def parse_args(argv=None) -> argparse.Namespace:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="cuda", choices=("cuda", "numpy"))
    ap.add_argument("--models", default=",".join(MODELS),
                    help="comma-separated, of " + ", ".join(MODELS))
    ap.add_argument("--limit-gib", type=float, metavar="GIB",
                    help="fake a card of this much free memory (our check and cupy's pool)")
    ap.add_argument("--steps", type=int, default=3, help="steps at each size (3)")
    ap.add_argument("--tolerance", type=float, default=0.05,
                    help="bisect until the largest run and the smallest refused N are "
                         "this close (0.05)")
    ap.add_argument("--seconds", type=float, default=480.0,
                    help="time budget (480); a search cut short reports its bracket")
    ap.add_argument("--start-dem", type=int, default=1 << 16, help="first DEM N (65536)")
    ap.add_argument("--start-sph", type=int, default=50, help="first SPH resolution (50)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "PERFORMANCE.md"),
                    help="the page whose section is written (docs/PERFORMANCE.md)")
    ap.add_argument("--json", default=str(ROOT / "docs" / "figures" / "largest_scene.json"),
                    help="the measurements (docs/figures/largest_scene.json)")
    args = ap.parse_args(argv)
    args.argv = argv
    models = args.models.split(",")
    if not models or any(m not in MODELS for m in models) or len(set(models)) != len(models):
        ap.error(f"--models must name distinct models of {', '.join(MODELS)}; "
                 f"got {args.models!r}")
    if args.limit_gib is not None and not (args.limit_gib > 0 and math.isfinite(args.limit_gib)):
        ap.error(f"--limit-gib must be a positive number of GiB; got {args.limit_gib}")
    if args.steps < 0:
        ap.error(f"--steps must be >= 0; got {args.steps}")
    if not 0 < args.tolerance < 1:
        ap.error(f"--tolerance must be in (0, 1); got {args.tolerance}")
    if not args.seconds > 0:
        ap.error(f"--seconds must be > 0; got {args.seconds}")
    if args.start_dem < 1:
        ap.error(f"--start-dem must be >= 1 particle; got {args.start_dem}")
    if args.start_sph < 2:
        ap.error(f"--start-sph must be a resolution >= 2; got {args.start_sph}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    data = run(args)
    out, json_path = Path(args.out), Path(args.json)
    write(data, out, json_path)
    print()
    for line in largest_scene_section(data):
        if line.startswith("|") or line.startswith("- "):
            print(line)
    print(f"wrote {out} and {json_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
