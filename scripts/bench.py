"""Speed of the port, per kernel and against the native CUDA sample: docs/PERFORMANCE.md.

    python3 scripts/bench.py --seconds 210 --native /path/to/particles_native

Run on a CUDA machine from the repository root; --native names the driver of the
unmodified CUDA sample (without it the native columns stay empty): scripts/native/driver.cu,
built against the sample's own files, which stay outside the repository, by
`bash scripts/native/build.sh CUDA_SAMPLES_CHECKOUT .native` (.native/particles_native).
Cases: the DEM default physics at N = 16384 (grid 64), 262144 (grid 64),
2097152 (grid 128, radius 1/128) and 16777216 (grid 256, radius 1/256), each in its
variants (kernel by kernel; a CUDA graph; the graph with integrate+hash fused; that with
the one-sweep sort, without and with the reorder fused into its last pass; with cupy's
sort instead of ours; at 16384 the one-block sort; the grid's fast mode), and the SPH dam break
(particles.scene.cases.dambreak, 2D) at resolutions 707 and 2000 (about 1 and 8 million
particles), with the CFL time step (one read-back per step, its maxima by one kernel or
by array expressions), with a fixed one, and with Verlet. For each: ms per step (median of
the steps after a warm-up, CUDA events either side of each), particles per
second, the time of each kernel (median over instrumented steps, events either
side of each launch), the bytes each kernel must move (particles/perf.py) and
the floor they imply at the device-to-device copy bandwidth measured first in
the same run, and the bytes held per particle. The native sample (its
unmodified kernels and update() sequence, timed by its own driver the same
way, from the same initial state: the init checksums are compared) runs the
same number of steps right after each DEM case.

Each case runs in its own process (a crash or a hung kernel loses that case
only) within a share of --seconds; the whole run ends within --seconds plus
a few seconds of writing. The last lines printed are a short summary. This file
measures and writes the JSON; scripts/bench_report.py renders the page from it.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
if str(HERE) not in sys.path:  # bench_report beside this file, however this file was loaded
    sys.path.insert(1, str(HERE))

from bench_report import (
    best_variant,
    error_text,
    largest_scene_section,
    render_markdown,
    sort_label,
    sph_steps_section,
    summary_lines,
)

from particles import perf
from particles.backends.radix_plan import RADIX_BLOCK_MAX_KEYS

DT = 0.5  # the sample's time step


@dataclass(frozen=True)
class Case:
    name: str
    kind: str                  # "dem" or "sph"
    n: int = 0                 # DEM particles
    grid: int = 0              # DEM grid side
    radius: float = 0.0        # DEM particle radius
    resolution: int = 0        # SPH dam break: particles across L
    weight: float = 1.0        # share of the time budget
    max_steps: int = 300
    kernel_steps: int = 20
    options: dict = field(default_factory=dict)


CASES = [
    Case("dem-16k", "dem", n=16384, grid=64, radius=1 / 64, weight=1.0),
    Case("dem-262k", "dem", n=262144, grid=64, radius=1 / 64, weight=1.0),
    Case("dem-2m", "dem", n=2097152, grid=128, radius=1 / 128, weight=1.5),
    Case("dem-16m", "dem", n=16777216, grid=256, radius=1 / 256, weight=3.0, max_steps=200,
         kernel_steps=10),
    Case("sph-1m", "sph", resolution=707, weight=1.5, max_steps=200, kernel_steps=10),
    Case("sph-8m", "sph", resolution=2000, weight=3.0, max_steps=100, kernel_steps=5),
]
# small cases for checking the script itself (any backend, seconds)
TEST_CASES = [
    Case("dem-test", "dem", n=4096, grid=32, radius=1 / 32, max_steps=20, kernel_steps=3),
    Case("sph-test", "sph", resolution=10, max_steps=5, kernel_steps=2),
]
ALL_CASES = {c.name: c for c in CASES + TEST_CASES}
DEFAULT_CASES = [c.name for c in CASES]

DEM_VARIANTS = [
    ("launches", {"cuda_graph": False, "fuse_integrate_hash": False, "sort": "radix"}),
    ("graph", {"cuda_graph": True, "fuse_integrate_hash": False, "sort": "radix"}),
    ("graph+fused", {"cuda_graph": True, "fuse_integrate_hash": True, "sort": "radix"}),
    ("graph+fused+onesweep-sort", {"cuda_graph": True, "fuse_integrate_hash": True,
                                   "sort": "onesweep", "fuse_reorder": False}),
    # the reorder's gather in the sort's last pass, the cells found from the keys after it
    ("graph+fused+onesweep-sort+fused-reorder", {"cuda_graph": True, "fuse_integrate_hash": True,
                                                 "sort": "onesweep", "fuse_reorder": True}),
    ("graph+fused+cupy-sort", {"cuda_graph": True, "fuse_integrate_hash": True, "sort": "cupy"}),
    # timed only where the sort runs in one block (N <= RADIX_BLOCK_MAX_KEYS)
    ("graph+fused+block-sort", {"cuda_graph": True, "fuse_integrate_hash": True,
                                "sort": "radix-block"}),
    # grid mode fast: the counting sort, the state kept in cell order (other bits)
    ("graph+fused+fast", {"cuda_graph": True, "fuse_integrate_hash": True, "sort": "radix",
                          "fast": True}),
]
# symplectic (the scene's) with the CFL step, then with it fixed, then Verlet (one
# evaluation per step, the balanced preset's scheme) with the CFL step
# the default (one captured graph per step, dt on the device), the same launched kernel by
# kernel, and Verlet (one evaluation per step)
# grid mode fast: the counting sort, the state in cell order; "-h": its cells of half the
# support, 125 visited (stencil 2)
# "-list": its neighbour list with the default skin, kept over steps (launched kernel by
# kernel: each step reads the largest displacement back)
SPH_VARIANTS = ["symplectic", "symplectic-launches", "verlet", "symplectic-fast",
                "symplectic-fast-h", "symplectic-fast-list"]
NATIVE_SHARE = 0.25  # of a DEM case's time for the native sample


# -- one case, in its own process ----------------------------------------------------------
def _free_pool(backend_name: str) -> None:
    if backend_name == "cuda":
        import cupy as cp
        cp.cuda.Device().synchronize()
        cp.get_default_memory_pool().free_all_blocks()


def _pool_used(backend_name: str) -> int | None:
    if backend_name != "cuda":
        return None
    import cupy as cp
    cp.cuda.Device().synchronize()
    return int(cp.get_default_memory_pool().used_bytes())


def _relabel_sort(d: dict, sort: str) -> dict:
    return {(sort_label(sort) if k == "sort" else k): v for k, v in d.items()}


def run_dem(case: Case, backend: str, seconds: float, variants=None, save=None) -> dict:
    import numpy as np

    from particles.models.dem import ParticleSystem, grid_positions
    t0 = time.perf_counter()
    pos = grid_positions(case.n, case.radius)  # the sample's reset("grid"), once for all
    vel = np.zeros_like(pos)
    out = {"name": case.name, "kind": "dem", "n": case.n, "grid": case.grid,
           "radius": case.radius, "num_cells": case.grid ** 3,
           "key_bits": max(1, (case.grid ** 3 - 1).bit_length()),
           "init_checksum": int(pos.view(np.uint32).sum(dtype=np.uint64)),
           "setup_s": time.perf_counter() - t0, "variants": []}
    variants = variants or [(name, o) for name, o in DEM_VARIANTS  # the block sort: small N
                            if o["sort"] != "radix-block" or case.n <= RADIX_BLOCK_MAX_KEYS]
    clock = perf.Clock(backend)
    steps_target = case.max_steps
    for k, (name, options) in enumerate(variants):
        left = seconds - (time.perf_counter() - t0)
        share = left / (len(variants) - k)
        v = {"variant": name, "options": options}
        out["variants"].append(v)
        if share < 1.0:
            v["error"] = f"skipped: {left:.1f} s of the case's budget left"
            continue
        ps = None
        try:
            used0 = _pool_used(backend)
            ps = ParticleSystem(case.n, case.grid, backend=backend, particle_radius=case.radius,
                                **options)
            v["backend"] = ps.backend_note
            ps.set_array("position", pos)
            ps.set_array("velocity", vel)
            times = perf.time_steps(lambda p=ps: p.update(DT), clock, warmup=10,
                                    max_steps=steps_target, seconds=0.55 * share)
            if k == 0:
                steps_target = len(times)  # the other variants run as many steps
            used1 = _pool_used(backend)
            ps.timestep = DT
            kernels, done = perf.time_kernels(ps, clock, case.kernel_steps, seconds=0.2 * share)
            occupied = perf.occupied_cells(ps)
            # the numpy backend's twins stand for the kernels of a fused sort
            sort = "counting" if options.get("fast") else \
                options["sort"] if backend == "cuda" or ps.fuse_reorder else "radix"
            model = perf.dem_bytes(case.n, ps.num_cells, ps.key_bits, occupied,
                                   options["fuse_integrate_hash"], sort, ps.fuse_reorder)
            if ps.fuse_reorder:  # the sort's kernels then hold the reorder's gather too
                sort += "+reorder"
            final = ps.get_array("position")
            v.update(ms=times, ms_median=perf.median(times), ms_mean=sum(times) / len(times),
                     steps=len(times), warmup=10, kernels_ms=_relabel_sort(kernels, sort),
                     kernel_steps=done, bytes=_relabel_sort(model, sort), occupied=occupied,
                     array_bytes=perf.array_bytes(ps, device_only=backend == "cuda"),
                     pool_bytes=None if used0 is None else used1 - used0,
                     finite=bool(np.isfinite(final).all()),
                     sorter=ps.grid.sort,
                     graph=(ps.grid.capture.graph.failure or "captured")
                     if ps.grid.capture.active else None)
        except Exception as exc:  # noqa: BLE001 - logged, the next variant goes on
            v["error"] = error_text(exc)
        finally:
            ps = None  # freed before the pool is emptied
            _free_pool(backend)
            if save:
                save(out)
    out["wall_s"] = time.perf_counter() - t0
    return out


def run_sph(case: Case, backend: str, seconds: float, save=None) -> dict:
    import numpy as np

    from particles.models import sph
    from particles.scene import cases
    t0 = time.perf_counter()
    scene = cases.dambreak(case.resolution)
    out = {"name": case.name, "kind": "sph", "resolution": case.resolution, "variants": []}
    s = None
    try:
        used0 = _pool_used(backend)
        s = sph.SPHSystem(scene, backend=backend)
        used1 = _pool_used(backend)
        info = s.particles.info
        out.update(n=s.n, n_fluid=int(info["num_fluid"]), n_wall=int(info["num_wall"]),
                   sides=list(s.sides), num_cells=s.num_cells,
                   key_bits=max(1, (s.num_cells - 1).bit_length()),
                   setup_s=time.perf_counter() - t0, backend=s.backend_note,
                   array_bytes=perf.array_bytes(s, device_only=backend == "cuda"),
                   pool_bytes=None if used0 is None else used1 - used0,
                   model_bytes_per_particle=s.bytes_per_particle)
    except Exception as exc:  # noqa: BLE001
        out["error"] = error_text(exc)
        return out
    clock = perf.Clock(backend)
    steps_target = case.max_steps
    for k, name in enumerate(SPH_VARIANTS):
        left = seconds - (time.perf_counter() - t0)
        share = left / (len(SPH_VARIANTS) - k)
        v = {"variant": name}
        out["variants"].append(v)
        if share < 1.0:
            v["error"] = f"skipped: {left:.1f} s of the case's budget left"
            continue
        try:
            if name != "symplectic":  # a system of its own (sphVerletD is compiled on demand)
                s = None
                _free_pool(backend)
                s = sph.SPHSystem(scene.replace(integrator="verlet") if name == "verlet"
                                  else scene, backend=backend,
                                  cuda_graph=name != "symplectic-launches",
                                  fast=name.startswith("symplectic-fast"),
                                  stencil=2 if name == "symplectic-fast-h" else 1,
                                  skin=sph.DEFAULT_SKIN if name == "symplectic-fast-list"
                                  else None)
            times = perf.time_steps(s.advance, clock, warmup=5, max_steps=steps_target,
                                    seconds=0.55 * share, batch=20)
            if k == 0:
                steps_target = len(times)
            kernels, done = perf.time_kernels(s, clock, case.kernel_steps, seconds=0.2 * share)
            occupied = perf.occupied_cells(s)
            sort = s.sort if backend == "cuda" or s.grid.fast else "radix"
            model = perf.sph_bytes(out["n_fluid"], out["n_wall"], s.num_cells, out["key_bits"],
                                   dim=s.scene.dim, occupied=occupied,
                                   walls=bool(s.flags["PARTICLES_SPH_WALLS"]),
                                   summation=s.scene.density_mode == "summation",
                                   integrator=s.scene.integrator, sort=sort,
                                   stencil=s.stencil,
                                   list_entries=s.list_candidates if s.skin else None)
            rho = s.backend.to_host(s.rho)
            v.update(ms=times, ms_median=perf.median(times), ms_mean=sum(times) / len(times),
                     steps=len(times), warmup=5, kernels_ms=_relabel_sort(kernels, sort),
                     kernel_steps=done, bytes=_relabel_sort(model, sort), occupied=occupied,
                     dt=s.last_dt, sim_time=s.time, finite=bool(np.isfinite(rho).all()))
            if s.skin:
                v.update(list_builds=s.list_builds, list_entries=s.list_candidates)
        except Exception as exc:  # noqa: BLE001
            v["error"] = error_text(exc)
        if save:
            save(out)
    out["wall_s"] = time.perf_counter() - t0
    return out


def run_warmup(backend: str, save=None) -> dict:
    """The copy bandwidth, the device's name, and the kernels compiled (into cupy's cache)."""
    out = {"backend": backend}
    out["bandwidth"] = perf.copy_bandwidth(backend)
    if save:  # kept even if the compilation below runs out of time
        save(out)
    if backend == "cuda":
        import cupy as cp

        from particles.backends.cuda import CudaBackend, device_name
        out["device"] = device_name()
        out["cupy"] = cp.__version__
        out["cuda_runtime"] = cp.cuda.runtime.runtimeGetVersion()
        if save:
            save(out)
        t = time.perf_counter()
        from particles.models import sph
        from particles.scene import cases
        for defines in (None, sph.model_flags(cases.dambreak(10))):
            CudaBackend(defines)
        out["compile_s"] = time.perf_counter() - t
    else:
        out["device"] = f"CPU ({platform.processor() or platform.machine()})"
    import numpy
    out["numpy"] = numpy.__version__
    return out


def run_one(name: str, backend: str, seconds: float, save=None) -> dict:
    """One case (or the warm-up); ``save(result)`` after each variant, so that a case
    stopped by its time limit still reports what it measured."""
    if name == "warmup":
        return run_warmup(backend, save)
    case = ALL_CASES[name]
    return run_dem(case, backend, seconds, save=save) if case.kind == "dem" else \
        run_sph(case, backend, seconds, save=save)


# -- the native sample ---------------------------------------------------------------------
def parse_native(text: str) -> dict:
    """The driver's lines ("native k=v ...", "native_kernels k=v ...") as one dict."""
    out: dict = {}
    for line in text.splitlines():
        words = line.split()
        if not words or words[0] not in ("native", "native_kernels", "native_init"):
            continue
        target = out.setdefault("kernels_ms", {}) if words[0] == "native_kernels" else out
        for word in words[1:]:
            key, sep, value = word.partition("=")
            if not sep:
                continue
            for kind in (int, float, str):  # int first: checksums exceed 2^53
                try:
                    target[key] = kind(value)
                    break
                except ValueError:
                    continue
    return out


def run_native(binary: str, case: Case, steps: int, seconds: float) -> dict:
    cmd = [binary, str(case.n), str(case.grid), repr(case.radius), str(max(1, steps)), "10",
           f"{max(1.0, 0.6 * seconds):.1f}", str(case.kernel_steps)]
    try:
        result = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 15,
                                check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {seconds + 15:.0f} s", "command": shlex.join(cmd)}
    except OSError as exc:
        return {"error": f"{exc.__class__.__name__}: {exc}", "command": shlex.join(cmd)}
    out = parse_native(result.stdout)
    out["command"] = shlex.join(cmd)
    if result.returncode != 0 or "ms_median" not in out:
        out["error"] = f"exit {result.returncode}: {(result.stderr or result.stdout)[-800:]}"
    return out


# -- the run -------------------------------------------------------------------------------
def _child(name: str, backend: str, seconds: float, timeout: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "result.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--one", name, "--backend",
               backend, "--seconds", f"{seconds:.1f}", "--json-out", str(path)]
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH",
                                                                                   ""))
        try:
            result = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                                    check=False)
        except subprocess.TimeoutExpired as exc:
            partial = json.loads(path.read_text()) if path.exists() else {}
            partial.setdefault("error", f"timed out after {timeout:.0f} s: "
                                        f"{(exc.stderr or b'')[-400:]!r}")
            return partial
        if path.exists():
            data = json.loads(path.read_text())
            if result.returncode != 0:
                data.setdefault("error", f"exit {result.returncode}: {result.stderr[-800:]}")
            return data
        return {"error": f"exit {result.returncode}, no result: "
                         f"{(result.stderr or result.stdout)[-1500:]}"}


def _git_commit() -> str:
    """HEAD, and how many files the measured tree changes from it (a run of uncommitted
    work says so)."""
    def git(*args):
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                              timeout=10, check=False).stdout
    try:
        head = git("rev-parse", "--short", "HEAD").strip() or "?"
        changed = [ln for ln in git("status", "--porcelain", "--untracked-files=no").splitlines()
                   if ln.strip()]
    except (OSError, subprocess.TimeoutExpired):
        return "?"
    return f"{head} + {len(changed)} changed files" if changed else head


def _card() -> str | None:
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version,memory.total",
                              "--format=csv,noheader"], capture_output=True, text=True,
                             timeout=20, check=False).stdout.strip()
        return out.splitlines()[0] if out else None
    except (OSError, subprocess.TimeoutExpired):
        return None


def run_all(args, write=None) -> dict:
    """Every case in its own process within args.seconds; ``write(data)`` after each."""
    start = time.perf_counter()
    deadline = start + args.seconds
    names = args.cases.split(",") if args.cases else DEFAULT_CASES
    for name in names:
        if name not in ALL_CASES:
            raise SystemExit(f"bench.py: unknown case {name!r}; known: {sorted(ALL_CASES)}")
    native = args.native if args.native and os.access(args.native, os.X_OK) else None
    meta = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "command": "python3 scripts/bench.py " + shlex.join(args.argv), "commit": _git_commit(),
            "backend": args.backend, "seconds": args.seconds,
            "native": native or (f"not run: {args.native} is not an executable file"
                                 if args.native else "not run (no --native)")}
    print(f"bench: {len(names)} cases in {args.seconds:.0f} s, backend {args.backend}, native "
          f"{native or 'none'}", flush=True)
    warm = _child("warmup", args.backend, 60, timeout=min(120, max(10, args.seconds * 0.25)))
    bandwidth = warm.get("bandwidth") or {"bandwidth": float("nan"), "method": "failed",
                                          "bytes_copied": 0, "repeats": 0, "ms": float("nan")}
    meta["device"] = _card() if args.backend == "cuda" and _card() else warm.get("device", "?")
    for key in ("cupy", "cuda_runtime", "compile_s", "numpy"):
        if key in warm:
            meta[key] = warm[key]
    if "error" in warm:
        meta["warmup_error"] = warm["error"]
    print(f"bench: {meta['device']}; copy {bandwidth['bandwidth'] / 1e9:.1f} GB/s; "
          f"{time.perf_counter() - start:.0f} s", flush=True)
    data = {"meta": meta, "bandwidth": bandwidth, "cases": []}
    todo = [ALL_CASES[n] for n in names]
    for k, case in enumerate(todo):
        left = deadline - time.perf_counter()
        weights = sum(c.weight for c in todo[k:])
        share = left * case.weight / weights
        ours = share * (1 - NATIVE_SHARE) if case.kind == "dem" and native else share
        if ours < 3:
            data["cases"].append({"name": case.name, "kind": case.kind, "n": case.n or None,
                                  "error": f"skipped: its share, {ours:.1f} s of the "
                                           f"{left:.0f} s left, is too short",
                                  "variants": []})
            continue
        # the child keeps to `ours`; its timeout adds start-up and module load
        result = _child(case.name, args.backend, ours, timeout=max(5.0, min(ours + 30, left)))
        result.setdefault("name", case.name)
        result.setdefault("kind", case.kind)
        result.setdefault("variants", [])
        if case.kind == "dem":
            result.setdefault("n", case.n)
            result.setdefault("grid", case.grid)
            result.setdefault("radius", case.radius)
            result.setdefault("num_cells", case.grid ** 3)
            result.setdefault("key_bits", max(1, (case.grid ** 3 - 1).bit_length()))
        if case.kind == "dem" and native:
            steps = next((v["steps"] for v in result["variants"] if "steps" in v), 50)
            budget = max(3.0, min(share * NATIVE_SHARE, deadline - time.perf_counter() - 2))
            result["native"] = run_native(native, case, steps, budget)
        data["cases"].append(result)
        meta["elapsed_s"] = time.perf_counter() - start
        if write:
            write(data)
        b = best_variant(result)
        print(f"bench: {case.name} done at {time.perf_counter() - start:.0f} s"
              + (f"; best {b['variant']} {b['ms_median']:.4f} ms" if b else "; FAILED")
              + (f"; native {result['native'].get('ms_median', 'failed')}" if "native" in result
                 else ""), flush=True)
    meta["elapsed_s"] = time.perf_counter() - start
    return data


def parse_args(argv=None) -> argparse.Namespace:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=210.0,
                    help="time budget of the whole run (210); each case gets a share")
    ap.add_argument("--native", metavar="PATH", help="the native sample's driver binary")
    ap.add_argument("--backend", default="cuda", choices=("cuda", "numpy"))
    ap.add_argument("--cases", help="comma-separated case names (default: "
                                    + ",".join(DEFAULT_CASES) + "; test cases: "
                                    + ",".join(c.name for c in TEST_CASES) + ")")
    ap.add_argument("--out", default=str(ROOT / "docs" / "PERFORMANCE.md"),
                    help="Markdown report (docs/PERFORMANCE.md); the JSON goes beside it")
    ap.add_argument("--one", metavar="CASE", help=argparse.SUPPRESS)
    ap.add_argument("--json-out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.argv = argv
    return args


def run_child(args) -> int:
    """--one CASE: one case in this process (the parent's child), its result as JSON at
    --json-out, rewritten after each variant."""
    path = Path(args.json_out)

    def save(partial: dict) -> None:
        tmp = path.with_suffix(".part")
        tmp.write_text(json.dumps(partial))
        tmp.replace(path)
    try:
        result = run_one(args.one, args.backend, args.seconds, save)
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        result = {"name": args.one, "error": error_text(exc)}
    save(result)
    return 0


def write_outputs(out: Path, data: dict) -> Path:
    """The page at ``out`` and the JSON beside it (its path returned); the SPH steps at
    small N (figures/sph_steps_cuda.json beside the page, from scripts/bench_sph.py) and
    the largest scene (figures/largest_scene.json, scripts/largest_scene.py) follow as
    sections of their own."""
    json_path = out.with_suffix(".json")
    page = render_markdown(data)
    steps = out.parent / "figures" / "sph_steps_cuda.json"
    if steps.exists():
        page = page.rstrip() + "\n\n" + "\n".join(sph_steps_section(json.loads(steps.read_text())))
    largest = out.parent / "figures" / "largest_scene.json"  # scripts/largest_scene.py
    if largest.exists():
        page = page.rstrip() + "\n\n" + "\n".join(
            largest_scene_section(json.loads(largest.read_text())))
    out.write_text(page)
    json_path.write_text(json.dumps(data, indent=1))
    return json_path


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.one:
        return run_child(args)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # after every case, so that a run stopped early keeps its report
    data = run_all(args, lambda partial: write_outputs(out, partial))
    json_path = write_outputs(out, data)
    print()
    for line in summary_lines(data):
        print(line)
    print(f"wrote {out} and {json_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
