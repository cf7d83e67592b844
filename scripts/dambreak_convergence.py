"""The dam break's front at doubling resolutions: convergence, observed order, and the
Richardson-extrapolated front with its uncertainty band, beside Koshizuka & Oka.

    python3 scripts/dambreak_convergence.py                       # L/dx 40, 80, 160, 320
    python3 scripts/dambreak_convergence.py --resolution 40,80,160,320,640
    python3 scripts/dambreak_convergence.py --report              # docs/SPH.md's section
    python3 scripts/dambreak_convergence.py --from-json A.json B.json  # no runs: the fronts
                                          # of earlier `particles validate dambreak --json` runs

Each run is `particles validate dambreak --resolution R` (the scene as it is). The curves
Z(T) are compared for T <= 2.5 on the samples of the coarsest run: d_k, the largest
|Z_{k+1} - Z_k| between successive resolutions, must shrink at each doubling; the observed
order p = log2(d_{k} / d_{k+1}) from the three finest; the extrapolated front
Z_inf = Z_f + (Z_f - Z_c) / (2^p - 1) from the two finest, and its band 1.25 |Z_inf - Z_f|
(Roache's grid convergence index with its safety factor for three grids). A run finer than
the chain of doublings (640 after 40, 80, 160) is set against the extrapolated front: how
far its curve lies from it, and where it lies within the band. The JSON goes to
docs/figures/dambreak_convergence.json, the plot to docs/figures/dambreak_convergence.png,
and --report writes the section "Dam-break convergence" of docs/SPH.md. A summary line last.
"""
from __future__ import annotations

import argparse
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

ROOT = Path(__file__).resolve().parents[1]
JSON = ROOT / "docs" / "figures" / "dambreak_convergence.json"
PNG = ROOT / "docs" / "figures" / "dambreak_convergence.png"
PAGE = ROOT / "docs" / "SPH.md"
BEGIN = "<!-- dam-break convergence: scripts/dambreak_convergence.py --report -->"
END = "<!-- end of dam-break convergence -->"
T_MAX = 2.5


def doubling_chain(runs: list[dict]) -> tuple[list[dict], list[dict]]:
    """The runs from the coarsest on, each twice the one before, and the others (finer ones
    beyond a gap in the chain)."""
    runs = sorted(runs, key=lambda r: r["resolution"])
    chain = runs[:1]
    for r in runs[1:]:
        if r["resolution"] == 2 * chain[-1]["resolution"]:
            chain.append(r)
    return chain, [r for r in runs if r not in chain]


def beyond(result: dict, run: dict) -> dict:
    """A run outside the chain against the extrapolated front: the largest distance and the
    share of samples (T <= 2.5) within the band."""
    T = np.asarray(result["T"])
    z = np.interp(T, [p["T"] for p in run["series"]], [p["Z"] for p in run["series"]])
    out = {"resolution": run["resolution"], "curve": z.tolist()}
    if "extrapolated" in result:
        gap = np.abs(z - np.asarray(result["extrapolated"]))
        out["largest_distance"] = float(gap.max())
        out["share_within_band"] = float(np.mean(gap <= np.asarray(result["band"])))
    return out


def analyse(runs: list[dict]) -> dict:
    """Differences between successive curves, the observed order, the extrapolated front."""
    runs = sorted(runs, key=lambda r: r["resolution"])
    coarse = runs[0]["series"]
    T = np.array([p["T"] for p in coarse if p["T"] <= T_MAX])
    curves = [np.interp(T, [p["T"] for p in r["series"]], [p["Z"] for p in r["series"]])
              for r in runs]
    diffs = [float(np.max(np.abs(b - a))) for a, b in zip(curves, curves[1:])]
    shrinking = all(b < a for a, b in zip(diffs, diffs[1:]))
    order = None
    if len(diffs) >= 2 and diffs[-1] > 0 and diffs[-2] > 0:
        order = math.log(diffs[-2] / diffs[-1]) / math.log(2.0)
    out = {"resolutions": [r["resolution"] for r in runs], "T": T.tolist(),
           "curves": [c.tolist() for c in curves], "max_successive_differences": diffs,
           "differences_shrink": shrinking, "observed_order": order}
    if order is not None and order > 0:
        fine, prev = curves[-1], curves[-2]
        z_inf = fine + (fine - prev) / (2.0 ** order - 1.0)
        band = 1.25 * np.abs(z_inf - fine)
        out["extrapolated"] = z_inf.tolist()
        out["band"] = band.tolist()
        out["extrapolated_vs_ko"] = [
            {"T": t, "Z_experiment": z, "Z_extrapolated": float(np.interp(t, T, z_inf)),
             "band": float(np.interp(t, T, band)),
             "rel_error": (float(np.interp(t, T, z_inf)) - z) / z}
            for t, z in validation.KOSHIZUKA_OKA if t <= T_MAX]
    return out


def plot(result: dict) -> None:
    plt = validation._pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    T = np.asarray(result["T"])
    for res, curve in zip(result["resolutions"], result["curves"]):
        ax.plot(T, curve, lw=1, label=f"L/dx = {res}")
    for other in result.get("beyond", []):
        ax.plot(T, other["curve"], "k:", lw=1, label=f"L/dx = {other['resolution']} (beyond)")
    if "extrapolated" in result:
        z, b = np.asarray(result["extrapolated"]), np.asarray(result["band"])
        ax.plot(T, z, "k--", label="Richardson extrapolation")
        ax.fill_between(T, z - b, z + b, color="0.8", label="uncertainty band")
    ko = [(t, z) for t, z in validation.KOSHIZUKA_OKA if t <= 3.2]
    ax.plot(*zip(*ko), "ks", label="Koshizuka & Oka 1996")
    ax.set(xlabel="T = t sqrt(2g/L)", ylabel="Z = x_front / L", title="dam-break front")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(PNG, dpi=110)
    plt.close(fig)


def section(record: dict) -> str:
    a = record["analysis"]
    lines = [BEGIN, "### Dam-break convergence (measured)", "",
             f"`{record['command']}`: {record['machine']}, {record['date']}.", ""]
    if record.get("sources"):
        lines += ["The fronts are those of earlier runs, read from their JSON: " + "; ".join(
            f"L/dx {', '.join(str(r) for r in src['resolutions'])}: {src['file']} "
            f"({src['backend']})" for src in record["sources"]) + ".", ""]
    lines += ["| L/dx | particles | worst error vs K&O (T <= 2.5) | GPU seconds |",
              "| --- | --- | --- | --- |"]
    for r in record["runs"]:
        seconds = "n/a" if r.get("wall_seconds") is None else f"{r['wall_seconds']:.1f}"
        lines.append(f"| {r['resolution']} | {r['num_particles']} | "
                     f"{100 * r['worst_rel_error']:+.1f} % | {seconds} |")
    diffs = ", ".join(f"{d:.4f}" for d in a["max_successive_differences"])
    order = "n/a" if a["observed_order"] is None else f"{a['observed_order']:.2f}"
    lines += ["", f"Largest difference between successive curves (T <= 2.5): {diffs} "
              f"({'shrinking at each doubling' if a['differences_shrink'] else 'not shrinking'}); "
              f"observed order {order}.", ""]
    if "extrapolated_vs_ko" in a:
        lines += ["| T | K&O Z | extrapolated Z | band | difference |",
                  "| --- | --- | --- | --- | --- |"]
        for p in a["extrapolated_vs_ko"]:
            lines.append(f"| {p['T']:.3f} | {p['Z_experiment']:.3f} | {p['Z_extrapolated']:.3f} "
                         f"| +-{p['band']:.3f} | {100 * p['rel_error']:+.1f} % |")
        lines.append("")
    for other in a.get("beyond", []):
        if "largest_distance" in other:
            lines += [f"L/dx {other['resolution']}, beyond the chain: its curve lies at most "
                      f"{other['largest_distance']:.4f} from the extrapolated front, within "
                      f"the band at {100 * other['share_within_band']:.0f} % of the samples "
                      f"(T <= 2.5).", ""]
    lines += ["![the front at each resolution, extrapolated](figures/dambreak_convergence.png)",
              END]
    return "\n".join(lines)


def write_section(record: dict) -> None:
    studies.write_section(PAGE, BEGIN, END, section(record))


RUN_KEYS = ("resolution", "num_particles", "worst_rel_error", "points", "series",
            "wall_seconds", "backend")


def runs_from_json(ap, files: list[str]) -> tuple[list[dict], list[dict]]:
    """The dam-break runs the files hold (one resolution once, the first file's), each with
    the keys a run of this script keeps, and the sources: each file's resolutions and card."""
    runs: dict[int, dict] = {}
    sources = []
    for name in files:
        try:
            data = json.loads(Path(name).read_text())
        except (OSError, ValueError) as exc:
            ap.error(f"--from-json {name}: {exc}")
        found = data.get("runs", [data]) if isinstance(data, dict) else []
        found = [r for r in found if isinstance(r, dict) and r.get("case") == "dambreak"
                 and r.get("geometry", "2d") == "2d" and "series" in r]
        if not found:
            ap.error(f"--from-json {name}: no 2D dam-break run with its front series (the JSON "
                     f"of `particles validate dambreak --json`)")
        new = [r for r in found if r["resolution"] not in runs]
        for r in new:
            runs[r["resolution"]] = {k: r.get(k) for k in RUN_KEYS}
        if new:
            sources.append({"file": Path(name).name,
                            "resolutions": [r["resolution"] for r in new],
                            "backend": "; ".join(dict.fromkeys(r["backend"] for r in new))})
    return list(runs.values()), sources


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--resolution", default="40,80,160,320",
                    help="L/dx, comma-separated, each twice the one before")
    ap.add_argument("--backend", choices=("cuda", "numpy"), default="cuda")
    ap.add_argument("--report", action="store_true",
                    help="no runs: write docs/SPH.md's section from the JSON")
    ap.add_argument("--from-json", nargs="+", metavar="FILE", default=None,
                    help="no runs: the fronts of earlier runs, each FILE the JSON of "
                         "`particles validate dambreak --json` (one run or several)")
    args = ap.parse_args(argv)
    if args.report:
        record = json.loads(JSON.read_text())
        write_section(record)
        print(f"wrote the dam-break convergence section of {PAGE}")
        return 0
    sources = []
    if args.from_json:
        runs, sources = runs_from_json(ap, args.from_json)
    else:
        res = studies.doubling_resolutions(ap, args.resolution, 3, exactly=False)
        runs = []
        for r in res:
            t0 = time.perf_counter()
            run = validation.validate_dambreak(r, backend=args.backend)
            run["wall_seconds"] = time.perf_counter() - t0
            print(f"L/dx {r}: {run['num_particles']} particles, worst "
                  f"{run['worst_rel_error']:+.3f}, {run['wall_seconds']:.1f} s", flush=True)
            runs.append({k: run[k] for k in RUN_KEYS})
    chain, others = doubling_chain(runs)
    if len(chain) < 3:  # only runs read from JSON can fall short: --resolution is checked
        ap.error(f"--from-json: the runs need three resolutions each twice the one before from "
                 f"the coarsest; got {sorted(r['resolution'] for r in runs)}")
    result = analyse(chain)
    result["beyond"] = [beyond(result, r) for r in others]
    machine = "; ".join(dict.fromkeys(r["backend"] for r in runs))
    record = {"command": "python3 scripts/dambreak_convergence.py " + " ".join(argv or
                                                                               sys.argv[1:]),
              "machine": machine, "date": datetime.datetime.now(datetime.timezone.utc)
              .strftime("%Y-%m-%d %H:%M UTC"), "runs": chain + others, "analysis": result,
              "sources": sources}
    JSON.parent.mkdir(parents=True, exist_ok=True)
    JSON.write_text(json.dumps(record, indent=1, default=float))
    plot(result)
    write_section(record)
    order = result["observed_order"]
    print(f"dam-break convergence: differences {result['max_successive_differences']} "
          f"{'shrink' if result['differences_shrink'] else 'do NOT shrink'}, observed order "
          f"{'n/a' if order is None else f'{order:.2f}'}; wrote {JSON.name}, {PNG.name}, "
          f"docs/SPH.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
