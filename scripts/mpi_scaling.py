"""Strong and weak scaling of a decomposed run, measured on the GPUs mpiexec gives.

Run once per machine, with as many processes as GPUs::

    mpiexec -n 8 python3 scripts/mpi_scaling.py --backend cuda [--largest]
    mpiexec -n 2 python3 scripts/mpi_scaling.py --backend numpy --scale tiny   # a check

With N processes it measures every count of GPUs 1, 2, 4, ... up to N (and N): the one
count on process 0 alone (the one-process Simulation, the baseline), the others on the
first R processes (each its own GPU where the host has them; the rest wait):

- strong scaling: the DEM sample's scene at 16,777,216 particles (the box filled, grid
  256^3) and the 2D dam break at resolution 2000 (about 8 M), the same scene on R GPUs;
- weak scaling: 16 M DEM particles per GPU (the box filled finer) and about 8 M SPH
  particles per GPU (the dam break sqrt(R) times finer);
- each: ms per step over ``--steps`` steps after a warm-up, the efficiency against one
  GPU (strong t_1 / (R t_R), weak t_1 / t_R), the exchange's share of the step (the
  process that spent the most there), and for strong scaling whether the state after
  the run has the one-process bits (every array, gathered on process 0);
- ``--largest``: the largest DEM run (up to 10^9 particles) and dam break that the
  processes' GPUs and the grid's windows allow (each within the model's hash: 2^24
  cells, 2^31 where the domain's cells made it hash in 32 bits), a few hundred steps
  each, frames as .pvtu (first and last) under ``--largest-out``.

A configuration that cannot run (a domain beyond 2^31 cells, a window beyond its hash,
memory) is listed with the line it was refused with. Writes
docs/figures/scaling_<backend>_<scale>.json (and largest_<backend>_<scale>.json) and the
sections "Measured" in docs/SCALING.md and docs/PERFORMANCE.md (``--doc``; each part's
section replaced by the next run of it) beside the model's predictions
(scripts/scaling_model.py), with the date, the cards and the command; the summary comes
last.
"""
from __future__ import annotations

import argparse
import datetime
import gc
import hashlib
import json
import math
import platform
import re
import shlex
import socket
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import numpy as np  # noqa: E402
from mpi_exchange import dem_scene, sph_scene  # noqa: E402

from particles.distributed import DistributedSimulation  # noqa: E402
from particles.simulation import Simulation  # noqa: E402
from particles.transport import (  # noqa: E402
    LoneFailure,
    SharedFailure,
    Transport,
    abort_world,
    world,
)

# the scenes and counts of each scale: "full" the issue's, "tiny" seconds on the CPU
SCALES = {
    "full": {"dem_n": 16_777_216, "dem_grid": 256, "sph_res": 2000, "steps": 200,
             "warmup": 5, "largest_dem": ((1_000_000_000, 1024), (134_217_728, 512),
                                          (16_777_216, 256)),
             "largest_sph": (22286, 16000, 11314, 8000, 5657, 4000, 2828, 2000),
             "largest_steps": 200},
    "tiny": {"dem_n": 2048, "dem_grid": 32, "sph_res": 16, "steps": 6, "warmup": 2,
             # the first DEM candidate's domain (2048^3) holds more than 2^31 cells: refused
             "largest_dem": ((4096, 2048), (32768, 64), (4096, 16)), "largest_sph": (24, 16),
             "largest_steps": 4},
}
# a page's sections, one per part ("scaling", "largest"), each replaced by the next run
# that measures it (scaling_model.py keeps them when it rewrites docs/SCALING.md)
START = "<!-- mpi_scaling.py: measured {} -->"
END = "<!-- mpi_scaling.py: end {} -->"
FAILURES = (ValueError, MemoryError, RuntimeError, SharedFailure)  # a configuration refused


def gpu_counts(size: int) -> list[int]:
    """1, 2, 4, ... up to ``size``, and ``size``."""
    out, k = [], 1
    while k <= size:
        out.append(k)
        k *= 2
    return sorted(set(out + [size]))


def dem_weak_scene(per_gpu: int, gpus: int, base_grid: int):
    """``per_gpu`` x ``gpus`` particles filling the box: the grid the power of two that
    holds the block's side (the sample's lattice of one diameter), radius 1 / grid."""
    n = per_gpu * gpus
    side = math.ceil(round(n ** (1 / 3), 9))
    grid = max(base_grid, 1 << (side - 1).bit_length())
    return dem_scene(n, grid)


def _free_device() -> None:
    gc.collect()
    try:
        import cupy
    except ImportError:
        return
    cupy.get_default_memory_pool().free_all_blocks()


def _digest(arrays: dict) -> dict:
    return {k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()
            for k, v in sorted(arrays.items())}


def measure(comm, scene, gpus: int, backend: str, steps: int, warmup: int, link: str,
            bits: bool) -> dict | None:
    """One configuration on the first ``gpus`` processes (collective over ``comm``);
    its record on process 0, None elsewhere."""
    from mpi4py import MPI
    record = None
    if gpus == 1:
        if comm.Get_rank() == 0:
            record = _one_process(scene, backend, steps, warmup, bits)
        comm.Barrier()
        return record
    sub = comm.Split(0 if comm.Get_rank() < gpus else MPI.UNDEFINED, comm.Get_rank())
    if sub != MPI.COMM_NULL:
        transport = Transport(sub)
        try:
            record = _decomposed(scene, backend, transport, steps, warmup, link, bits)
        except LoneFailure:  # the others wait elsewhere: no next configuration
            raise
        except FAILURES as exc:
            record = {"skipped": str(exc).splitlines()[0]}
        finally:
            transport.close()
            sub.Free()
            _free_device()
    comm.Barrier()
    return record if comm.Get_rank() == 0 else None


def _one_process(scene, backend, steps, warmup, bits) -> dict:
    try:
        sim = Simulation(scene, backend)
    except FAILURES as exc:
        return {"skipped": str(exc).splitlines()[0]}
    try:
        sim.advance(warmup)
        sim.model.synchronize()
        t0 = time.perf_counter()
        sim.advance(steps)
        sim.model.synchronize()
        seconds = (time.perf_counter() - t0) / steps
        record = {"n": sim.num_particles, "ms": 1e3 * seconds, "exchange_ms": 0.0,
                  "note": sim.backend_note}
        if bits:
            to_host = sim.model.backend.to_host
            record["digest"] = _digest({k: to_host(v)
                                        for k, v in sim.model.particle_arrays().items()})
        return record
    finally:
        del sim
        _free_device()


def _decomposed(scene, backend, transport, steps, warmup, link, bits) -> dict:
    sim = DistributedSimulation(scene, backend, transport, link=link)
    try:
        sim.advance(warmup)
        seconds, exchange = sim.timed_advance(steps)
        halo = transport.allgather(sim.halo_particles)
        owned = transport.allgather(sim.owned_count)
        record = {"n": sim.num_particles, "ms": 1e3 * seconds, "exchange_ms": 1e3 * exchange,
                  "owned_max": max(owned), "halo_max": max(halo), "note": sim.backend_note}
        if bits:
            whole = sim.whole_state()
            if whole is not None:
                record["digest"] = _digest(whole)
        return record
    finally:
        del sim


def scaling(comm, kind: str, mode: str, scale: dict, counts: list[int], args) -> list[dict]:
    rows = []
    for gpus in counts:
        if kind == "dem":
            scene = dem_scene(scale["dem_n"], scale["dem_grid"]) if mode == "strong" else \
                dem_weak_scene(scale["dem_n"], gpus, scale["dem_grid"])
        else:
            res = scale["sph_res"] if mode == "strong" else \
                int(round(scale["sph_res"] * math.sqrt(gpus)))
            scene = sph_scene(res)
        refused = _windows_refuse(scene, gpus) if gpus > 1 else None  # before any share
        record = {"skipped": refused} if refused else \
            measure(comm, scene, gpus, args.backend, args.steps, args.warmup, args.transport,
                    bits=mode == "strong")
        if comm.Get_rank() == 0:
            record = dict(record, model=kind, mode=mode, gpus=gpus)
            rows.append(record)
            _say(record)
    if comm.Get_rank() != 0:
        return rows
    base = rows[0].get("ms")
    for r in rows:
        if "ms" in r and base:
            r["efficiency"] = base / r["ms"] if mode == "weak" else \
                base / (r["gpus"] * r["ms"])
            r["exchange_share"] = r["exchange_ms"] / r["ms"]
        if mode == "strong" and r["gpus"] > 1 and "digest" in r and "digest" in rows[0]:
            r["same_bits"] = r["digest"] == rows[0]["digest"]
    for r in rows:
        r.pop("digest", None)
    return rows


def _say(r: dict) -> None:
    what = f"{r['model']} {r['mode']} {r['gpus']} GPU(s)"
    if "skipped" in r:
        print(f"{what}: not run: {r['skipped']}", flush=True)
    else:
        print(f"{what}: N={r['n']:,} {r['ms']:.3f} ms/step, exchange {r['exchange_ms']:.3f} ms",
              flush=True)


# -- the largest runs --------------------------------------------------------------------

def largest(comm, scale: dict, args, models) -> list[dict]:
    """The largest DEM and SPH runs that fit: candidates from the largest down, each
    checked before it is built where the checks need no particles (the grid's windows),
    else refused by the run's own checks (windows, memory) and the next one tried."""
    out = []
    for kind, candidates in (("dem", scale["largest_dem"]), ("sph", scale["largest_sph"])):
        if kind not in models:
            continue
        tried = []
        for cand in candidates:
            try:
                scene = dem_scene(*cand) if kind == "dem" else sph_scene(cand)
            except FAILURES as exc:  # the scene's own checks (host memory)
                tried.append({"n": cand[0] if kind == "dem" else 0, "resolution": cand,
                              "why": str(exc).splitlines()[0]})
                continue
            refused = _windows_refuse(scene, comm.Get_size())
            if refused is None:
                record = _largest_run(comm, scene, kind, scale, args)
                if "skipped" not in record:
                    record["refused"] = tried
                    out.append(record)
                    break
                refused = record["skipped"]
            tried.append({"n": int(scene.num_particles), "resolution": cand, "why": refused})
            if comm.Get_rank() == 0:
                print(f"largest {kind}: {scene.num_particles:,} not run: {refused}", flush=True)
        else:
            out.append({"model": kind, "skipped": "no candidate fits", "refused": tried})
    return out


def _windows_refuse(scene, ranks: int) -> str | None:
    """Why the slabs of the scene's grid cannot be cut into windows the hash holds on
    ``ranks`` processes (None where they can), found before any share is built: the
    grid from the scene (SPH: from its corners), the halo from the model's stages (SPH:
    of the same scene, coarse), the hash's cells from the model flags the grid sets."""
    from particles.decomposition import Slabs, halo_depth
    from particles.grid import hash_cells, hash_defines
    try:
        if scene.model == "dem":
            origin, cell, sides = np.zeros(3), np.ones(3), scene.grid_size
            periodic, stages = (False,) * 3, (True,) * int(scene.iterations)
        else:
            from particles.models.sph.setup import build_particles, grid_for
            corner = build_particles(scene.sph, (0, 1))
            origin, step, sides = grid_for(scene.sph, corner.pos, corner.info["bounds"])
            cell = np.full(3, step)
            periodic = tuple(p > 0 for p in scene.sph.periods)
            stages = sph_scene(SCALES["tiny"]["sph_res"]).create_model("numpy").halo_stages()
        limit = hash_cells(hash_defines(scene.model_flags(), sides))
        Slabs(origin, cell, sides, periodic, ranks, halo_depth(stages), limit)
    except ValueError as exc:
        return str(exc).splitlines()[0]
    return None


def _largest_run(comm, scene, kind: str, scale: dict, args) -> dict:
    from particles.parallel_output import ParallelFrameWriter
    transport = Transport(comm)
    try:
        sim = DistributedSimulation(scene, args.backend, transport, link=args.transport)
    except LoneFailure:
        raise
    except FAILURES as exc:
        transport.close()
        _free_device()
        return {"model": kind, "skipped": str(exc).splitlines()[0]}
    try:
        out = Path(args.largest_out) / kind
        frames = ParallelFrameWriter(out, scene.name, transport)
        frames.write(sim.time, *sim.fields(), sim.frame_metadata())
        sim.advance(args.warmup)
        seconds, exchange = sim.timed_advance(scale["largest_steps"] if args.largest_steps
                                              is None else args.largest_steps)
        last = frames.write(sim.time, *sim.fields(), sim.frame_metadata())
        mass = sim.diagnostics()
        record = {"model": kind, "n": sim.num_particles, "gpus": transport.size,
                  "ms": 1e3 * seconds, "exchange_ms": 1e3 * exchange,
                  "steps": sim.steps, "frames": [str(p) for _, p in frames.frames],
                  "last_frame": str(last), "kinetic_energy": mass["kinetic_energy"],
                  "note": sim.backend_note}
        if transport.is_root:
            print(f"largest {kind}: N={sim.num_particles:,} on {transport.size} GPU(s) "
                  f"{record['ms']:.3f} ms/step; frames {out}", flush=True)
        return record
    finally:
        del sim
        transport.close()
        _free_device()


# -- the record --------------------------------------------------------------------------

def cards(backend: str) -> list[str]:
    """The GPUs of this host (name each), or the CPU for the numpy backend."""
    if backend != "numpy":
        try:
            import cupy
            rt = cupy.cuda.runtime
            return [rt.getDeviceProperties(k)["name"].decode()
                    for k in range(rt.getDeviceCount())]
        except Exception:  # noqa: BLE001 - no cupy, no driver: the numpy backend runs
            pass
    return [f"CPU ({platform.processor() or platform.machine()}), numpy backend"]


def predictions() -> dict | None:
    """The model's efficiencies (scripts/scaling_model.py) by (model, mode, GPUs)."""
    try:
        import scaling_model
        tables = scaling_model.predictions()
    except Exception as exc:  # noqa: BLE001 - the measurement stands without them
        print(f"(no predictions: {exc})", file=sys.stderr)
        return None
    return {f"{model} {mode} {r['gpus']}": r["efficiency"]
            for (model, mode), rows in tables.items() for r in rows}


def markdown(meta: dict, rows: list[dict], big: list[dict], predicted: dict | None) -> dict:
    """{part: its section} for the parts this run measured."""
    unit = "processes" if meta["backend"] == "numpy" else "GPUs"
    head = ["Written by `scripts/mpi_scaling.py`; the predictions are the model's on paper "
            "(docs/SCALING.md, scripts/scaling_model.py).", "",
            f"- date: {meta['date']}; machine: {meta['machine']}; cards: "
            f"{', '.join(meta['cards'])}", f"- command: `{meta['command']}`",
            f"- {meta['steps']} steps timed after {meta['warmup']}; scale {meta['scale']}; "
            f"transport {meta['transport']}", ""]
    out = {}
    lines = [START.format("scaling"), "## Measured: scaling over the GPUs of one host", "",
             *head]
    for model, mode in (("dem", "strong"), ("dem", "weak"), ("sph", "strong"),
                        ("sph", "weak")):
        part = [r for r in rows if r["model"] == model and r["mode"] == mode]
        if not part:
            continue
        lines += [f"{model.upper()} {mode} scaling:", "",
                  f"| {unit} | N | ms/step | exchange ms | exchange share | efficiency | "
                  "predicted | bits of 1 GPU |",
                  "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | :---: |"]
        for r in part:
            if "skipped" in r:
                lines.append(f"| {r['gpus']} | | not run: {r['skipped']} | | | | | |")
                continue
            guess = (predicted or {}).get(f"{model} {mode} {r['gpus']}") \
                if meta["scale"] == "full" else None
            same = {True: "same", False: "DIFFER"}.get(r.get("same_bits"), "")
            lines.append(f"| {r['gpus']} | {r['n']:,} | {r['ms']:.3f} | "
                         f"{r['exchange_ms']:.3f} | {100 * r.get('exchange_share', 0):.1f} % | "
                         f"{100 * r.get('efficiency', 0):.0f} % | "
                         f"{'' if guess is None else f'{100 * guess:.0f} %'} | {same} |")
        lines.append("")
    if rows:
        out["scaling"] = "\n".join(lines + [END.format("scaling")]) + "\n"
    if big:
        lines = [START.format("largest"), "## Measured: the largest runs", "", *head]
        for r in big:
            if "n" in r:
                lines.append(f"- {r['model'].upper()}: {r['n']:,} particles on {r['gpus']} "
                             f"{unit}, {r['ms']:.3f} ms/step (exchange {r['exchange_ms']:.3f}),"
                             f" {r['steps']} steps, frames as .pvtu")
            for t in r.get("refused", []):
                what = f"{t['n']:,} particles" if t["n"] else f"resolution {t['resolution']}"
                lines.append(f"  - {what} not run: {t['why']}")
            if "skipped" in r:
                lines.append(f"- {r['model'].upper()}: {r['skipped']}")
        out["largest"] = "\n".join(lines + ["", END.format("largest")]) + "\n"
    return out


def write_section(path: Path, part: str, section: str) -> None:
    """The page's section of ``part`` replaced (appended where there is none)."""
    text = path.read_text() if path.exists() else ""
    start, end = START.format(part), END.format(part)
    if start in text and end in text:
        text = text[:text.index(start)] + section + text[text.index(end) + len(end) + 1:]
    else:
        text = text.rstrip("\n") + ("\n\n" if text else "") + section
    path.write_text(text)


def summary(rows: list[dict], big: list[dict]) -> list[str]:
    out = []
    for model, mode in (("dem", "strong"), ("dem", "weak"), ("sph", "strong"),
                        ("sph", "weak")):
        part = [r for r in rows if r["model"] == model and r["mode"] == mode and r["gpus"] > 1]
        if part:
            out.append(f"{model.upper()} {mode}: " + ", ".join(
                f"{r['gpus']} GPUs " + (f"{100 * r['efficiency']:.0f} %"
                                        + (" (bits differ)" if r.get("same_bits") is False
                                           else "") if "efficiency" in r else "not run")
                for r in part))
    for r in big:
        if "n" in r:
            out.append(f"largest {r['model'].upper()}: {r['n']:,} particles, "
                       f"{r['ms']:.3f} ms/step on {r['gpus']} GPU(s)")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--backend", default="auto", choices=("auto", "cuda", "numpy"))
    parser.add_argument("--scale", default="full", choices=tuple(SCALES))
    parser.add_argument("--steps", type=int, help="steps timed (full 200, tiny 6)")
    parser.add_argument("--warmup", type=int, help="steps before the timing (full 5)")
    parser.add_argument("--models", default="dem,sph", help="dem, sph or both (dem,sph)")
    parser.add_argument("--modes", default="strong,weak",
                        help="strong, weak, both, or none ('') for --largest alone")
    parser.add_argument("--transport", default="auto", choices=("auto", "mpi", "nccl"))
    parser.add_argument("--largest", action="store_true",
                        help="also the largest DEM and SPH runs that fit, frames as .pvtu")
    parser.add_argument("--largest-steps", type=int, help="steps of the largest runs")
    parser.add_argument("--largest-out", default=str(ROOT / "out" / "largest"))
    parser.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    parser.add_argument("--doc", action="append",
                        help="a page to write the section into (default docs/SCALING.md "
                             "and docs/PERFORMANCE.md)")
    args = parser.parse_args(argv)
    scale = SCALES[args.scale]
    args.steps = scale["steps"] if args.steps is None else args.steps
    args.warmup = scale["warmup"] if args.warmup is None else args.warmup
    if args.steps < 1 or args.warmup < 0:
        print("--steps must be >= 1 and --warmup >= 0", file=sys.stderr)
        return 2
    models = [m for m in args.models.split(",") if m]
    modes = [m for m in args.modes.split(",") if m]
    if not set(models) <= {"dem", "sph"} or not set(modes) <= {"strong", "weak"}:
        print("--models takes dem and/or sph, --modes strong and/or weak", file=sys.stderr)
        return 2
    comm = world()
    if comm is None:
        from mpi4py import MPI
        comm = MPI.COMM_WORLD  # one process: the one-GPU figures alone
    root = comm.Get_rank() == 0
    counts = gpu_counts(comm.Get_size())
    rows = []
    for kind in models:
        for mode in modes:
            rows += scaling(comm, kind, mode, scale, counts, args)
    big = largest(comm, scale, args, models) if args.largest else []
    if not root:
        return 0
    meta = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": socket.gethostname(), "cards": cards(args.backend),
            "processes": comm.Get_size(), "backend": args.backend, "scale": args.scale,
            "steps": args.steps, "warmup": args.warmup, "transport": args.transport,
            "command": f"mpiexec -n {comm.Get_size()} python3 scripts/mpi_scaling.py "
                       + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None
                                                           else argv))}
    predicted = predictions() if args.scale == "full" else None
    figures = Path(args.figures)
    figures.mkdir(parents=True, exist_ok=True)
    written = []
    for part, data in (("scaling", {"runs": rows, "predicted_efficiency": predicted}),
                       ("largest", {"largest": big})):
        if (rows if part == "scaling" else big):
            name = re.sub(r"[^a-z0-9]+", "_", f"{part}_{args.backend}_{args.scale}")
            path = figures / f"{name}.json"
            path.write_text(json.dumps({"meta": meta, **data}, indent=1) + "\n")
            written.append(str(path))
    docs = args.doc or [str(ROOT / "docs" / "SCALING.md"), str(ROOT / "docs" / "PERFORMANCE.md")]
    for part, section in markdown(meta, rows, big, predicted).items():
        for doc in docs:
            write_section(Path(doc), part, section)
    print(f"\nwrote {', '.join(written)} and the sections in {', '.join(docs)}")
    print(f"summary ({comm.Get_size()} processes on {meta['machine']}, "
          f"{', '.join(sorted(set(meta['cards'])))}, {args.steps} steps, backend "
          f"{args.backend}):")
    for line in summary(rows, big):
        print("  " + line)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except LoneFailure as exc:  # its peers wait in a collective call: stop them all
        print(f"mpi_scaling.py: error: {exc}", file=sys.stderr, flush=True)
        abort_world(2)
