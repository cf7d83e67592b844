"""The dam break's pressure on the downstream wall at three resolutions, beside Lobovsky et
al. 2014's sensors (context, not pass/fail).

    python3 scripts/dambreak_pressure.py                           # H/dx 60, 120, 240
    python3 scripts/dambreak_pressure.py --resolution 30,60,120 --backend numpy
    python3 scripts/dambreak_pressure.py --report                  # docs/SPH.md's section

Each run is the scene dambreak-lobovsky (cases.dambreak_lobovsky: H/dx = R) to T = t
(g / H)^(1/2) = 7, its probes P1 (3 mm), P2 (15 mm), P3 (30 mm), P4 (80 mm) on the wall
x = 1.61 m sampled every [probes] every steps (models/sph/probes.py). Per sensor with data
(P1, P3, P4; docs/data/lobovsky2014_pressure.csv) and per run: the peak p / (rho g H) and its
T, the peak of the curve averaged over windows of T 0.02 wide (a weakly compressible
scheme's impact rings at the sound speed, and a sensor has a size), the arrival (the first T
with p >= 0.1 rho g H), the mean plateau over 3.5 <= T <= 5.5 (after the impact, before the
reflected wave returns near T = 5.8). Between successive
resolutions: the mean |difference| of the curves over 0 <= T <= T_end; the observed order
log2(d_1 / d_2) where both shrink. The JSON and the plot go to docs/figures/
(dambreak_pressure.json, .png), the section "Dam-break wall pressure" to docs/SPH.md. A
summary line last.

    python3 scripts/dambreak_pressure.py --alpha-sweep 0.01,0.02,0.05,0.1 --resolution 10,20

runs the scene with each Monaghan alpha in place of its own (0.1) at each resolution, each
until its front is at the wall and every probe has read the water (or T_end), and writes the
front's arrival and the probes' against the artificial viscosity's equivalent nu = alpha h
c0 / 8 (2D; Monaghan 2005) to docs/figures/dambreak_front_alpha.json and the section
"The front against the artificial viscosity" of docs/SPH.md (a measured trade, not a choice
of the scene's alpha). --kao-resolution L/dx,... adds, for each alpha, the Koshizuka & Oka
front's worst error for T <= 2.5 (particles validate dambreak, the line 10 %), the other side
of the trade.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
if str(Path(__file__).resolve().parent) not in sys.path:  # studies beside this file
    sys.path.insert(1, str(Path(__file__).resolve().parent))

import studies  # noqa: E402

from particles import validation  # noqa: E402
from particles.models.sph import FLUID, SPHSystem  # noqa: E402
from particles.scene import cases  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data" / "lobovsky2014_pressure.csv"
FIGURES = ROOT / "docs" / "figures"
PAGE = ROOT / "docs" / "SPH.md"
BEGIN = "<!-- dam-break wall pressure: scripts/dambreak_pressure.py --report -->"
END = "<!-- end of dam-break wall pressure -->"
PLATEAU = (3.5, 5.5)
ARRIVAL = 0.1   # p / (rho g H) that marks the water's arrival at a sensor
GRID_DT = 0.01  # the T spacing on which curves of two resolutions are compared
WINDOW = 0.02   # the T width of the averaging windows of the filtered peak
ALPHA_BEGIN = "<!-- dam-break front against alpha: scripts/dambreak_pressure.py --alpha-sweep -->"
ALPHA_END = "<!-- end of dam-break front against alpha -->"


def experiment() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """sensor -> (T, p / (rho g H)) of the digitised experiment, in time order."""
    rows: dict[str, list] = {}
    with DATA.open() as fh:
        for row in csv.DictReader(line for line in fh if not line.startswith("#")):
            rows.setdefault(row["sensor"], []).append((float(row["T"]), float(row["p"])))
    out = {}
    for name, pts in rows.items():
        pts.sort()
        out[name] = (np.array([t for t, _ in pts]), np.array([p for _, p in pts]))
    return out


def windowed_peak(T: np.ndarray, p: np.ndarray, width: float = WINDOW) -> float:
    """The largest mean of p over consecutive windows of T ``width`` wide."""
    bins = np.floor((T - T[0]) / width).astype(np.int64)
    sums, counts = np.bincount(bins, p), np.bincount(bins)
    return float((sums[counts > 0] / counts[counts > 0]).max())


def features(T: np.ndarray, p: np.ndarray) -> dict:
    """The peak (value, T), the windowed peak, the arrival T and the plateau's mean of one
    curve."""
    k = int(np.argmax(p))
    wet = np.nonzero(p >= ARRIVAL)[0]
    lo, hi = PLATEAU
    plateau = p[(T >= lo) & (T <= hi)]
    return {"peak": float(p[k]), "peak_T": float(T[k]), "peak_windowed": windowed_peak(T, p),
            "arrival_T": float(T[wet[0]]) if len(wet) else None,
            "plateau": float(plateau.mean()) if len(plateau) else None}


def run(resolution: int, backend: str, end_T: float, progress=print,
        visc_alpha: float | None = None, until_arrivals: bool = False) -> dict:
    """One resolution's probes: T and p / (rho g H) per probe. ``visc_alpha``: Monaghan's
    alpha in place of the scene's; ``until_arrivals``: stop once the front is at the wall
    and every probe has read the water (p >= ARRIVAL rho g H), else at ``end_T``."""
    scene = cases.dambreak_lobovsky(resolution)
    if visc_alpha is not None:
        scene = scene.replace(visc_alpha=visc_alpha)
    H, g = scene.fluid_height, scene.gravity
    tscale = math.sqrt(g / H)
    scene = scene.replace(t_end=end_T / tscale)
    t0 = time.perf_counter()
    system = SPHSystem(scene, backend=backend)
    scale = scene.rest_density * g * H
    T, values = [], {name: [] for name, _ in scene.probes}
    wall_x = max(point[0] for _, point in scene.probes)
    fluid = system.particles.ptype == FLUID  # in particle order, as positions() gives them
    front_T = None  # when the surge front first stands within dx / 2 of the wall

    def sample():
        nonlocal front_T
        T.append(system.time * tscale)
        for name, v in system.probe_values().items():
            values[name].append(v / scale)
        if front_T is None:  # the positions alone copied, until the front is there
            x = validation.surge_front(system.positions()[fluid], scene.dx)
            if x >= wall_x - 0.5 * scene.dx:
                front_T = T[-1]

    def all_arrived() -> bool:
        return front_T is not None and all(max(v) >= ARRIVAL for v in values.values())

    sample()
    while system.time < scene.t_end - 1e-12 and not (until_arrivals and all_arrived()):
        system.advance(min(scene.probe_every, system.safe_steps(scene.t_end - system.time)))
        sample()
    seconds = time.perf_counter() - t0
    progress(f"H/dx {resolution}: {system.n} particles, {system.steps} steps, {seconds:.1f} s",
             flush=True)
    return {"resolution": resolution, "num_particles": system.n,
            "num_fluid": int(system.particles.info["num_fluid"]), "dx_m": scene.dx,
            "steps": system.steps, "wall_seconds": seconds, "backend": system.backend_note,
            "probes": {name: list(point) for name, point in scene.probes},
            "visc_alpha": scene.visc_alpha, "h_m": scene.h, "c0": scene.c0,
            "fluid_height_m": H, "gravity": g, "front_at_wall_T": front_T, "T": T, "p": values}


def analyse(runs: list[dict], data: dict) -> dict:
    """Per probe: each run's features beside the experiment's, and the convergence."""
    runs = sorted(runs, key=lambda r: r["resolution"])
    end = min(r["T"][-1] for r in runs)
    grid = np.arange(0.0, end + 1e-9, GRID_DT)
    out = {}
    for name in runs[0]["p"]:
        curves = [np.interp(grid, r["T"], r["p"][name]) for r in runs]
        diffs = [float(np.mean(np.abs(b - a))) for a, b in zip(curves, curves[1:])]
        order = None
        if len(diffs) >= 2 and diffs[-1] > 0 and diffs[-2] > diffs[-1]:
            order = math.log(diffs[-2] / diffs[-1]) / math.log(2.0)
        entry = {"runs": [{"resolution": r["resolution"],
                           **features(np.asarray(r["T"]), np.asarray(r["p"][name]))}
                          for r in runs],
                 "mean_successive_differences": diffs,
                 "differences_shrink": all(b < a for a, b in zip(diffs, diffs[1:])),
                 "observed_order": order}
        if name in data:
            t_exp, p_exp = data[name]
            keep = t_exp <= end
            entry["experiment"] = features(t_exp[keep], p_exp[keep])
        out[name] = entry
    return out


def plot(record: dict, data: dict, path: Path) -> None:
    plt = validation._pyplot()
    names = [n for n in record["runs"][0]["p"] if n in data] or list(record["runs"][0]["p"])
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.6 * len(names)), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        for r in record["runs"]:
            ax.plot(r["T"], r["p"][name], lw=0.8, label=f"H/dx = {r['resolution']}")
        if name in data:
            ax.plot(*data[name], "k.", ms=3, label="Lobovsky et al. 2014")
        height = 1e3 * record["runs"][0]["probes"][name][1]
        ax.set(ylabel="p / (rho g H)", title=f"{name}: y = {height:g} mm on the wall x = 1.61 m")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("T = t (g / H)^(1/2)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _f(v, fmt=".3f") -> str:
    return "n/a" if v is None else format(v, fmt)


def section(record: dict) -> str:
    a = record["analysis"]
    lines = [BEGIN, "### Dam-break wall pressure (measured)", "",
             f"`{record['command']}`: {record['machine']}, {record['date']}. Context, not "
             f"pass/fail: p / (rho g H) on the wall x = 1.61 m against T = t (g / H)^(1/2); "
             f"peak (its T), the peak of means over windows of T {WINDOW:g}, arrival (first "
             f"p >= {ARRIVAL:g}), mean plateau over {PLATEAU[0]:g} <= T <= {PLATEAU[1]:g}.",
             "", "| probe | H/dx | particles | peak | peak T | windowed peak | arrival T | "
                 "plateau |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    counts = {r["resolution"]: r["num_particles"] for r in record["runs"]}
    for name, entry in a.items():
        if "experiment" in entry:
            e = entry["experiment"]
            lines.append(f"| {name} | experiment | | {_f(e['peak'])} | {_f(e['peak_T'])} | "
                         f"{_f(e['peak_windowed'])} | {_f(e['arrival_T'])} | "
                         f"{_f(e['plateau'])} |")
        for r in entry["runs"]:
            lines.append(f"| {name} | {r['resolution']} | {counts[r['resolution']]} | "
                         f"{_f(r['peak'])} | {_f(r['peak_T'])} | {_f(r['peak_windowed'])} | "
                         f"{_f(r['arrival_T'])} | {_f(r['plateau'])} |")
    lines += ["", "Mean |difference| between successive resolutions' curves:", ""]
    for name, entry in a.items():
        diffs = ", ".join(f"{d:.4f}" for d in entry["mean_successive_differences"])
        trend = "shrinking" if entry["differences_shrink"] else "not shrinking"
        lines.append(f"- {name}: {diffs} ({trend}; observed order "
                     f"{_f(entry['observed_order'], '.2f')})")
    fronts = [(r["resolution"], r.get("front_at_wall_T")) for r in record["runs"]]
    if any(t is not None for _, t in fronts):  # records before the front was kept lack it
        reached = ", ".join(f"{_f(t)} at {res}" for res, t in fronts)
        first = a.get("P1", {}).get("experiment", {}).get("arrival_T")
        lines += ["", f"The surge front (the fluid joined to the column along the floor, "
                      f"validation.surge_front) stands within dx / 2 of the wall at T = "
                      f"{reached} (H/dx); the experiment's P1 reads its arrival at T = "
                      f"{_f(first)}. Where a run's arrival at a probe comes later than its "
                      f"front, the water is there and its pressure is not yet "
                      f"{ARRIVAL:g} rho g H: the tongue is a thin film."]
    finest = max(record["runs"], key=lambda r: r["resolution"])
    lowest = min(point[1] for point in finest["probes"].values())
    if finest["dx_m"] / 2 > lowest:  # the fluid's lowest particles stand dx / 2 above the floor
        lines += ["", f"At H/dx {finest['resolution']} the fluid's lowest particles stand "
                      f"{1e3 * finest['dx_m'] / 2:.3g} mm above the floor, above the lowest "
                      f"probe ({1e3 * lowest:g} mm): its arrival and peak say more of the "
                      f"resolution than of the flow there."]
    if "numpy" in record["machine"]:
        lines += ["", "A preview on the CPU reference at coarse resolutions; on a GPU "
                      "`python3 scripts/dambreak_pressure.py` (H/dx 60, 120, 240) replaces it."]
    lines += ["", "![the wall pressure at each resolution beside the experiment]"
                  "(figures/dambreak_pressure.png)", END]
    return "\n".join(lines)


def write_section(record: dict, page: Path) -> None:
    studies.write_section(page, BEGIN, END, section(record))


def artificial_nu(run_record: dict) -> float:
    """Monaghan's artificial viscosity as a kinematic viscosity, alpha h c0 / 8 in 2D."""
    return run_record["visc_alpha"] * run_record["h_m"] * run_record["c0"] / 8.0


def alpha_entry(r: dict) -> dict:
    """One sweep run, its curves dropped: the front's and the probes' arrivals."""
    nu = artificial_nu(r)
    H, g = r["fluid_height_m"], r["gravity"]
    return {"resolution": r["resolution"], "visc_alpha": r["visc_alpha"],
            "num_particles": r["num_particles"], "nu_artificial": nu,
            "reynolds": math.sqrt(g * H) * H / nu if nu > 0 else None,
            "front_at_wall_T": r["front_at_wall_T"], "last_T": r["T"][-1],
            "arrivals": {name: features(np.asarray(r["T"]), np.asarray(v))["arrival_T"]
                         for name, v in r["p"].items()},
            "steps": r["steps"], "wall_seconds": r["wall_seconds"], "backend": r["backend"]}


def alpha_section(record: dict) -> str:
    names = list(record["runs"][0]["arrivals"])
    head = " | ".join(names)
    lines = [ALPHA_BEGIN, "### The front against the artificial viscosity (measured)", "",
             f"`{record['command']}`: {record['machine']}, {record['date']}. The scene "
             f"dambreak-lobovsky with Monaghan's alpha in place of its own; each run until its "
             f"front stands within dx / 2 of the wall and every probe reads p >= {ARRIVAL:g} "
             f"rho g H, or T = {record['end_T']:g}. nu = alpha h c0 / 8, Re = sqrt(g H) H / nu "
             f"(the laminar term's water, 1e-6 m^2/s, is the same in every run).", "",
             f"| alpha | H/dx | particles | nu (m^2/s) | Re | front at the wall, T | {head} |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | " + " | ".join("---:" for _ in names)
             + " |"]
    exp = record.get("experiment", {})
    for r in sorted(record["runs"], key=lambda r: (r["resolution"], -r["visc_alpha"])):
        arr = " | ".join(_f(r["arrivals"][n]) if r["arrivals"][n] is not None
                         else f"> {r['last_T']:.2f}" for n in names)
        front = _f(r["front_at_wall_T"]) if r["front_at_wall_T"] is not None \
            else f"> {r['last_T']:.2f}"
        lines.append(f"| {r['visc_alpha']:g} | {r['resolution']} | {r['num_particles']} | "
                     f"{r['nu_artificial']:.2e} | {_f(r['reynolds'], '.0f')} | {front} | {arr} |")
    lines.append("| experiment | | | | | | " + " | ".join(_f(exp.get(n)) if n in exp else ""
                                                        for n in names) + " |")
    lines += ["", "A `> T` is a run that reached T without the front at the wall or the probe "
                  "wet."]
    if record.get("koshizuka_oka"):
        lines += ["", "The other side: Koshizuka & Oka's front (`particles validate dambreak`, "
                      "L/dx, the same alphas), its worst point for T <= 2.5 (+: ahead of the "
                      "experiment) and the line of 10 %:", "",
                  "| alpha | L/dx | particles | worst error | at T | within 10 % |",
                  "| ---: | ---: | ---: | ---: | ---: | --- |"]
        for k in sorted(record["koshizuka_oka"],
                        key=lambda k: (k["resolution"], -k["visc_alpha"])):
            lines.append(f"| {k['visc_alpha']:g} | {k['resolution']} | {k['num_particles']} | "
                         f"{100 * k['worst_rel_error']:+.1f} % | {k['worst_T']:.3f} | "
                         f"{'yes' if k['passed'] else 'no'} |")
    lines.append(ALPHA_END)
    return "\n".join(lines)


def kao_entry(resolution: int, alpha: float, backend: str) -> dict:
    """The Koshizuka & Oka front with ``alpha``: its worst point (signed, + ahead) for
    T <= 2.5 and whether it is within the line."""
    r = validation.validate_dambreak(resolution, backend=backend, changes={"visc_alpha": alpha})
    worst = max(r["points"], key=lambda q: abs(q["rel_error"]))
    return {"resolution": resolution, "visc_alpha": alpha, "num_particles": r["num_particles"],
            "worst_rel_error": worst["rel_error"], "worst_T": worst["T"],
            "passed": bool(r["passed"]), "steps": r["steps"], "backend": r["backend"]}


def alpha_sweep(resolutions: list[int], alphas: list[float], backend: str, end_T: float,
                command: str, kao_resolutions: tuple = (), progress=print) -> dict:
    """Each alpha at each resolution, until the arrivals (and the Koshizuka & Oka front at
    each of ``kao_resolutions``): the record of alpha_section."""
    data = experiment()
    runs = []
    kao = []
    for res in kao_resolutions:
        for alpha in alphas:
            kao.append(kao_entry(res, alpha, backend))
            progress(f"Koshizuka & Oka L/dx {res}, alpha {alpha:g}: worst "
                     f"{100 * kao[-1]['worst_rel_error']:+.1f} %", flush=True)
    for res in resolutions:
        for alpha in alphas:
            r = run(res, backend, end_T, progress=progress, visc_alpha=alpha,
                    until_arrivals=True)
            runs.append(alpha_entry(r))
            progress(f"  alpha {alpha:g}: front at the wall T {_f(r['front_at_wall_T'])}",
                     flush=True)
    return {"command": command, "machine": "; ".join(dict.fromkeys(r["backend"] for r in runs)),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "end_T": end_T, "runs": runs, "koshizuka_oka": kao,
            "experiment": {name: features(*curve)["arrival_T"] for name, curve in data.items()}}


def write_alpha_section(record: dict, page: Path) -> None:
    studies.write_section(page, ALPHA_BEGIN, ALPHA_END, alpha_section(record), before=BEGIN)


def _numbers(ap: argparse.ArgumentParser, option: str, text: str, kind=float,
             high: float = math.inf) -> list:
    """``text``'s comma-separated numbers, each in (0, ``high``], else the parser's error."""
    try:
        values = [kind(v) for v in text.split(",")]
    except ValueError:
        ap.error(f"{option} must be numbers separated by commas, got {text!r}")
    if not all(math.isfinite(v) and 0 < v <= high for v in values):
        allowed = "positive numbers" if high == math.inf else f"numbers in (0, {high:g}]"
        ap.error(f"{option} must be {allowed}, got {text!r}")
    return values


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--resolution", default="60,120,240",
                    help="H/dx, three, comma-separated, each twice the one before")
    ap.add_argument("--backend", choices=("cuda", "numpy", "auto"), default="cuda")
    ap.add_argument("--end", type=float, default=7.0, help="the last T = t (g/H)^(1/2)")
    ap.add_argument("--out", type=Path, default=FIGURES,
                    help="folder of dambreak_pressure.json and .png")
    ap.add_argument("--page", type=Path, default=PAGE, help="the page of the section")
    ap.add_argument("--report", action="store_true",
                    help="no runs: write the page's sections from the JSON")
    ap.add_argument("--alpha-sweep", metavar="A,A,...",
                    help="Monaghan alphas in place of the scene's: the front's arrival at each "
                         "alpha and each --resolution (any count of them)")
    ap.add_argument("--kao-resolution", metavar="R,R,...",
                    help="with --alpha-sweep: Koshizuka & Oka's front at each alpha and each "
                         "of these L/dx")
    args = ap.parse_args(argv)
    json_path, png_path = args.out / "dambreak_pressure.json", args.out / "dambreak_pressure.png"
    alpha_path = args.out / "dambreak_front_alpha.json"
    if args.report:
        if json_path.exists():
            write_section(json.loads(json_path.read_text()), args.page)
        if alpha_path.exists():
            write_alpha_section(json.loads(alpha_path.read_text()), args.page)
        print(f"wrote the dam-break wall pressure sections of {args.page}")
        return 0
    if not (math.isfinite(args.end) and 0 < args.end <= 20):
        ap.error(f"--end must be a T in (0, 20], got {args.end!r}")
    command = "python3 scripts/dambreak_pressure.py " + " ".join(
        argv if argv is not None else sys.argv[1:])
    if args.kao_resolution is not None and args.alpha_sweep is None:
        ap.error("--kao-resolution goes with --alpha-sweep (the alphas to run it with)")
    if args.alpha_sweep is not None:
        alphas = _numbers(ap, "--alpha-sweep", args.alpha_sweep, high=10.0)  # the scene's range
        res = _numbers(ap, "--resolution", args.resolution, int)
        kao = _numbers(ap, "--kao-resolution", args.kao_resolution, int) \
            if args.kao_resolution else ()
        record = alpha_sweep(res, alphas, args.backend, args.end, command, kao)
        args.out.mkdir(parents=True, exist_ok=True)
        alpha_path.write_text(json.dumps(record, indent=1, default=float))
        write_alpha_section(record, args.page)
        fronts = ", ".join(f"alpha {r['visc_alpha']:g} H/dx {r['resolution']}: "
                           f"{_f(r['front_at_wall_T'])}" for r in record["runs"])
        print(f"dam-break front at the wall against alpha: {fronts}; wrote {alpha_path.name}, "
              f"{args.page.name}")
        return 0
    res = studies.doubling_resolutions(ap, args.resolution, 3)
    data = experiment()
    runs = [run(r, args.backend, args.end) for r in res]
    record = {"command": command,
              "machine": runs[0]["backend"],
              "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
              "runs": runs}
    record["analysis"] = analyse(runs, data)
    args.out.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(record, indent=1, default=float))
    plot(record, data, png_path)
    write_section(record, args.page)
    summary = "; ".join(
        f"{name} peak {_f(e['runs'][-1]['peak'], '.2f')} at T {_f(e['runs'][-1]['peak_T'], '.2f')}"
        + (f" (experiment {_f(e['experiment']['peak'], '.2f')} at "
           f"{_f(e['experiment']['peak_T'], '.2f')})" if "experiment" in e else "")
        for name, e in record["analysis"].items())
    print(f"dam-break wall pressure at H/dx {res[-1]}: {summary}; wrote {json_path.name}, "
          f"{png_path.name}, {args.page.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
