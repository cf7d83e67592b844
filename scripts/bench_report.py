"""The report of scripts/bench.py: its Markdown tables, docs/PERFORMANCE.md and the summary
lines, all from the measurements' JSON (bench.py's ``data``: "meta", "bandwidth", "cases").

Kept apart from the measuring so that a report can be rendered, and tested, from any saved
run without a GPU; bench.py imports it (both live in scripts/, which is on sys.path when a
script there runs).
"""
from __future__ import annotations

import math
import statistics
import traceback

from particles import perf

# the variants held to the SPH target (at most 3x the DEM step per particle), by scheme
# ("cfl-dt": older runs' name for cfl-dt-array, the default then)
SPH_SCHEMES = {"symplectic": "symplectic (the default: one graph, dt on the device)",
               "symplectic-launches": "symplectic, launch by launch",
               "verlet": "Verlet (one graph, dt on the device)",
               "symplectic-fast": "symplectic, grid mode fast (one graph)",
               "symplectic-fast-h": "symplectic, grid mode fast, cells of h, 125 (one graph)",
               "symplectic-fast-list": "symplectic, grid mode fast, a neighbour list with a "
                                       "skin (launched)",
               "cfl-dt-kernel": "symplectic (dt read back each step)",
               "cfl-dt": "symplectic, array maxima",
               "cfl-dt-array": "symplectic, array maxima", "verlet-cfl-dt": "Verlet"}
# grid mode fast (other bits than the sample's): held to their own targets
FAST_VARIANTS = ("graph+fused+fast", "symplectic-fast", "symplectic-fast-h",
                 "symplectic-fast-list")
# the native driver's wrappers -> the rows of the kernel tables (its sort is Thrust's, 32 bits)
NATIVE_LABEL = {"setParameters": "setParameters (native: cudaMemcpyToSymbol)",
                "integrateSystem": "integrateD", "calcHash": "calcHashD",
                "sortParticles": "sort (native: thrust::sort_by_key)",
                "reorderDataAndFindCellStart": "reorderDataAndFindCellStartD",
                "collide": "collideD"}


def sort_label(sort: str) -> str:
    """The kernel tables' name of a sort: "sort (radix)", "sort (cupy)", ..."""
    return f"sort ({sort})"


def error_text(exc: BaseException) -> str:
    """An exception as the JSON and the report keep it: its line, then the traceback's end."""
    return f"{exc.__class__.__name__}: {exc}\n" + "".join(traceback.format_exc(limit=6))[-1500:]


def _f(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def _ok_variants(case: dict) -> list[dict]:
    return [v for v in case.get("variants", []) if "ms_median" in v]


def best_variant(case: dict, fast: bool = False) -> dict | None:
    """The fastest variant of the exact mode (the sample's bits), or of the fast mode."""
    ok = [v for v in _ok_variants(case) if (v["variant"] in FAST_VARIANTS) == fast]
    return min(ok, key=lambda v: v["ms_median"]) if ok else None


def variant_floor_ms(v: dict, bandwidth: float) -> float:
    return perf.floor_ms(sum(v.get("bytes", {}).values()), bandwidth)


def case_title(case: dict) -> str:
    if case.get("kind") == "dem":
        if not case.get("grid") or not case.get("radius"):
            return f"{case.get('name', '?')}: DEM, N = {case.get('n', '?')}"
        return (f"{case['name']}: DEM, N = {case['n']}, grid {case['grid']}^3, radius "
                f"1/{round(1 / case['radius'])}")
    if "n_fluid" in case:
        return (f"{case['name']}: SPH dam break, resolution {case['resolution']}, N = "
                f"{case['n']} ({case['n_fluid']} fluid + {case['n_wall']} wall), grid "
                f"{'x'.join(map(str, case['sides']))}")
    return f"{case.get('name', '?')}: SPH dam break, resolution {case.get('resolution', '?')}"


def _n(case: dict) -> int | None:
    return case.get("n")


def speed_rows(data: dict) -> list[list[str]]:
    """The main table: every variant of every case, the native sample last."""
    bw = data["bandwidth"]["bandwidth"]
    rows = []
    for case in data["cases"]:
        native = case.get("native") or {}
        native_ms = native.get("ms_median") if "error" not in native else None
        n = _n(case)
        for v in case.get("variants", []):
            if "ms_median" not in v:
                rows.append([case["name"], str(n or "-"), v["variant"],
                             "failed: " + v.get("error", "?").splitlines()[0][:80],
                             "", "", "", "", ""])
                continue
            ms = v["ms_median"]
            fl = variant_floor_ms(v, bw)
            speed = native_ms / ms if native_ms else None
            rows.append([case["name"], str(n), v["variant"], _f(ms, 4),
                         _f(n / (ms * 1e-3) / 1e6, 1), _f(fl, 4), _f(ms / fl, 1),
                         _f(native_ms, 4) if native_ms else "-",
                         f"{speed:.2f}x" if speed else "-"])
        if case.get("error") and not case.get("variants"):
            rows.append([case["name"], str(n or "-"), "-",
                         "failed: " + case["error"].splitlines()[0][:80], "", "", "", "", ""])
    return rows


def markdown_table(headers: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |",
             "|" + "|".join(" --- " if i == 0 else " ---: " for i in range(len(headers))) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def kernel_table(case: dict, bandwidth: float) -> str:
    """Kernels down, variants across (ms), with the bytes model and the floor."""
    variants = _ok_variants(case)
    if not variants:
        return "(no variant ran)"
    native = case.get("native") or {}
    native_k = {NATIVE_LABEL[k]: ms for k, ms in native.get("kernels_ms", {}).items()
                if k in NATIVE_LABEL and "error" not in native}
    names: list[str] = []
    model: dict[str, int] = {}
    for v in variants:
        for k, b in v["bytes"].items():
            if k not in model:
                model[k] = b
                names.append(k)
        names += [k for k in v["kernels_ms"] if k not in names]
    names += [k for k in native_k if k not in names]
    n = case["n"]
    headers = ["kernel", "bytes", "B/particle", "floor ms"] + \
        [f"{v['variant']} ms" for v in variants] + (["native ms"] if native_k else [])
    rows = []
    for k in names:
        b = model.get(k)
        row = [k, str(b) if b else "-", _f(b / n, 1) if b else "-",
               _f(perf.floor_ms(b, bandwidth), 4) if b else "-"]
        row += [_f(v["kernels_ms"].get(k), 4) for v in variants]
        if native_k:
            row.append(_f(native_k.get(k), 4))
        rows.append(row)
    rows.append(["sum of kernels", "", "", ""] +
                [_f(sum(v["kernels_ms"].values()), 4) for v in variants] +
                ([_f(sum(native_k.values()), 4)] if native_k else []))
    rows.append(["step (median)", "", "", ""] + [_f(v["ms_median"], 4) for v in variants] +
                ([_f(native.get("ms_median"), 4)] if native_k else []))
    rows.append(["floor of the step", "", _f(sum(variants[0]["bytes"].values()) / n, 1), ""] +
                [_f(variant_floor_ms(v, bandwidth), 4) for v in variants] +
                (["-"] if native_k else []))
    return markdown_table(headers, rows)


# the sorts compared, each by its graph+fused variant (scripts/bench.py's DEM_VARIANTS)
SORT_VARIANTS = (("radix", "graph+fused"), ("onesweep", "graph+fused+onesweep-sort"),
                 ("cupy", "graph+fused+cupy-sort"))


def sort_rows(data: dict) -> list[list[str]]:
    """Per DEM case with radix and at least one other sort timed: each sort's kernel ms,
    then each one's step ms ("-" where not timed), then the fastest step's sort."""
    rows = []
    for case in data["cases"]:
        by = {v["variant"]: v for v in _ok_variants(case)}
        timed = {sort: by.get(variant) for sort, variant in SORT_VARIANTS}
        if not timed["radix"] or sum(v is not None for v in timed.values()) < 2:
            continue
        kernel = [_f(v["kernels_ms"].get(sort_label(s)) if v else None, 4)
                  for s, v in timed.items()]
        step = [_f(v["ms_median"] if v else None, 4) for v in timed.values()]
        faster = min((v["ms_median"], s) for s, v in timed.items() if v)[1]
        rows.append([case["name"], str(case["n"]), str(case["key_bits"]), *kernel, *step,
                     faster])
    return rows


def dem_per_particle(data: dict) -> list[tuple[int, float]]:
    out = []
    for case in data["cases"]:
        if case["kind"] == "dem":
            b = best_variant(case)
            if b:
                out.append((case["n"], b["ms_median"] / case["n"]))
    return sorted(out)


def nearest_dem(per_particle: list[tuple[int, float]], n: int) -> tuple[int, float] | None:
    if not per_particle:
        return None
    return min(per_particle, key=lambda t: abs(math.log(t[0] / n)))


def sph_rows(data: dict) -> list[list[str]]:
    dem = dem_per_particle(data)
    rows = []
    for case in data["cases"]:
        if case["kind"] != "sph" or "n" not in case:
            continue
        for v in _ok_variants(case):
            n = case["n"]
            per = v["ms_median"] / n
            near = nearest_dem(dem, n)
            ratio = per / near[1] if near else None
            rows.append([case["name"], str(n), v["variant"], _f(v["ms_median"], 3),
                         _f(n / (v["ms_median"] * 1e-3) / 1e6, 1),
                         _f(per * 1e6, 1),
                         f"{_f(near[1] * 1e6, 1)} (N = {near[0]})" if near else "-",
                         f"{ratio:.2f}x" if ratio else "-"])
    return rows


def memory_rows(data: dict) -> list[list[str]]:
    from particles.grid import BYTES_PER_CELL, BYTES_PER_PARTICLE
    rows = []
    for case in data["cases"]:
        if case.get("kind") == "dem" and case.get("num_cells"):
            cells = case["num_cells"]
            for v in _ok_variants(case):
                pool = v.get("pool_bytes")
                rows.append([case["name"], v["variant"], _f(v["array_bytes"] / case["n"], 1),
                             _f(pool / case["n"], 1) if pool else "-",
                             (f"{BYTES_PER_PARTICLE} + {BYTES_PER_CELL} per cell = "
                              f"{_f(BYTES_PER_PARTICLE + BYTES_PER_CELL * cells / case['n'], 1)}")])
        elif "array_bytes" in case:
            pool = case.get("pool_bytes")
            rows.append([case["name"], "(system)", _f(case["array_bytes"] / case["n"], 1),
                         _f(pool / case["n"], 1) if pool else "-",
                         f"{case['model_bytes_per_particle']} + 8 per cell"])
    return rows


def target_lines(data: dict) -> list[str]:
    bw = data["bandwidth"]["bandwidth"]
    lines = []
    for case in data["cases"]:
        if case["kind"] != "dem":
            continue
        b = best_variant(case)
        native = case.get("native") or {}
        if not b:
            lines.append(f"- {case['name']}: not measured")
            continue
        want = 2.0 if case["n"] <= 16384 else 1.5
        if native.get("ms_median") and "error" not in native:
            lines.append(_speed_line(case["name"], native, b, want))
        else:
            lines.append(f"- {case['name']}: native sample not measured "
                         f"({native.get('error', 'no binary').splitlines()[0][:100]})")
        if case["n"] >= 2097152:
            lines.append(_floor_line(case["name"], b, bw, 3, "the bandwidth floor"))
        lines += _fast_target_lines(case, native, bw)
    for row in sph_rows(data):
        if row[2] in SPH_SCHEMES and row[-1] != "-":
            ratio = float(row[-1].rstrip("x"))
            verdict = "met" if ratio <= 3 else f"missed by {ratio / 3:.2f}x"
            scheme = SPH_SCHEMES[row[2]]
            lines.append(f"- {row[0]}: SPH step ({scheme}) {ratio:.2f}x the DEM step per "
                         f"particle (nearest DEM size); target 3x: {verdict}")
    return lines


def _speed_line(label: str, native: dict, variant: dict, target: float) -> str:
    """The variant's throughput against the native sample's, and the target's verdict."""
    speed = native["ms_median"] / variant["ms_median"]
    verdict = "met" if speed >= target else f"missed by {target / speed:.2f}x"
    return (f"- {label}: {speed:.2f}x the native sample's throughput ({variant['variant']}); "
            f"target {target:g}x: {verdict}")


def _floor_line(label: str, variant: dict, bw: float, target: float, floor: str) -> str:
    """The variant's time over its bandwidth floor, and the target's verdict."""
    ratio = variant["ms_median"] / variant_floor_ms(variant, bw)
    verdict = "met" if ratio <= target else f"missed by {ratio / target:.2f}x"
    return f"- {label}: {ratio:.1f}x {floor}; target {target:g}x: {verdict}"


def _fast_target_lines(case: dict, native: dict, bw: float) -> list[str]:
    """Grid mode fast: at least 2x the native sample from 262144 particles, within 2x of
    the bandwidth floor from 2M."""
    f = best_variant(case, fast=True)
    if not f or case["n"] < 262144:
        return []
    out = []
    if native.get("ms_median") and "error" not in native:
        out.append(_speed_line(f"{case['name']} fast", native, f, 2.0))
    if case["n"] >= 2097152:
        out.append(_floor_line(f"{case['name']} fast", f, bw, 2, "its bandwidth floor"))
    return out


def render_markdown(data: dict) -> str:
    """The report; a failure in the rendering itself still gives a page (with the error)."""
    try:
        return _render_markdown(data)
    except Exception as exc:  # noqa: BLE001 - the JSON beside it has everything
        return ("# Performance\n\nThe report could not be rendered (" + error_text(exc) +
                ")\n\nThe numbers are in the JSON file beside this one.\n")


def _render_markdown(data: dict) -> str:
    meta, bw = data["meta"], data["bandwidth"]
    out = ["# Performance", "",
           "Written by `scripts/bench.py`; every number below comes from one run on one card.",
           "",
           f"- card: {meta.get('device', '?')}",
           f"- date: {meta.get('date', '?')}",
           f"- command: `{meta.get('command', '?')}`",
           (f"- commit: {meta.get('commit', '?')}; cupy {meta.get('cupy', '-')}, "
            f"CUDA runtime {meta.get('cuda_runtime', '-')}, backend {meta.get('backend', '?')}"),
           (f"- copy bandwidth: {bw['bandwidth'] / 1e9:.1f} GB/s, bytes read + written "
            f"({bw['method']}, {bw['bytes_copied'] / 2**30:.2f} GiB, median of {bw['repeats']})"),
           f"- native sample: {meta.get('native', 'not run')}",
           f"- budget: {meta.get('seconds', '?')} s, used {meta.get('elapsed_s', 0):.0f} s", "",
           "## Steps: ours against the native sample", "",
           ("ms per step: the median over the timed steps (CUDA events either side of each "
            "update, after 10 warm-up steps); floor: the bytes model over the copy bandwidth. "
            "The last column is our speed over the native sample's (its ms over ours), "
            "same card, same run, same number of steps from the same initial state."), "",
           markdown_table(["case", "N", "variant", "ms/step", "M particles/s", "floor ms",
                           "x floor", "native ms/step", "ours / native"], speed_rows(data)),
           ""]
    srows = sort_rows(data)
    if srows:
        sorts = [s for s, _ in SORT_VARIANTS]
        out += ["## Sorts: ours (radix, and onesweep: one kernel per digit, both over the key "
                "bits in use) against cupy's (Thrust)", "",
                markdown_table(["case", "N", "key bits", *(f"{s} sort ms" for s in sorts),
                                *(f"step ms, {s}" for s in sorts), "faster"], srows), ""]
    rows = sph_rows(data)
    if rows:
        out += ["## SPH dam break against DEM", "",
                ("symplectic: the scheme's variable step as SPHSystem runs it, one captured "
                 "CUDA graph per step with the time step computed on the device, the checks "
                 "read every few steps; symplectic-launches: the same launched kernel by "
                 "kernel; verlet: Verlet (one evaluation per step, the balanced preset's "
                 "scheme); symplectic-fast: grid mode fast; symplectic-fast-h: the same with "
                 "cells of half the support and 125 visited (stencil 2); "
                 "symplectic-fast-list: grid mode fast with a neighbour list and a skin of "
                 "0.1 of the support, rebuilt when a particle may have moved half the skin. "
                 "Older pages: "
                 "cfl-dt-kernel / cfl-dt-array read dt back each step. "
                 "Per particle against the DEM case nearest in N (its fastest variant)."), "",
                markdown_table(["case", "N", "variant", "ms/step", "M particles/s",
                                "ns per particle-step", "DEM ns per particle-step",
                                "SPH / DEM"], rows), ""]
    out += ["## Targets", ""] + (target_lines(data) or ["- nothing measured"]) + [""]
    out += ["## Kernels", "",
            ("Median ms per kernel over instrumented steps (each launch between two events, "
             "launch by launch even for the graph variants, so small cases include the "
             "host's launch gaps); bytes: what the kernel must move per step "
             "(particles/perf.py); floor: those bytes at the copy bandwidth. SPH kernels "
             "sum both evaluations of a step."), ""]
    for case in data["cases"]:
        out += [f"### {case_title(case)}", ""]
        if case.get("error"):
            out += ["Failed: `" + case["error"].splitlines()[0] + "`", ""]
        if case.get("variants"):
            out += [kernel_table(case, bw["bandwidth"]), ""]
            for v in case["variants"]:
                if "error" in v:
                    out.append(f"- {v['variant']}: {v['error'].splitlines()[0]}")
                elif v.get("options", {}).get("cuda_graph") and v.get("graph") != "captured":
                    out.append(f"- {v['variant']}: no graph ({v.get('graph')}): "
                               f"{v.get('backend', '')}")
                if v.get("finite") is False:
                    out.append(f"- {v['variant']}: NON-FINITE state after the timed steps")
        native = case.get("native")
        if native:
            same = native.get("init_checksum") == case.get("init_checksum")
            out.append(f"- native: `{native.get('command', '')}`; "
                       + (f"failed: {native['error'].splitlines()[0][:200]}" if "error" in native
                          else f"{native.get('steps')} steps, initial state "
                               f"{'the same as ours (checksum)' if same else 'DIFFERENT'}"))
        out.append("")
    out += ["## Memory", "",
            ("Bytes held per particle on the device: the arrays the system keeps (cells "
             "included), and cupy's pool growth from construction through the first steps."), "",
            markdown_table(["case", "variant", "B/particle held", "B/particle (pool)",
                            "model (system.py / sph.py)"], memory_rows(data)), "",
            "## The bytes model", "", "From `particles/perf.py`:", "", "```",
            perf.__doc__.strip(), "```", ""]
    return "\n".join(out)


def summary_lines(data: dict) -> list[str]:
    try:
        return _summary_lines(data)
    except Exception as exc:  # noqa: BLE001
        return ["== bench summary: could not be formed: " + error_text(exc)]


def _summary_lines(data: dict) -> list[str]:
    bw = data["bandwidth"]
    lines = [(f"== bench summary: {data['meta'].get('device', '?')}, copy "
              f"{bw['bandwidth'] / 1e9:.0f} GB/s, {data['meta'].get('elapsed_s', 0):.0f} s")]
    for case in data["cases"]:
        b = best_variant(case)
        if not b:
            err = case.get("error") or next((v.get("error") for v in case.get("variants", [])
                                             if v.get("error")), "?")
            lines.append(f"{case['name']:<9} FAILED {err.splitlines()[0][:100]}")
            continue
        native = case.get("native") or {}
        nm = native.get("ms_median") if "error" not in native else None
        fl = variant_floor_ms(b, bw["bandwidth"])
        text = (f"{case['name']:<9} N={case['n']:<9} best {b['variant']:<22} "
                f"{b['ms_median']:9.4f} ms  x{b['ms_median'] / fl:5.1f} floor")
        if nm:
            text += f"  native {nm:9.4f} ms  ours/native {nm / b['ms_median']:.2f}x"
        elif native:
            text += f"  native failed: {native.get('error', '').splitlines()[0][:60]}"
        lines.append(text)
    for row in sort_rows(data):
        k = len(SORT_VARIANTS)
        sorts = ", ".join(f"{s} {row[3 + i]} ms (step {row[3 + k + i]} ms)"
                          for i, (s, _) in enumerate(SORT_VARIANTS))
        lines.append(f"sort {row[0]}: {sorts}: {row[-1]} fastest")
    for row in sph_rows(data):
        lines.append(f"{row[0]} {row[2]}: {row[3]} ms/step, SPH/DEM per particle {row[7]}")
    return lines


def sph_steps_section(steps: dict) -> list[str]:
    """docs/figures/sph_steps_cuda.json as a section: the SPH dam break's ms per step at
    small N before and after a change, measured in one run on one card
    (scripts/bench_sph.py of each version; its ``commands`` say which)."""
    rows, by = [], {}
    for r in steps["rows"]:
        by.setdefault((r["resolution"], r["particles"]), {}).setdefault(r["label"], []).append(
            r["ms_per_step"])
    labels = steps["labels"]
    for (res, n), runs in sorted(by.items()):
        ms = [statistics.median(runs[lab]) if lab in runs else float("nan") for lab in labels]
        rows.append([f"{n:,}".replace(",", " "), str(res)] + [_f(v, 4) for v in ms] +
                    [_f(ms[0] / ms[-1], 2) + "x" if ms[-1] > 0 else "-"])
    out = ["## SPH steps at small N", "", steps["text"], "",
           markdown_table(["N", "resolution"] + [f"ms per step, {lab}" for lab in labels] +
                          [f"{labels[0]} / {labels[-1]}"], rows), ""]
    out += [f"- {lab}: `{cmd}`" for lab, cmd in steps["commands"].items()]
    out += [f"- {steps['card']}, {steps['date']}; the median of {steps['repeats']} runs of "
            f"{steps['steps']} steps each", ""]
    return out


LARGEST_SCENE_HEADING = "## The largest scene on one card"
BOUNDS = {"memory": "our memory check (MemoryError, before allocating)",
          "out of memory": "cupy's OutOfMemoryError (an allocation the check missed)",
          "grid": "the grid: 2^24 cells on one process",
          "error": "an error that is no bound (see below)",
          "time": "the time budget (the bracket is wider than asked)",
          "largest size tried": "nothing: the largest size allowed ran",
          "none": "nothing: no size ran"}


def _count(n) -> str:
    return "-" if n is None else f"{int(n):,}".replace(",", " ")


def _scene_text(model: str, r: dict) -> str:
    if model == "dem":
        return f"block, radius 1/{r['side']}, grid {r['grid']}^3"
    return f"dam break 2D, resolution {r['size']}" + (f", grid {r['grid'][0]}x{r['grid'][1]}"
                                                      if "grid" in r else "")


def largest_scene_section(data: dict) -> list[str]:
    """docs/figures/largest_scene.json (scripts/largest_scene.py) as a section."""
    meta = data["meta"]
    cap = meta.get("limit_gib")
    out = [LARGEST_SCENE_HEADING, "",
           (f"The largest particle count each model builds and steps ({meta['steps']} steps) on "
            f"one {'card' if meta['backend'] == 'cuda' else 'machine'}: the count doubled until "
            f"a size was refused, then bisected to within {100 * meta['tolerance']:.0f} %. "
            "Bytes per particle: the model's (what the memory check adds up, cells apart), "
            "cupy's pool in use after the steps over N (on the numpy backend NumPy's "
            "allocations, by tracemalloc) and the device memory taken over N (cudaMemGetInfo)."
            + (f" A cap of {cap:g} GiB faked the card's size." if cap else "")), "",
           f"- card: {meta.get('device', '?')}; backend {meta['backend']}",
           f"- date: {meta['date']}; commit {meta.get('commit', '?')}",
           f"- command: `{meta['command']}`", ""]
    rows, notes = [], []
    for model, res in data["models"].items():
        ok, bad = res.get("largest"), res.get("refused")
        rows.append([model, _scene_text(model, ok) if ok else "-",
                     _count(ok and ok["n"]), _count(bad and bad.get("n")),
                     BOUNDS.get(res["bound"], res["bound"]),
                     _count(ok and ok["model_bytes_per_particle"]),
                     _f(ok and ok.get("held_per_particle"), 1),
                     _f(ok and ok.get("device_per_particle"), 1)])
        if bad:
            notes.append(f"- {model}: refused at size {bad['size']}: {bad['error'][:240]}")
        free = (cap * 2 ** 30 if cap else meta.get("device_free_bytes")
                or meta.get("host_free_bytes"))
        if ok and res["bound"] not in ("memory", "out of memory") and free:
            cells = ok["num_cells"] * ok["model_bytes_per_cell"]
            fit = int((free - cells) // ok["model_bytes_per_particle"])
            notes.append(f"- {model}: memory alone would hold about {_count(fit)} particles "
                         f"({ok['model_bytes_per_particle']} B each in "
                         f"{free / 2**30:.1f} GiB free; projected from the model, not run)")
    out += [markdown_table(["model", "largest scene that ran", "N ran", "N refused",
                            "refused by", "B/particle, model", "B/particle, pool",
                            "B/particle, device"], rows), ""]
    return out + notes + [""]
