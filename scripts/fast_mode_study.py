"""The grid's fast mode against its exact mode, measured: speed and the difference it makes.

    python3 scripts/fast_mode_study.py --backend cuda --out docs

DEM, the default scene at each -n of --dem-n: the kinetic energy, the largest overlap of
two particles and the share of the particles in cells of each occupancy after --dem-steps
steps, fast against exact (the issue's line: within 1 %), and the median ms of a step of
each mode (CUDA events around each step, after a warm-up; the step as `particles bench`
runs it, one CUDA graph). SPH: the hydrostatic and dam-break validations at each
--sph-resolution in each mode (exact, fast, fast-h: fast with stencil 2, cells of half
the support, and fast-list: fast with a neighbour list of the default skin), and the cases
with exact solutions (--exact-cases at --exact-resolution), their errors side by side
(within 1 % of exact's), and the median ms of a dam-break step at each
--sph-time-resolution (with the list: how often it was built, its entries per particle).

Writes OUT/FAST_MODE.md and OUT/figures/fast_mode_<backend>.json (rewritten after each
measurement, so that a run cut short leaves what it measured).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from particles import perf, validation  # noqa: E402
from particles.models import sph  # noqa: E402
from particles.scene import cases, load_scene  # noqa: E402

MODES = ("exact", "fast")
# SPH also in fast mode with cells of half the support and the 125 around (stencil 2), and
# with a neighbour list of the default skin kept over steps
SPH_MODES = ("exact", "fast", "fast-h", "fast-list")
SPH_OPTIONS = {"exact": {}, "fast": {"fast": True}, "fast-h": {"fast": True, "stencil": 2},
               "fast-list": {"fast": True, "skin": sph.DEFAULT_SKIN}}
TOLERANCE = 0.01  # the issue's: fast within 1 % of exact


def largest_overlap(pos: np.ndarray, radius: float) -> float | None:
    """The deepest overlap of two particles (2 r - distance), by a k-d tree where SciPy is
    installed, else by all pairs for at most 20000 particles; None where neither fits."""
    p = np.asarray(pos[:, :3], dtype=np.float64)
    try:
        from scipy.spatial import cKDTree
    except ImportError:
        if len(p) > 20000:
            return None
        d = p[:, None, :] - p[None, :, :]
        dist = np.sqrt((d * d).sum(axis=-1))
        np.fill_diagonal(dist, np.inf)
        return float(max(0.0, (2.0 * radius - dist).max()))
    pairs = cKDTree(p).query_pairs(2.0 * radius, output_type="ndarray")
    if not len(pairs):
        return 0.0
    dist = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
    return float((2.0 * radius - dist).max())


def dem_point(n: int, mode: str, steps: int, backend: str, timed: int) -> dict:
    scene = load_scene("default").with_overrides(num_particles=n).with_grid_mode(mode)
    model = scene.create_model(backend)
    model.advance(steps)
    vel = model.get_array("velocity")[:, :3].astype(np.float64)
    counts = model.grid.cell_counts()
    occupancy = np.bincount(counts, weights=counts, minlength=9) / n
    out = {"n": n, "mode": mode, "steps": steps, "backend": model.backend_note,
           "sort": model.sort, "kinetic_energy": 0.5 * float((vel * vel).sum()),
           "largest_overlap": largest_overlap(model.get_array("position"),
                                              model.particle_radius),
           "occupancy": occupancy.tolist(), "busiest_cell": int(counts.max())}
    clock = perf.Clock(model.backend_name)
    times = perf.time_steps(model.step, clock, warmup=10, max_steps=timed, seconds=20.0)
    out["ms_per_step"] = statistics.median(times)
    return out


def sph_point(case: str, resolution: int, mode: str, backend: str) -> dict:
    t0 = time.perf_counter()
    if case in validation.EXACT_CASES:  # the error its order is taken on
        r = validation.validate_exact(case, resolution, backend=backend, **SPH_OPTIONS[mode])
        key = validation.ORDER_OF[case]
        error = r["errors"][key]
    else:
        run = {"hydrostatic": validation.validate_hydrostatic,
               "dambreak": validation.validate_dambreak}[case]
        r = run(resolution, backend=backend, **SPH_OPTIONS[mode])
        key = "worst_layer_error_Pa" if case == "hydrostatic" else "worst_rel_error"
        error = r[key]
    return {"case": case, "resolution": resolution, "mode": mode, "error_key": key,
            "error": error, "passed": r["passed"], "steps": r["steps"],
            "num_particles": r["num_particles"], "wall_s": time.perf_counter() - t0,
            "backend": r["backend"]}


def sph_timing(resolution: int, mode: str, backend: str, timed: int) -> dict:
    system = sph.SPHSystem(cases.dambreak(resolution), backend=backend, **SPH_OPTIONS[mode])
    clock = perf.Clock(system.backend_name)
    times = perf.time_steps(system.advance, clock, warmup=5, max_steps=timed, seconds=20.0,
                            batch=20)
    out = {"resolution": resolution, "mode": mode, "n": system.n,
           "ms_per_step": statistics.median(times), "backend": system.backend_note}
    if system.skin is not None:  # how often the list was built, and its size
        out.update(steps=system.steps, list_builds=system.list_builds,
                   list_entries=system.list_candidates)
    return out


def relative(a: float | None, b: float | None) -> float | None:
    if a is None or b is None:
        return None
    return abs(b - a) / abs(a) if a else (0.0 if b == a else float("inf"))


def _fmt(v, spec=".4g") -> str:
    return "n/a" if v is None else format(v, spec)


def doc_text(meta: dict, dem: list, sph_rows: list, timing: list) -> str:
    gpu = meta["backend"] == "cuda"
    lines = ["# The fast grid mode, measured", "",
             f"Measured by `scripts/fast_mode_study.py` on **{meta['device']}**, {meta['date']}: "
             f"`{meta['command']}`.", ""]
    if not gpu:
        lines += ["**Not measured on a GPU yet**: the numbers below are the NumPy backend's on "
                  "the CPU, at small sizes (the GPU's atomics order each cell otherwise; on the "
                  "CPU the counting sort orders a cell by old index, and its NumPy twin's pass "
                  "over every cell of the grid costs more than the few particles it sorts: "
                  "CPU times say nothing of the GPU's). `python3 scripts/fast_mode_study.py "
                  "--backend cuda --out docs` on a GPU machine replaces them.", ""]
    lines += [
        "The fast mode (`fast=True`, `--fast`, `[grid] mode = \"fast\"`) sorts by counting "
        "particles into cells (an atomic per particle, a scan of the counts, a scatter that "
        "moves pos, vel and the id: kernels/cellsort.cuh) and keeps DEM's state in that cell "
        "order between steps (no gather by sorted index; collideD writes in slot order); the "
        "ids map it back to the particles' order for every output. SPH's symplectic scheme "
        "does the same (the state taken in the cell order of each step's first search); "
        "Verlet takes the counting sort alone. fast-h (SPH, `stencil = 2`): the fast mode "
        "with cells of half the kernel support and the 125 cells around (25 in 2D) in place "
        "of cells of the support and 27: the same pairs among fewer candidates, another "
        "order of each sum. fast-list (SPH, `[grid] neighbour_list = true`, `skin`, `--skin`): "
        "the fast mode with a neighbour list kept over steps (below). The bits differ from "
        "the exact "
        "mode's only where the order of a sum changes: two forces add to the same bits in "
        "either order, so a DEM cell (one diameter) must hold three particles for the bits "
        "to part.", "",
        f"## DEM, the default scene, after its steps (fast within {TOLERANCE:.0%} of exact?)",
        "",
        "| N | steps | mode | ms / step | kinetic energy | largest overlap | busiest cell | "
        "occupancy share differs by | within 1 % |",
        "| ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    by = {(p["n"], p["mode"]): p for p in dem}
    for (n, mode), p in sorted(by.items()):
        exact = by.get((n, "exact"))
        verdict, occ = "", ""
        if mode == "fast" and exact is not None:
            ke, ov = relative(exact["kinetic_energy"], p["kinetic_energy"]), \
                relative(exact["largest_overlap"], p["largest_overlap"])
            a, b = np.asarray(exact["occupancy"]), np.asarray(p["occupancy"])
            size = max(len(a), len(b))
            diff = float(np.abs(np.pad(a, (0, size - len(a))) - np.pad(b, (0, size - len(b))))
                         .max())
            occ = f"{diff:.4f}"
            ok = ke is not None and ke <= TOLERANCE and diff <= TOLERANCE and \
                (ov is None or ov <= TOLERANCE)
            verdict = (f"{'yes' if ok else 'NO'} (energy {_fmt(ke, '.2e')}, overlap "
                       f"{_fmt(ov, '.2e')})")
        lines.append(f"| {n} | {p['steps']} | {mode} | {_fmt(p['ms_per_step'], '.4f')} | "
                     f"{p['kinetic_energy']:.6g} | {_fmt(p['largest_overlap'])} | "
                     f"{p['busiest_cell']} | {occ} | {verdict} |")
    lines += ["", "## SPH validations (fast's error within 1 % of exact's?)", "",
              "| case | resolution | N | mode | error | passed | steps | within 1 % |",
              "| --- | ---: | ---: | --- | ---: | --- | ---: | --- |"]
    sby = {(r["case"], r["resolution"], r["mode"]): r for r in sph_rows}
    for key, r in sorted(sby.items()):
        exact = sby.get((key[0], key[1], "exact"))
        verdict = ""
        if r["mode"] != "exact" and exact is not None:
            rel = relative(exact["error"], r["error"])
            verdict = f"{'yes' if rel <= TOLERANCE else 'NO'} ({rel:.2e})"
        lines.append(f"| {r['case']} ({r['error_key']}) | {r['resolution']} | "
                     f"{r['num_particles']} | {r['mode']} | {r['error']:.6g} | {r['passed']} | "
                     f"{r['steps']} | {verdict} |")
    if timing:
        lines += ["", "## SPH dam break, symplectic: ms per step", "",
                  "| resolution | N | mode | ms / step | list builds / steps | list entries per "
                  "particle |", "| ---: | ---: | --- | ---: | ---: | ---: |"]
        for t in sorted(timing, key=lambda t: (t["resolution"], t["mode"])):
            builds, entries = "", ""
            if "list_builds" in t:
                builds = f"{t['list_builds']} / {t['steps']}"
                entries = f"{t['list_entries'] / t['n']:.1f}"
            lines.append(f"| {t['resolution']} | {t['n']} | {t['mode']} | "
                         f"{t['ms_per_step']:.4f} | {builds} | {entries} |")
    lines += ["", "## The neighbour list with a skin (fast-list)", "", LIST_TEXT]
    return "\n".join(lines) + "\n"


LIST_TEXT = (
    "SPH's pair kernels (Densidad_updateD, wallPressureD, collideSPHD, sphShiftGradD, "
    "sphVelGradD) walk, with `PARTICLES_SPH_NEIGHBOUR_LIST`, each particle's list of "
    "candidate slots instead of the 27 cells (9 in 2D): the slots of its cells closer than "
    "(1 + skin) 2h, in the cell walk's order, so a sum adds the cell walk's terms in the "
    "same order, less the candidates beyond the support, which add nothing (on the NumPy "
    "backend the sums are the cell walk's to the bit, tests/test_sph_neighbour_list.py). The "
    "grid's cells are (1 + skin) 2h wide. The list is built in three passes, count, scan and "
    "fill (kernels/neighbour_list.cuh: sphListCountD, the counting sort's scan, "
    "sphListOffsetsD, sphListFillD): no stride to guess, no entry unused, and a build that "
    "finds more candidates than the list holds regrows it (by a quarter more; the host reads "
    "the total anyway), never truncates it (a list beyond the 2^32 entries its uint32 "
    "offsets index is refused). It is kept while no fluid particle may have moved "
    "more than half the skin since it was built (HOOMD-blue's rule): each step first reduces "
    "max |x - x_built| + dt_max / 2 |v| (sphListDisplacementD; the second term covers the "
    "symplectic half step) and reads it back; past skin / 2 it sorts into cells again (the "
    "state permuted into the new cell order) and builds a new list, else the step runs no "
    "sort and keeps the state's order. That read makes the step run kernel by kernel, not as "
    "one CUDA graph. The default skin, 0.1 of 2h, lists 1.33 times the support's pairs in 3D "
    "(1.21 in 2D) and lets a particle move 0.1 h before a rebuild. Memory per particle: the "
    "list's entries (4 B each, (1 + skin)^3 times the support's neighbours in 3D, with a "
    "quarter more room), two uint32 (counts and offsets) and the positions at the build (a "
    "real4). Symplectic, one process, stencil 1 only. **Not measured on a GPU yet**: the "
    "times above are the NumPy backend's wherever the header says CPU; "
    "`python3 scripts/fast_mode_study.py --backend cuda --out docs` and "
    "`python3 scripts/bench.py` (variant symplectic-fast-list) measure it on a GPU.")


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", choices=("cuda", "numpy"), default="cuda")
    ap.add_argument("--out", default="docs", help="folder of FAST_MODE.md (docs)")
    ap.add_argument("--dem-n", type=_ints, default=[16384, 262144, 2097152],
                    help="DEM particle counts, comma separated (16384,262144,2097152)")
    ap.add_argument("--dem-steps", type=int, default=1000, help="DEM steps before the "
                    "statistics (1000)")
    ap.add_argument("--timed-steps", type=int, default=200, help="steps timed per point (200)")
    ap.add_argument("--sph-resolution", type=_ints, default=[20, 40],
                    help="resolutions of the SPH validations (20,40)")
    ap.add_argument("--exact-cases", type=lambda t: [c for c in t.split(",") if c.strip()],
                    default=list(validation.EXACT_CASES),
                    help="the cases with exact solutions validated in each mode, comma "
                         "separated (" + ",".join(validation.EXACT_CASES) + "; '' for none)")
    ap.add_argument("--exact-resolution", type=int, default=16,
                    help="their resolution (16)")
    ap.add_argument("--sph-time-resolution", type=_ints, default=[707, 2000],
                    help="dam-break resolutions timed (707,2000: about 1M and 8M particles)")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.backend == "cuda":
        from particles.backends.cuda import device_name
        device = device_name()
    else:
        device = f"CPU ({platform.processor() or platform.machine()}), NumPy backend"
    meta = {"device": device, "backend": args.backend,
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "command": "python3 scripts/fast_mode_study.py " + shlex.join(
                argv if argv is not None else sys.argv[1:])}
    out = Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    dem, sph_rows, timing = [], [], []

    def save():
        (out / "figures" / f"fast_mode_{args.backend}.json").write_text(json.dumps(
            {"meta": meta, "dem": dem, "sph": sph_rows, "sph_timing": timing}, indent=1))
        (out / "FAST_MODE.md").write_text(doc_text(meta, dem, sph_rows, timing))

    for n in args.dem_n:
        for mode in MODES:
            dem.append(dem_point(n, mode, args.dem_steps, args.backend, args.timed_steps))
            print(f"DEM {n} {mode}: {dem[-1]['ms_per_step']:.4f} ms/step, "
                  f"KE {dem[-1]['kinetic_energy']:.6g}", flush=True)
            save()
    for case in ("hydrostatic", "dambreak"):
        for resolution in args.sph_resolution:
            for mode in SPH_MODES:
                sph_rows.append(sph_point(case, resolution, mode, args.backend))
                print(f"SPH {case} {resolution} {mode}: error {sph_rows[-1]['error']:.6g}",
                      flush=True)
                save()
    for case in args.exact_cases:
        for mode in SPH_MODES:
            sph_rows.append(sph_point(case, args.exact_resolution, mode, args.backend))
            print(f"SPH {case} {args.exact_resolution} {mode}: error "
                  f"{sph_rows[-1]['error']:.6g}", flush=True)
            save()
    for resolution in args.sph_time_resolution:
        for mode in SPH_MODES:
            timing.append(sph_timing(resolution, mode, args.backend, args.timed_steps))
            print(f"SPH dam break {resolution} {mode}: {timing[-1]['ms_per_step']:.4f} ms/step",
                  flush=True)
            save()
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
