"""The exact cases measured: errors against the exact solutions and time to solution.

    python3 scripts/exact_study.py --part cases      # the four cases, three resolutions each
                                                     # (--million: Taylor-Green to 1024^2 too)
    python3 scripts/exact_study.py --part choices    # kernels, density, integrators, precision,
                                                     # presets on Taylor-Green and Poiseuille
    python3 scripts/exact_study.py --part extremes   # Re 10..10^4, 1 particle per cell, 2^24
                                                     # particles, dt 0.5x..10x the stable limit
    python3 scripts/exact_study.py --report          # docs/ACCURACY.md's section from the JSON

Each part writes docs/figures/exact_<part>.json (with the date, the machine and the
command) and prints a short summary last; --report rebuilds the section "Exact cases" of
docs/ACCURACY.md and docs/figures/exact_front.png from whichever parts exist. Time to
solution is the wall time of SPHSystem.run on a warm module (each flag set is compiled by a
one-step run first). Sizes are chosen so that all three parts take a few minutes on one
GPU; --scale 0.5 halves every resolution, --resolutions CASE=R,R,... sets one case's.
--only CASE or --only CASE:CHOICE (cases, choices) runs those rows alone and puts them into
the part's JSON in place of the same rows, keeping the others and their commands:

    python3 scripts/exact_study.py --part choices --only poiseuille:mixed \
        --only "poiseuille:preset fast"

On the CPU reference (--backend numpy) a part writes exact_<part>_numpy.json instead, and
--report puts it in docs/ACCURACY_CPU.md (the CPU preview), never beside the GPU's numbers:

    python3 scripts/exact_study.py --part choices --backend numpy \
        --resolutions taylor-green=16,32 --resolutions poiseuille=20,40
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import shlex
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

if str(Path(__file__).resolve().parent) not in sys.path:  # studies beside this file
    sys.path.insert(1, str(Path(__file__).resolve().parent))

import studies  # noqa: E402

from particles import validation  # noqa: E402
from particles.models import sph  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
PAGE = ROOT / "docs" / "ACCURACY.md"
CPU_PAGE = ROOT / "docs" / "ACCURACY_CPU.md"   # the reference backend's preview
BEGIN, END = studies.EXACT_BEGIN, studies.EXACT_END

# three resolutions, each twice as fine
RESOLUTIONS = {"taylor-green": (64, 128, 256), "poiseuille": (20, 40, 80),
               "couette": (20, 40, 80), "drop": (20, 40, 80)}
# the choices on Taylor-Green (t = 0.5) and Poiseuille (to its end), one at a time from
# the scene's own (Wendland, continuity, symplectic, float32; Taylor-Green's transport shift)
CHOICE_RESOLUTIONS = {"taylor-green": (32, 64, 128), "poiseuille": (20, 40, 80)}
CHOICE_END = {"taylor-green": 0.5, "poiseuille": None}
# Lucy's support is h, the others' 2h: it runs at twice the case's h_factor (part_choices)
VARIANTS = {"default": {}, "lucy": {"kernel": "lucy"},
            "cubic": {"kernel": "cubic"}, "summation": {"density_mode": "summation"},
            "verlet": {"integrator": "verlet"}, "mixed": {"precision": "mixed"},
            "float64": {"precision": "float64"}}
# Taylor-Green only: the scene's own remedy for its particle disorder (the transport shift)
# taken off, and the other remedies in its place, measured like the choices
_PLAIN = {"transport_pressure": 0.0}
TG_VARIANTS = {"plain (no shift)": _PLAIN,
               "shifting A=2": dict(_PLAIN, shifting=2.0),
               "shifting A=10": dict(_PLAIN, shifting=10.0),
               "h = 1.3 dx": {"h_factor": 1.3, "transport_pressure": 1.6e6}}


def _machine(backend: str) -> str:
    if backend == "cuda":
        try:
            import cupy as cp
            return cp.cuda.runtime.getDeviceProperties(0)["name"].decode()
        except Exception as exc:  # noqa: BLE001 - the name is for the record only
            return f"cuda ({exc})"
    return f"{platform.processor() or platform.machine()} (numpy reference)"


def _run(case, resolution, backend, changes=None, samples=4):
    """One validated run, its module compiled first by a one-step run of the same flags."""
    changes = dict(changes or {})
    warm = dict(changes, t_end=1e-9)
    try:
        validation.validate_exact(case, resolution, backend=backend, changes=warm, samples=1)
        r = validation.validate_exact(case, resolution, backend=backend, changes=changes,
                                      samples=samples)
        r.pop("history", None)  # the errors are what the page shows
        return r
    except (ValueError, sph.SPHDivergence) as exc:  # refused, or stopped with its record
        return {"case": case, "resolution": resolution, "changes": changes,
                "stopped": f"{type(exc).__name__}: {exc}"}


def _scaled(res, scale):
    return [max(11, int(round(r * scale))) for r in res]


def _resolutions(case, default, scale, chosen=None):
    """The case's resolutions: those given with --resolutions as they are, else scaled."""
    return list(chosen[case]) if chosen and case in chosen else _scaled(default, scale)


def _suffix(backend: str) -> str:
    """The JSON's name ends so: the CPU reference's runs never replace the GPU's."""
    return "" if backend == "cuda" else f"_{backend}"


def _case_variants(case) -> dict:
    """The choices run on one case and their changes, in the study's order."""
    return dict(VARIANTS, **(TG_VARIANTS if case == "taylor-green" else {}))


def _variants(case) -> list[str]:
    """The choices' row names on one case, in the study's order (presets last)."""
    return list(_case_variants(case)) + [f"preset {q}" for q in sph.QUALITIES]


def _row_order(part: str, row: dict) -> tuple:
    """Where a row stands in its part's table: the order the full study runs them."""
    cases = list(RESOLUTIONS if part == "cases" else CHOICE_RESOLUTIONS)
    if part == "cases":
        return (cases.index(row["case"]),)
    return cases.index(row["case"]), _variants(row["case"]).index(row["variant"])


def _wanted(only, case, variant=None) -> bool:
    return not only or case in only or (variant is not None and f"{case}:{variant}" in only)


def _parse_only(part: str, given: list[str]) -> set[str]:
    """--only CASE or CASE:CHOICE, checked against the part's rows."""
    if given and part not in ("cases", "choices"):
        raise ValueError(f"--only picks rows of the parts cases and choices, not {part!r}")
    known = RESOLUTIONS if part == "cases" else CHOICE_RESOLUTIONS
    for item in given:
        case, sep, variant = item.partition(":")
        if case not in known:
            raise ValueError(f"--only {item!r}: the part {part} has the cases "
                             f"{', '.join(known)}")
        if sep and (part == "cases" or variant not in _variants(case)):
            allowed = "none (give the case alone)" if part == "cases" else \
                ", ".join(_variants(case))
            raise ValueError(f"--only {item!r}: {case}'s choices in the part {part} are "
                             f"{allowed}")
    return set(given)


def _merged(part: str, old: dict, record: dict) -> dict:
    """The new rows in place of the old record's same rows; the old commands kept."""
    key = (lambda r: r["case"]) if part == "cases" else (lambda r: (r["case"], r["variant"]))
    new = {key(r) for r in record["rows"]}
    rows = [r for r in old.get("rows", []) if key(r) not in new] + record["rows"]
    earlier = old.get("earlier", []) + [{k: old[k] for k in ("command", "machine", "date",
                                                                "partial") if k in old}]
    return dict(record, rows=sorted(rows, key=lambda r: _row_order(part, r)),
                earlier=earlier)


def part_cases(backend, scale, million=False, rows=None, chosen=None, only=None):
    rows = [] if rows is None else rows  # filled as runs end: a stopped study keeps them
    for case, res in RESOLUTIONS.items():
        if not _wanted(only, case):
            continue
        if million and case == "taylor-green":
            res = tuple(res) + (512, 1024)  # 1024^2 = 1 048 576 particles: the front's finest
        runs = [_run(case, r, backend) for r in _resolutions(case, res, scale, chosen)]
        ok = [r for r in runs if "errors" in r]
        rows.append({"case": case, "runs": runs,
                     "summary": validation.exact_summary(ok) if len(ok) > 1 else None})
        print(_line(case, "default", runs), flush=True)
    return rows


def part_choices(backend, scale, rows=None, chosen=None, only=None):
    rows = [] if rows is None else rows  # filled as runs end: a stopped study keeps them
    for case, res in CHOICE_RESOLUTIONS.items():
        res = _resolutions(case, res, scale, chosen)
        for name, changes in _case_variants(case).items():
            if not _wanted(only, case, name):
                continue
            ch = dict(changes)
            if ch.get("kernel") == "lucy" and "h_factor" not in ch:  # the same support
                ch["h_factor"] = 2.0 * validation.exact_scene(case, res[0]).h_factor
            if CHOICE_END[case]:
                ch["t_end"] = CHOICE_END[case]
            runs = [_run(case, r, backend, ch) for r in res]
            ok = [r for r in runs if "errors" in r]
            rows.append({"case": case, "variant": name, "runs": runs,
                         "summary": validation.exact_summary(ok) if len(ok) > 1 else None})
            print(_line(case, name, runs), flush=True)
        base = {"t_end": CHOICE_END[case]} if CHOICE_END[case] else {}
        for quality in sph.QUALITIES:
            if not _wanted(only, case, f"preset {quality}"):
                continue
            preset = sph.QUALITY_PRESETS[quality]
            ch = dict(base, **{k: preset[k] for k in ("kernel", "density_mode", "integrator",
                                                      "cfl", "precision")})
            # the middle resolution (the finer of two) scaled by the preset's own factor
            r = max(11, int(round(res[min(1, len(res) - 1)] * preset["resolution_factor"])))
            runs = [_run(case, r, backend, ch)]
            rows.append({"case": case, "variant": f"preset {quality}", "runs": runs,
                         "summary": None})
            print(_line(case, f"preset {quality}", runs), flush=True)
    return rows


def part_extremes(backend, scale, rows=None, chosen=None):
    rows = [] if rows is None else rows  # filled as runs end: a stopped study keeps them
    tg = _resolutions("taylor-green", (64,), scale, chosen)[0]
    for re_ in (10.0, 1000.0, 10000.0):
        runs = [_run("taylor-green", tg, backend, {"reynolds": re_, "t_end": 0.5})]
        rows.append({"extreme": f"Re = {re_:g}", "runs": runs})
        print(_line("taylor-green", f"Re {re_:g}", runs), flush=True)
    # one particle per cell: Lucy's support h = dx (the cell), about 3 neighbours
    runs = [_run("taylor-green", tg, backend, {"kernel": "lucy", "h_factor": 1.0,
                                                "t_end": 0.5})]
    rows.append({"extreme": "1 particle per cell (Lucy, h = dx)", "runs": runs})
    print(_line("taylor-green", "1 per cell", runs), flush=True)
    big = 4096 if backend == "cuda" and scale >= 1 else _scaled((256,), scale)[0]
    runs = [_run("taylor-green", big, backend, {"t_end": 0.002}, samples=1)]
    rows.append({"extreme": f"{big * big} particles (Taylor-Green {big}^2)", "runs": runs})
    print(_line("taylor-green", f"{big}^2", runs), flush=True)
    scene = validation.exact_scene("taylor-green", tg)
    limit = scene.stable_dt()
    for factor in (0.5, 1.0, 2.0, 10.0):
        # past the limit a scene is refused unless it asks: run it, to see what a run does
        past = {"allow_unstable_dt": True} if factor > 1 else {}
        runs = [_run("taylor-green", tg, backend,
                     dict(past, fixed_dt=factor * limit, t_end=0.5))]
        rows.append({"extreme": f"dt = {factor:g} x the stable limit {limit:.3g} s"
                                + (" (allow_unstable_dt)" if past else ""), "runs": runs})
        print(_line("taylor-green", f"dt {factor:g}x", runs), flush=True)
    return rows


def _line(case, name, runs):
    parts = []
    for r in runs:
        if "errors" in r:
            key = validation.ORDER_OF[case]
            parts.append(f"{r['resolution']}: {key} {r['errors'][key]:.3g} "
                         f"({r['num_particles']} p, {r['run_seconds']:.2f} s)")
        else:
            parts.append(f"{r['resolution']}: {r['stopped'][:90]}")
    return f"{case:12s} {name:16s} " + "; ".join(parts)


PARTS = {"cases": part_cases, "choices": part_choices, "extremes": part_extremes}


def _measured(backend: str) -> dict:
    """The parts measured on this backend, from docs/figures/exact_<part>[_numpy].json."""
    paths = {p: FIGURES / f"exact_{p}{_suffix(backend)}.json" for p in PARTS}
    return {p: json.loads(path.read_text()) for p, path in paths.items() if path.exists()}


def report(backend: str = "cuda") -> str:
    """The section "Exact cases" from this backend's JSON (and the front's plot)."""
    data = _measured(backend)
    lines = [BEGIN, "## Exact cases (Taylor-Green, Poiseuille, Couette, the elliptical drop)", ""]
    if not data:
        lines += ["Not measured yet: run `python3 scripts/exact_study.py --part cases` (and "
                  "`choices`, `extremes`) on a GPU, then `--report`.", END]
        return "\n".join(lines)
    if backend != "cuda":
        lines += ["**CPU run** (numpy reference): the errors are the same quantities as the "
                  "GPU's; the seconds are NumPy's, not the kernels', and say nothing of the "
                  "GPU's time to solution. Resolutions are the CPU's, coarser than "
                  "docs/ACCURACY.md's. The runs shared the machine's cores with other runs, "
                  "so the seconds move with the load (the same flags may differ 2-3x between "
                  "rows): here the front and the presets' verdicts rank load as much as cost; "
                  "the GPU page's do not.", ""]
    for part, d in data.items():
        for run in d.get("earlier", []) + [d]:  # a part's rows may come from several runs
            stopped = (" Stopped before its end: the rows it finished."
                       if run.get("partial") else "")
            lines.append(f"`{run['command']}`: {run['machine']}, {run['date']}.{stopped}")
    lines.append("")
    lines.append("Errors against the exact solutions (particles/exact.py) at three "
                 "resolutions, each twice as fine, and the observed order between them "
                 "(`particles validate CASE --resolution ...` gives the same numbers).")
    lines.append("")
    if "cases" in data:
        lines += ["| case | error | resolutions | errors | observed orders | line | seconds |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for row in data["cases"]["rows"]:
            lines.append(_row(row, validation.ORDER_OF[row["case"]], line=True))
        lines.append("")
    if "choices" in data:
        lines += ["Each choice alone against the scene's own (Wendland, continuity, "
                  "symplectic, float32; Taylor-Green with its transport shift, "
                  "`plain (no shift)` without it); Taylor-Green to t = 0.5:", "",
                  "| case | choice | resolutions | errors | observed orders | converges | "
                  "seconds |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for row in data["choices"]["rows"]:
            lines.append(_row(row, validation.ORDER_OF[row["case"]], variant=True))
        lines.append("")
    if "choices" in data:
        lines += _preset_lines(data["choices"]["rows"])
    if "extremes" in data:
        lines += ["Extremes on Taylor-Green:", "", "| run | result |", "| --- | --- |"]
        for row in data["extremes"]["rows"]:
            r = row["runs"][0]
            if "errors" in r:
                e = r["errors"]
                text = (f"ran to t = {r['t_end']:.3g} s in {r['steps']} steps: L2 "
                        f"{e['l2_velocity']:.3g}, largest-speed decay {e['max_speed_decay']:.3g}"
                        f" ({r['num_particles']} particles, {r['run_seconds']:.2f} s)")
            else:  # a ValueError is the scene refused before a step, an SPHDivergence a stop
                said = "refused: " if r["stopped"].startswith("ValueError") else "stopped: "
                text = said + r["stopped"].replace("|", "\\|")  # |v| in a table cell
            lines.append(f"| {row['extreme']} | {text} |")
        lines.append("")
    points = _front_points(data)
    if points:
        clock = "GPU" if backend == "cuda" else "CPU"
        name = f"exact_front{_suffix(backend)}.png"
        _plot_front(points, FIGURES / name, clock)
        lines += [f"![errors against {clock} time to solution](figures/{name})", ""]
    lines.append(END)
    return "\n".join(lines)


def _row(row, key, line=False, variant=False):
    runs = [r for r in row["runs"] if "errors" in r]
    res = ", ".join(str(r["resolution"]) for r in row["runs"])
    errs = ", ".join(f"{r['errors'][key]:.3g}" if "errors" in r else "stopped"
                     for r in row["runs"])
    orders = "n/a"
    if row.get("summary"):
        orders = ", ".join("n/a" if o is None else f"{o:.2f}"
                           for o in row["summary"]["orders"][key])
    secs = ", ".join(f"{r['run_seconds']:.2f}" for r in runs)
    if line:
        fine = runs[-1] if runs else None
        verdict = ("met" if fine and fine["passed"] else "not met") if fine else "stopped"
        return f"| {row['case']} | {key} | {res} | {errs} | {orders} | {verdict} | {secs} |"
    falls = len(runs) == len(row["runs"]) and all(
        b["errors"][key] < a["errors"][key] for a, b in zip(runs, runs[1:]))
    conv = "yes" if falls and len(runs) > 1 else ("n/a" if len(row["runs"]) == 1 else "no")
    return f"| {row['case']} | {row['variant']} | {res} | {errs} | {orders} | {conv} | {secs} |"


def _preset_lines(rows) -> list[str]:
    """Each preset against the front of the choices' runs on its case, and against balanced."""
    lines = ["The presets on the front of each case's choices (every run of the table above, "
             "at its resolution: none both quicker and closer), and against `balanced`:", "",
             "| case | preset | resolution | error | seconds | against balanced | front |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for case in CHOICE_RESOLUTIONS:
        key = validation.ORDER_OF[case]
        # (choice, resolution, seconds, error) of every run on the case
        points = [(row["variant"], r["resolution"], r["run_seconds"], r["errors"][key])
                  for row in rows if row["case"] == case for r in row["runs"] if "errors" in r]
        front = studies.pareto_front(points, cost=lambda p: p[2], error=lambda p: p[3])
        presets = {q: next((pt for pt in points if pt[0] == f"preset {q}"), None)
                   for q in sph.QUALITIES}
        base = presets["balanced"]
        for q, pt in presets.items():
            if pt is None:
                lines.append(f"| {case} | {q} | | | | | not measured |")
                continue
            _, res, secs, err = pt
            versus = "n/a" if base is None or q == "balanced" else (
                f"{err / base[3]:.2g}x the error in {secs / base[2]:.2g}x the time")
            if pt in front:
                verdict = "on the front"
            else:
                d = min((f for f in front if f[2] <= secs and f[3] <= err), key=lambda f: f[3])
                verdict = f"off: {d[0]} at {d[1]} has error {d[3]:.3g} in {d[2]:.3g} s"
            lines.append(f"| {case} | {q} | {res} | {err:.3g} | {secs:.3g} | {versus} | "
                         f"{verdict} |")
    return lines + [""]


def _front_points(data):
    pts = []
    for part in ("cases", "choices"):
        for row in data.get(part, {}).get("rows", []):
            for r in row["runs"]:
                if "errors" in r:
                    key = validation.ORDER_OF[r["case"]]
                    pts.append((r["case"], row.get("variant", "default"), r["run_seconds"],
                                r["errors"][key], r["num_particles"]))
    return pts


def _plot_front(points, path, clock):
    plt = validation._pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    for case in sorted({p[0] for p in points}):
        sel = [p for p in points if p[0] == case]
        ax.loglog([p[2] for p in sel], [max(p[3], 1e-9) for p in sel], "o", label=case)
        for p in sel:
            if p[1].startswith("preset"):
                ax.annotate(p[1].split()[1], (p[2], max(p[3], 1e-9)), fontsize=7)
    ax.set(xlabel=f"{clock} time to solution (s)", ylabel="error against the exact solution",
           title="exact cases: error against time to solution")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(backend: str = "cuda") -> Path:
    """The section put into docs/ACCURACY.md (cuda) or docs/ACCURACY_CPU.md (numpy)."""
    page = PAGE if backend == "cuda" else CPU_PAGE
    studies.write_section(page, BEGIN, END, report(backend), before=None)  # else at the end
    return page


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--part", choices=sorted(PARTS))
    ap.add_argument("--backend", choices=("cuda", "numpy"), default="cuda")
    ap.add_argument("--scale", type=float, default=1.0,
                    help="multiplies every resolution (at least 11)")
    ap.add_argument("--million", action="store_true",
                    help="cases: Taylor-Green also at 512^2 and 1024^2 (1M particles, about "
                         "40 000 steps: minutes on one GPU)")
    ap.add_argument("--resolutions", action="append", default=[], metavar="CASE=R,R,...",
                    help="one case's resolutions in place of the scaled ones (repeat per case)")
    ap.add_argument("--report", action="store_true",
                    help="rebuild the section in docs/ACCURACY.md (and docs/ACCURACY_CPU.md "
                         "where the CPU reference measured)")
    ap.add_argument("--only", action="append", default=[], metavar="CASE[:CHOICE]",
                    help="cases, choices: run these rows alone and put them into the part's "
                         "JSON in place of the same rows (repeat)")
    ap.add_argument("--out", type=Path, default=None, help="JSON file (default docs/figures/)")
    args = ap.parse_args(argv)
    if not args.part and not args.report:
        ap.error("give --part NAME and/or --report")
    if not (math.isfinite(args.scale) and 0 < args.scale <= 4):
        ap.error(f"--scale must be in (0, 4], got {args.scale}")
    try:
        chosen = _parse_resolutions(args.resolutions)
        only = _parse_only(args.part, args.only) if args.part else set()
    except ValueError as exc:
        ap.error(str(exc))
    if args.only and not args.part:
        ap.error("--only needs --part cases or --part choices")
    if args.part:
        t0 = time.perf_counter()
        extra = {"million": True} if args.million and args.part == "cases" else {}
        extra["chosen"] = chosen
        if only:
            extra["only"] = only
        rows, partial = [], False
        # a study stopped from outside (timeout's SIGTERM, Ctrl-C) still writes the runs done
        signal.signal(signal.SIGTERM, signal.default_int_handler)
        try:
            PARTS[args.part](args.backend, args.scale, rows=rows, **extra)
        except KeyboardInterrupt:
            partial = True
        out = args.out or FIGURES / f"exact_{args.part}{_suffix(args.backend)}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        record = {"command": "python3 scripts/exact_study.py " + shlex.join(argv or sys.argv[1:]),
                  "machine": _machine(args.backend),
                  "date": datetime.datetime.now(datetime.timezone.utc).strftime(
                      "%Y-%m-%d %H:%M UTC"), "partial": partial, "rows": rows}
        if only and out.exists():
            record = _merged(args.part, json.loads(out.read_text()), record)
        out.write_text(json.dumps(record, indent=1, default=float))
        total = time.perf_counter() - t0
        stopped = sum("stopped" in r for row in rows for r in row["runs"])
        print(f"exact study part {args.part}: {len(rows)} rows, {stopped} runs stopped or "
              f"refused, {total:.0f} s{' (stopped before the end)' if partial else ''}; "
              f"wrote {out}")
    if args.report:
        for backend in ("cuda", "numpy"):
            if backend == "cuda" or _measured(backend):
                print(f"rebuilt the exact cases' section of {write_report(backend)}")
    return 0


def _parse_resolutions(given: list[str]) -> dict[str, list[int]]:
    """--resolutions CASE=R,R,... (each case once), checked against the known cases."""
    chosen = {}
    for item in given:
        case, sep, values = item.partition("=")
        if not sep or case not in RESOLUTIONS:
            raise ValueError(f"--resolutions {item!r}: give CASE=R,R,... with CASE one of "
                             f"{', '.join(RESOLUTIONS)}")
        if case in chosen:
            raise ValueError(f"--resolutions: {case} given twice; give each case once")
        try:
            res = [int(v) for v in values.split(",")]
        except ValueError:
            res = []
        if not res or min(res) < 1:
            raise ValueError(f"--resolutions {item!r}: resolutions are whole numbers >= 1, "
                             f"comma-separated")
        chosen[case] = res
    return chosen


if __name__ == "__main__":
    sys.exit(main())
