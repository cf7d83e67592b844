"""Speed against accuracy of the SPH solver, measured.

    python3 scripts/accuracy_study.py --backend cuda --seconds 300 --out docs

Two cases, each error against the reference solution:
  hydrostatic  the tank of particles.cases.hydrostatic settles (velocity relaxation for
               2 sqrt(H/g), then runs free to 2.5 sqrt(H/g)); error = RMS over the fluid
               layers of (p_layer - rho_0 g z) / (rho_0 g H)
  dambreak     the column of particles.cases.dambreak to T = 2.6; error = RMS over the
               Koshizuka & Oka points with 0 < T <= 2.5 of (Z_sph - Z_ko) / Z_ko
against the cost of each point: the wall time of its run (synchronised with the device
after each stretch of steps; the first step, which compiles the module, excluded) per
simulated second.

The sweep is one factor at a time around a baseline (Wendland C2, continuity density,
the first integrator sph.INTEGRATORS lists, CFL 0.2, float32) at each resolution of
--levels (default 10, 20, 40, 80: each twice as fine): kernel (Lucy with the same
support, cubic spline), density (summation), precision ('mixed', 'float64'), every other
integrator, CFL 0.1 and 0.4. The three quality presets (sph.QUALITY_PRESETS, relative to
the resolution --levels[1]) are always measured, and the script says whether each lies
on the measured Pareto front.

Points run in priority order (baselines coarse to fine but the finest, the presets, the
finest baseline, the variants at the middle resolutions, then at the coarsest and the
finest); a point whose estimated
time does not fit what is left of --seconds is skipped and listed as such, and a running
point that overruns is cut (its cost is still measured). Outputs (rewritten after each
point, so a killed run leaves what it measured): OUT/ACCURACY.md, OUT/figures/
accuracy_<backend>.json and (at the end, where matplotlib imports) .png.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import platform
import shlex
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
if str(Path(__file__).resolve().parent) not in sys.path:  # studies beside this file
    sys.path.insert(1, str(Path(__file__).resolve().parent))

import studies  # noqa: E402

from particles import validation
from particles.models import sph
from particles.scene import cases

CASES = ("hydrostatic", "dambreak")
BASE = {"kernel": "wendland", "density": "continuity", "cfl": 0.2, "precision": "float32"}
CFLS = (0.1, 0.4)
KERNEL_VARIANTS = ("lucy", "cubic")
PRECISION_VARIANTS = ("mixed", "float64")
# a variant's cost relative to the baseline's, for the budget's estimates only
COST_GUESS = {"summation": 1.3, "mixed": 1.15, "float64": 1.5}


@dataclass
class Point:
    case: str
    resolution: int
    kernel: str
    density: str
    integrator: str
    cfl: float
    precision: str
    labels: list = field(default_factory=list)
    status: str = "pending"
    error: float | None = None
    cost: float | None = None          # wall s per simulated s
    detail: dict = field(default_factory=dict)

    @property
    def key(self):
        return (self.case, self.resolution, self.kernel, self.density, self.integrator,
                round(self.cfl, 6), self.precision)

    def as_dict(self) -> dict:
        return {"case": self.case, "resolution": self.resolution, "kernel": self.kernel,
                "density": self.density, "integrator": self.integrator, "cfl": self.cfl,
                "precision": self.precision, "labels": self.labels, "status": self.status,
                "error": self.error, "cost_s_per_simulated_s": self.cost, **self.detail}


# -- scenes ---------------------------------------------------------------------------
def make_scene(pt: Point, time_scale: float = 1.0) -> sph.SPHScene:
    base = cases.hydrostatic(pt.resolution) if pt.case == "hydrostatic" else \
        cases.dambreak(pt.resolution)
    changes = {"kernel": pt.kernel, "density_mode": pt.density, "cfl": pt.cfl,
               "precision": pt.precision}
    if pt.kernel == "lucy":  # Lucy's support is h: twice h_factor keeps the same neighbours
        changes["h_factor"] = 2.0 * base.h_factor
    if pt.integrator not in sph.INTEGRATORS:
        raise ValueError(f"integrator {pt.integrator!r} is not one of {sph.INTEGRATORS}")
    changes["integrator"] = pt.integrator
    scene = base.replace(**changes)
    if pt.case == "hydrostatic":
        free = 0.5 * math.sqrt(scene.fluid_height / scene.gravity)
        scene = scene.replace(settle_time=scene.settle_time * time_scale,
                              t_end=(scene.settle_time + free) * time_scale)
    else:
        scene = scene.replace(t_end=scene.t_end * time_scale)
    return scene


# -- one run --------------------------------------------------------------------------
class Cut(Exception):
    pass


def run_point(pt: Point, backend: str, cap_s: float, time_scale: float) -> None:
    scene = make_scene(pt, time_scale)
    t_build = time.perf_counter()
    system = sph.SPHSystem(scene, backend=backend, defines=sph.model_flags(scene))
    b = system.backend
    pt.detail.update(num_particles=system.n, num_fluid=int(system.particles.info["num_fluid"]),
                     dx_m=scene.dx, h_m=scene.h, t_end=scene.t_end, device=b.describe())
    L, g = scene.fluid_size[0], scene.gravity
    tscale = math.sqrt(2.0 * g / L)
    series = []

    def record():
        st = system.host_state()
        f = st["type"] == sph.FLUID
        series.append((system.time * tscale, validation.surge_front(st["pos"][f], scene.dx) / L))

    if pt.case == "dambreak":
        record()
    wall, sim0 = 0.0, 0.0
    try:
        for _ in range(3):  # the first compiles the module's kernels on first use: not timed
            system.step()
        b.synchronize()
        pt.detail["build_and_first_step_s"] = time.perf_counter() - t_build
        sim0 = system.time
        every = 0.05 / tscale
        next_t = every if pt.case == "dambreak" else math.inf
        if pt.case == "dambreak" and system.time >= next_t:
            record()
            next_t += every
        stretch = 50
        while system.time < scene.t_end - 1e-12:
            t0 = time.perf_counter()
            for _ in range(stretch):
                system.step()
                if system.time >= next_t - 1e-12 or system.time >= scene.t_end - 1e-12:
                    break
            b.synchronize()
            wall += time.perf_counter() - t0
            if pt.case == "dambreak" and system.time >= next_t - 1e-12:
                record()
                next_t += every
            if wall > cap_s:
                raise Cut()
    except sph.SPHDivergence as exc:
        pt.status = f"diverged: {exc}"
    except Cut:
        pt.status = (f"cut after {wall:.1f} s of its {cap_s:.0f} s share at t = "
                     f"{system.time:.4g} of {scene.t_end:.4g} s")
    simulated = system.time - sim0
    pt.detail.update(steps=system.steps, simulated_s=system.time, run_wall_s=wall)
    if simulated > 0 and wall > 0:
        pt.cost = wall / simulated
    if pt.status != "pending":
        return
    if pt.case == "hydrostatic":
        st = system.host_state()
        rows = validation.layer_profile(st, scene)
        rgh = scene.rest_density * scene.gravity * scene.fluid_height
        e = np.array([(r["pressure"] - r["pressure_theory"]) / rgh for r in rows])
        deep = np.array([r["depth_m"] > 2.0 * scene.h for r in rows])
        pt.error = float(np.sqrt(np.mean(e ** 2)))
        pt.detail["rms_deeper_than_2h"] = float(np.sqrt(np.mean(e[deep] ** 2))) \
            if deep.any() else None
        fluid = st["type"] == sph.FLUID
        pt.detail["max_speed_over_sqrt_gH"] = float(
            np.linalg.norm(st["vel"][fluid, :3], axis=1).max()
            / math.sqrt(scene.gravity * scene.fluid_height))
    else:
        T = np.array([s[0] for s in series])
        Z = np.array([s[1] for s in series])
        rel = [(float(np.interp(Tk, T, Z)) - Zk) / Zk for Tk, Zk in validation.KOSHIZUKA_OKA
               if 0 < Tk <= 2.5]
        pt.error = float(np.sqrt(np.mean(np.square(rel))))
        pt.detail["worst_rel_error"] = float(np.max(np.abs(rel)))
        pt.detail["front"] = [[round(a, 4), round(c, 4)] for a, c in series]
    pt.status = "ok"


# -- the sweep ------------------------------------------------------------------------
def build_points(levels: list[int], integrators: tuple[str, ...]) -> list[Point]:
    base_int = "symplectic" if "symplectic" in integrators else integrators[0]
    by_key: dict = {}
    order: list[Point] = []

    def add(case, res, label, **choice):
        c = dict(BASE, integrator=base_int)
        c.update(choice)
        pt = Point(case, res, c["kernel"], c["density"], c["integrator"], c["cfl"],
                   c["precision"])
        if pt.key in by_key:
            if label not in by_key[pt.key].labels:
                by_key[pt.key].labels.append(label)
            return
        pt.labels.append(label)
        by_key[pt.key] = pt
        order.append(pt)

    for res in levels[:-1] if len(levels) > 1 else levels:   # 1: baselines, coarse to fine
        for case in CASES:
            add(case, res, "baseline")
    mid = levels[1] if len(levels) > 1 else levels[0]
    for q, preset in sph.QUALITY_PRESETS.items():   # 2: the presets
        res = max(4, round(mid * preset["resolution_factor"]))
        for case in CASES:
            add(case, res, f"preset {q}", kernel=preset["kernel"],
                density=preset["density_mode"], integrator=preset["integrator"],
                cfl=preset["cfl"], precision=preset["precision"])
    for case in CASES:                       # 2b: the finest baseline
        add(case, levels[-1], "baseline")
    rank = sorted(levels, key=lambda r: (r not in levels[1:3], r != levels[0], r))
    for res in rank:                         # 3: variants, middle levels first
        for case in CASES:
            for k in KERNEL_VARIANTS:
                add(case, res, f"kernel {k}", kernel=k)
            add(case, res, "density summation", density="summation")
            for p in PRECISION_VARIANTS:
                add(case, res, f"precision {p}", precision=p)
            for name in integrators:
                if name != base_int:
                    add(case, res, f"integrator {name}", integrator=name)
            for c in CFLS:
                add(case, res, f"CFL {c:g}", cfl=c)
    return order


def estimate(pt: Point, points: list[Point], time_scale: float) -> float | None:
    """Seconds this point should take, from the measured points of its case."""
    t_end = make_scene(pt, time_scale).t_end
    done = [p for p in points if p.case == pt.case and p.cost and
            "baseline" in p.labels]
    if not done:
        return None
    same = [p for p in done if p.resolution == pt.resolution]
    if same:
        cost = same[0].cost
    else:
        ref = max(done, key=lambda p: p.resolution)
        ratio = pt.resolution / ref.resolution
        cost = ref.cost * max(1.0, ratio ** 3 * 0.75)  # 2D: N ~ r^2, steps ~ r
    factor = 0.2 / pt.cfl * COST_GUESS.get(pt.density, 1.0) * COST_GUESS.get(pt.precision, 1.0)
    # set-up and first step: short where the module of its flag set is compiled already
    builds = [(flag_set(p), p.detail["build_and_first_step_s"]) for p in points
              if "build_and_first_step_s" in p.detail]
    mine = flag_set(pt)
    build = min((b for f, b in builds if f == mine), default=None)
    if build is None:
        build = max((b for _f, b in builds), default=0.0)
    return cost * factor * t_end + build


def flag_set(pt: Point) -> tuple:
    return tuple(sorted(sph.model_flags(make_scene(pt)).items()))


def pareto(points: list[Point]) -> list[Point]:
    ok = [p for p in points if p.status == "ok" and p.cost and p.error is not None]
    return studies.pareto_front(ok, cost=lambda p: p.cost, error=lambda p: p.error)


def preset_verdicts(points: list[Point]) -> list[dict]:
    out = []
    for case in CASES:
        mine = [p for p in points if p.case == case]
        front = pareto(mine)
        for q in sph.QUALITIES:
            pt = next((p for p in mine if f"preset {q}" in p.labels), None)
            v = {"case": case, "preset": q, "status": pt.status if pt else "absent",
                 "error": pt.error if pt else None, "cost": pt.cost if pt else None}
            if pt is None or pt.status != "ok":
                v["on_front"] = None
                v["verdict"] = "not measured" if pt is None else f"not measured ({pt.status})"
            elif pt in front:
                v["on_front"] = True
                v["verdict"] = "on the front"
            else:
                dom = [p for p in front if p.cost <= pt.cost and p.error <= pt.error]
                d = min(dom, key=lambda p: p.error) if dom else None
                v["on_front"] = False
                v["verdict"] = "off the front" + (
                    f": dominated by {describe(d)} (error {d.error:.3g}, cost {d.cost:.3g})"
                    if d else "")
            out.append(v)
    return out


def describe(p: Point) -> str:
    return (f"{p.case} r{p.resolution} {p.kernel}/{p.density}/{p.integrator}/CFL {p.cfl:g}/"
            f"{p.precision}")


# -- outputs --------------------------------------------------------------------------
def write_outputs(args, points, meta, final=False) -> None:
    out = Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    stem = f"accuracy_{meta['backend']}"
    data = {"meta": meta, "presets": sph.QUALITY_PRESETS, "points": [p.as_dict() for p in points],
            "preset_verdicts": preset_verdicts(points),
            "pareto": {c: [describe(p) for p in pareto([q for q in points if q.case == c])]
                       for c in CASES}}
    (out / "figures" / f"{stem}.json").write_text(json.dumps(data, indent=1, default=float))
    plot_ok = False
    if final:
        try:
            plot(points, out / "figures" / f"{stem}.png", meta)
            plot_ok = True
        except Exception as exc:  # noqa: BLE001 - the table matters more than the figure
            print(f"plot not written: {exc}", file=sys.stderr)
    page = out / "ACCURACY.md"
    text = doc_text(points, meta, stem, plot_ok or (out / "figures" / f"{stem}.png").exists())
    kept = studies.section(page, studies.EXACT_BEGIN, studies.EXACT_END)  # exact_study.py's
    page.write_text(text.rstrip("\n") + "\n\n" + kept + "\n" if kept else text)


def _fmt(v, spec=".3g"):
    return "" if v is None else format(v, spec)


def doc_text(points, meta, stem, has_plot) -> str:
    L = ["# Speed against accuracy", "",
         f"Measured by `scripts/accuracy_study.py` on **{meta['device']}**, {meta['date']}; "
         f"command: `{meta['command']}`; budget {meta['budget_s']:.0f} s, used "
         f"{meta.get('used_s', 0):.0f} s{'' if meta.get('finished') else ' (run unfinished)'}."
         + (f" {meta['relabelled']}" if meta.get("relabelled") else ""),
         "",
         ("Errors: **hydrostatic** = RMS over the fluid layers of (p - rho_0 g z) / "
          "(rho_0 g H) after settling (relaxation for 2 sqrt(H/g), free to 2.5 sqrt(H/g)); "
          "**dambreak** = RMS over the Koshizuka & Oka points with 0 < T <= 2.5 of "
          "(Z_sph - Z_ko) / Z_ko. Cost = wall seconds of the run (device synchronised, first "
          "three steps, with the compilation, excluded) per simulated second. "
          "Resolution: particles "
          "over the depth H (hydrostatic) or across the column L (dambreak). One factor at a "
          "time around the baseline (Wendland C2, continuity + delta-SPH, "
          f"{meta['integrators'][0]}, CFL 0.2, float32); Lucy runs at twice h_factor (the same "
          "support), and its CFL takes its own h, the support: it steps twice the others' "
          "acoustic step, stable in every run here, so its cost is half theirs at the same "
          "CFL. `mixed` = float32 state and pair terms, neighbour sums in float64 "
          "(PARTICLES_SPH_ACCUM64); `float64` = the state and all its arithmetic in float64 "
          "(PARTICLES_SPH_FLOAT64; parameters float constants). Front = the Pareto front "
          "(no other point both cheaper and more accurate), marked **F**. `summation` is the "
          "plain sum rho_i = sum_j m_j W_ij (free-surface particles miss part of their "
          "support, hence its larger error near the surface)."), ""]
    if meta["backend"] == "numpy":
        L += [("**CPU run** (numpy reference): its costs are NumPy's, not the kernels' "
               "(float32 sums use the sequential np.add.at, slower than the float64 bincount "
               "of `mixed`), and small levels; a run on the cuda backend measures the kernels."),
              ""]
    if has_plot:
        L += [f"![error against cost](figures/{stem}.png)", ""]
    for case in CASES:
        mine = [p for p in points if p.case == case]
        front = pareto(mine)
        L += [f"## {case}", "",
              ("| point | res | N | kernel | density | integrator | CFL | precision | steps | "
               "cost (s/s) | error | front | status |"),
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        ran = [p for p in mine if p.status != "pending" and not p.status.startswith("skipped")]
        for p in sorted(ran, key=lambda p: (p.cost is None, p.cost or 0)):
            L.append(f"| {', '.join(p.labels)} | {p.resolution} | "
                     f"{p.detail.get('num_particles', '')}"
                     f" | {p.kernel} | {p.density} | {p.integrator} | {p.cfl:g} | {p.precision} | "
                     f"{p.detail.get('steps', '')} | {_fmt(p.cost)} | {_fmt(p.error, '.4f')} | "
                     f"{'**F**' if p in front else ''} | {p.status[:120]} |")
        L.append("")
        skipped = [p for p in mine if p.status.startswith("skipped") or p.status == "pending"]
        if skipped:
            L += ["Not run: " + "; ".join(f"{', '.join(p.labels)} at {p.resolution} "
                                          f"({p.status})" for p in skipped), ""]
    L += ["## Quality presets", "",
          ("Defined in one place, `particles.models.sph` `QUALITY_PRESETS`; a scene names one "
           "with `[sph] quality = \"fast\" | \"balanced\" | \"accurate\"` (keys the file "
           "gives itself win; `resolution_factor` divides the block's spacing). Measured "
           f"here relative to resolution {meta['preset_base_resolution']}."), "",
          "| preset | resolution factor | kernel | density | integrator | CFL | precision |",
          "|---|---|---|---|---|---|---|"]
    for q, pr in sph.QUALITY_PRESETS.items():
        L.append(f"| {q} | {pr['resolution_factor']:g} | {pr['kernel']} | {pr['density_mode']} | "
                 f"{pr['integrator']} | {pr['cfl']:g} | {pr['precision']} |")
    L += ["", "| case | preset | error | cost (s/s) | on the front |", "|---|---|---|---|---|"]
    for v in preset_verdicts(points):
        L.append(f"| {v['case']} | {v['preset']} | {_fmt(v['error'], '.4f')} | "
                 f"{_fmt(v['cost'])} | {v['verdict']} |")
    L.append("")
    return "\n".join(L)


def plot(points, path, meta) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    levels = sorted({p.resolution for p in points})
    colours = dict(zip(levels, plt.cm.viridis(np.linspace(0, 0.9, len(levels)))))
    markers = {"baseline": "o", "kernel": "s", "density": "D", "precision": "^",
               "integrator": "v", "CFL": "P", "preset": "*"}
    for ax, case in zip(axes, CASES):
        mine = [p for p in points if p.case == case and p.status == "ok" and p.cost
                and p.error is not None]
        for p in mine:
            kind = p.labels[0].split()[0]
            ax.loglog(p.cost, max(p.error, 1e-6), markers.get(kind, "o"),
                      color=colours[p.resolution], ms=9 if kind == "preset" else 6,
                      mec="k" if kind == "preset" else None)
            for lab in p.labels:
                if lab.startswith("preset"):
                    ax.annotate(lab.split()[1], (p.cost, max(p.error, 1e-6)), fontsize=8,
                                xytext=(4, 4), textcoords="offset points")
        front = pareto(mine)
        if front:
            xs = [p.cost for p in front]
            ys = [max(p.error, 1e-6) for p in front]
            ax.step(xs, ys, where="post", color="r", lw=1.2, label="Pareto front")
        for kind, m in markers.items():
            ax.plot([], [], m, color="0.4", label=kind)
        for r, c in colours.items():
            ax.plot([], [], "o", color=c, label=f"resolution {r}")
        ax.set_xlabel(f"cost: wall s per simulated s ({meta['device']})")
        ax.set_ylabel("hydrostatic: RMS (p - rho0 g z) / (rho0 g H)" if case == "hydrostatic"
                      else "dam break: RMS relative front error vs K&O")
        from matplotlib.ticker import NullFormatter
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_title(case)
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"SPH speed against accuracy, {meta['date']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def relabel_presets(points: list[Point], base_resolution: int) -> None:
    """Mark the points whose choices are the current QUALITY_PRESETS (a run's JSON keeps the
    labels of the presets it ran with): every point is a measured configuration, so a
    preset redefined as one of them is measured too; one that is none stays unmeasured."""
    for pt in points:
        pt.labels = [lab for lab in pt.labels if not lab.startswith("preset ")]
    by_key = {pt.key: pt for pt in points}
    for q, preset in sph.QUALITY_PRESETS.items():
        res = max(4, round(base_resolution * preset["resolution_factor"]))
        for case in CASES:
            key = Point(case, res, preset["kernel"], preset["density_mode"],
                        preset["integrator"], preset["cfl"], preset["precision"]).key
            if key in by_key:
                by_key[key].labels.insert(0, f"preset {q}")


def replot(args) -> int:
    data = json.loads(Path(args.from_json).read_text())
    points = []
    names = ("case", "resolution", "kernel", "density", "integrator", "cfl", "precision",
             "labels", "status", "error")
    for d in data["points"]:
        pt = Point(**{k: d[k] for k in names})
        pt.cost = d.get("cost_s_per_simulated_s")
        pt.detail = {k: v for k, v in d.items() if k not in names and
                     k != "cost_s_per_simulated_s"}
        points.append(pt)
    relabel_presets(points, data["meta"]["preset_base_resolution"])
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    meta = dict(data["meta"], relabelled=(
        f"Rewritten {stamp} from that run's JSON (`--from-json`) with the presets of "
        f"particles.models.sph at the time, each matched to the measured point of its choices."))
    write_outputs(args, points, meta, final=True)
    for v in preset_verdicts(points):
        print(f"preset {v['preset']:8s} {v['case']:11s} error {_fmt(v['error'], '.4f')} cost "
              f"{_fmt(v['cost'])}: {v['verdict']}")
    print(f"{Path(args.out) / 'ACCURACY.md'} rewritten from {args.from_json}")
    return 0


# -- main -----------------------------------------------------------------------------
def _levels(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", default="auto", choices=("auto", "cuda", "numpy"))
    ap.add_argument("--seconds", type=float, default=300.0, help="total budget (300)")
    ap.add_argument("--out", default="docs", help="folder for ACCURACY.md and figures/ (docs)")
    ap.add_argument("--levels", type=_levels, default=[10, 20, 40, 80],
                    help="resolutions, comma-separated (10,20,40,80)")
    ap.add_argument("--time-scale", type=float, default=1.0,
                    help="multiply the simulated times (smoke tests only; 1)")
    ap.add_argument("--from-json", metavar="FILE",
                    help="no run: rewrite ACCURACY.md and the plot in --out from a saved JSON "
                         "(e.g. a GPU run's, on a machine with matplotlib)")
    args = ap.parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)
    return args


def run_study(args) -> tuple[list[Point], dict]:
    """Every point of the sweep that fits the budget, the outputs rewritten after each;
    SIGTERM or Ctrl-C ends the sweep early with what was measured."""
    start = time.perf_counter()
    from particles.backends import make_backend
    backend, _note = make_backend(args.backend)
    device = backend.describe()
    integrators = sph.INTEGRATORS
    meta = {"device": device, "backend": backend.name, "date": _dt.datetime.now(
        _dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python3 scripts/accuracy_study.py " + " ".join(
            shlex.quote(a) for a in args.argv),
        "host": platform.node(), "budget_s": args.seconds, "levels": args.levels,
        "integrators": list(integrators), "time_scale": args.time_scale,
        "preset_base_resolution": args.levels[1] if len(args.levels) > 1 else args.levels[0]}
    if backend.name == "cuda":
        import cupy as cp
        meta["cupy"] = cp.__version__
    points = build_points(args.levels, integrators)
    print(f"{device}: {len(points)} points, budget {args.seconds:.0f} s, integrators "
          f"{integrators}", flush=True)

    def on_term(signum, frame):
        raise KeyboardInterrupt()
    old_handler = signal.signal(signal.SIGTERM, on_term)
    try:
        for pt in points:
            used = time.perf_counter() - start
            left = args.seconds - used
            if pt.precision not in sph.PRECISIONS:
                pt.status = f"skipped: precision {pt.precision!r} is not one of {sph.PRECISIONS}"
                continue
            est = estimate(pt, points, args.time_scale)
            if est is not None and est > left:
                pt.status = f"skipped: estimated {est:.0f} s, {left:.0f} s of the budget left"
                print(f"  skip {describe(pt)}: {pt.status}", flush=True)
                continue
            if left < 1.0:
                pt.status = "skipped: budget spent"
                continue
            cap = left if est is None else min(left, max(3.0 * est, 10.0))
            try:
                run_point(pt, args.backend, cap, args.time_scale)
            except (ValueError, MemoryError) as exc:
                pt.status = f"refused: {exc}"
            except Exception as exc:  # noqa: BLE001 - one failed point must not end the study
                pt.status = f"failed: {type(exc).__name__}: {exc}"
            print(f"  {describe(pt):60s} [{', '.join(pt.labels)}] cost {_fmt(pt.cost)} s/s "
                  f"error {_fmt(pt.error, '.4f')} {pt.status[:80]}", flush=True)
            meta["used_s"] = time.perf_counter() - start
            write_outputs(args, points, meta)
        meta["finished"] = True
    except KeyboardInterrupt:
        print("interrupted: writing what was measured", file=sys.stderr)
        for pt in points:
            if pt.status == "pending":
                pt.status = "skipped: run interrupted"
    signal.signal(signal.SIGTERM, old_handler)
    meta["used_s"] = time.perf_counter() - start
    write_outputs(args, points, meta, final=True)
    return points, meta


def summary_lines(points: list[Point], meta: dict, out) -> list[str]:
    """The last lines printed: each case's front, each preset's verdict, the count."""
    lines = ["== accuracy study summary"]
    for case in CASES:
        front = pareto([p for p in points if p.case == case])
        lines.append(f"{case} front: " + "; ".join(f"{describe(p)} ({_fmt(p.cost)} s/s, "
                                                   f"{_fmt(p.error, '.4f')})" for p in front))
    for v in preset_verdicts(points):
        lines.append(f"preset {v['preset']:8s} {v['case']:11s} error {_fmt(v['error'], '.4f')} "
                     f"cost {_fmt(v['cost'])}: {v['verdict']}")
    n_ok = sum(p.status == "ok" for p in points)
    lines.append(f"{n_ok} of {len(points)} points measured in {meta['used_s']:.0f} s; "
                 f"{Path(out) / 'ACCURACY.md'}")
    return lines


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.from_json:
        return replot(args)
    points, meta = run_study(args)
    for line in summary_lines(points, meta, args.out):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
