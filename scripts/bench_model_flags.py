"""What the model flags save: kernel times with a term compiled in and left out (GPU).

Run on a GPU machine from the repository root:

    python3 scripts/bench_model_flags.py [--steps 500] [--rounds 5] [--out docs/MODEL_FLAGS.md]

Three measurements, each a median over ``rounds`` alternating runs (so clock
drift hits every build alike), each run a fresh system stepped ``steps``
times after a warm-up, timed with CUDA events:

1. DEM default scene, whole step: the module with the SPH kernels compiled in
   but unused (no flags) against the scene's own build (PARTICLES_SPH=0: no
   SPH code at all), and, where git is there, the kernels of a commit before
   SPH (``--baseline-ref``, extracted with ``git show``). Pass: within 2 %.
2. DEM collideD with the collider term compiled in and left out (the
   sphere-drop scene has no collider).
3. SPH: the kernels of a dynamic scene without viscosity (the hydrostatic tank with
   alpha = 0, about 100 000 particles): no flags, its flags with viscosity in, its flags.

Writes a Markdown table with the card, the date and the command to ``--out``
and the raw numbers next to it as JSON.
"""
from __future__ import annotations

import argparse
import datetime
import json
import shlex
import statistics
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cupy as cp

from particles.backends.cuda import CudaBackend, RadixSorter, device_name
from particles.cli import time_updates
from particles.params import SimParams
from particles.scene import load_scene

DEM_CALLS = ("integrate_system", "calc_hash", "sort_particles",
             "reorder_data_and_find_cell_start", "collide")
SPH_CALLS = ("sph_reorder", "sph_density", "sph_eos", "sph_wall_pressure", "sph_forces",
             "sph_predictor", "sph_corrector")


def kernel_dir_at(ref: str, into: Path) -> Path:
    """kernels/ as it was at git ``ref``."""
    names = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", f"{ref}:kernels"],
                           check=True, capture_output=True, text=True).stdout.split()
    into.mkdir(parents=True, exist_ok=True)
    for name in names:
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{ref}:kernels/{name}"],
                              check=True, capture_output=True, text=True).stdout
        (into / name).write_text(_probe_on_a_local(text))
    return into


def _probe_on_a_local(text: str) -> str:
    """An old layout probe measured offsets inside the __constant__ cudaParams, which NVRTC
    13.0 cannot compile ("constant expressions are not supported"); the same offsets within
    a local SimParams, as today's probe does."""
    return text.replace("const char *base = (const char *)&cudaParams;",
                        "SimParams layout;\n    const char *base = (const char *)&layout;") \
        .replace("(const char *)&cudaParams.name", "(const char *)&layout.name")


class Timer:
    """CUDA events around each named backend call; totals in ms per step."""

    def __init__(self, backend, calls):
        self.events = []
        for name in calls:
            if not hasattr(backend, name):
                continue
            original = getattr(backend, name)

            def wrapped(*args, _f=original, _name=name, **kw):
                start, stop = cp.cuda.Event(), cp.cuda.Event()
                start.record()
                out = _f(*args, **kw)
                stop.record()
                self.events.append((_name, start, stop))
                return out
            setattr(backend, name, wrapped)

    def per_step(self, steps: int) -> dict[str, float]:
        cp.cuda.get_current_stream().synchronize()
        totals = defaultdict(float)
        for name, start, stop in self.events:
            totals[name] += cp.cuda.get_elapsed_time(start, stop)
        self.events.clear()
        return {k: v / steps for k, v in totals.items()}


def dem_system(scene, defines=None, kernel_dir=None, params_bytes=None):
    system = scene.create_model("cuda", cuda_graph=False)  # each launch timed
    # the sample's five launches for every build: the pre-SPH kernels have no integrateAndHashD
    system.fuse_integrate_hash = False
    if defines is not None or kernel_dir is not None:  # the same state, another module
        backend = CudaBackend(defines if defines is not None else scene.model_flags(),
                              kernel_dir=kernel_dir, params_bytes=params_bytes)
        if kernel_dir is None:
            backend.prepare_sort(system.num_particles, system.key_bits)
        else:  # an older kernels/: its radix kernels take other arguments; sort with today's
            backend.sorter = RadixSorter(CudaBackend({}).kernel, system.num_particles,
                                         system.key_bits)
        system.replace_backend(backend)
    return system


def time_dem(make, steps: int, dt: float, per_kernel: bool) -> dict[str, float]:
    system = make()
    if not per_kernel:  # the bench command's timing: CUDA events after a warm-up, in seconds
        return {"step": time_updates(system, steps, dt) * 1e3}
    for _ in range(10):
        system.update(dt)
    system.synchronize()
    timer = Timer(system.backend, DEM_CALLS)
    for _ in range(steps):
        system.update(dt)
    return timer.per_step(steps)


def median_of(builds: dict, rounds: int, run) -> dict[str, dict[str, float]]:
    samples = {name: defaultdict(list) for name in builds}
    for _ in range(rounds):
        for name, make in builds.items():
            for key, value in run(make).items():
                samples[name][key].append(value)
    return {name: {k: statistics.median(v) for k, v in s.items()} for name, s in samples.items()}


def sph_measurement(steps: int, rounds: int, resolution: int = 300):
    """A dynamic SPH scene without viscosity (the hydrostatic tank with alpha = 0; walls and
    delta-SPH on; about 100 000 particles): kernel times with every choice at run time (no
    flags), with the scene's flags but the viscosity term compiled in, and with the scene's
    flags (no viscosity code)."""
    try:
        from particles.models import sph as sph_module
        from particles.scene import cases
        scene = cases.hydrostatic(resolution).replace(visc_alpha=0.0)
        flags = sph_module.model_flags(scene)
    except Exception as exc:  # noqa: BLE001 - no SPH in this build
        return None, f"SPH not measured: {exc}"

    def make(defines):
        return lambda: sph_module.SPHSystem(scene, "cuda", defines=defines, check_every=0,
                                            cuda_graph=False)  # each launch timed

    def run(build):
        system = build()
        for _ in range(3):
            system.step()
        system.backend.synchronize()
        timer = Timer(system.backend, SPH_CALLS)
        for _ in range(steps):
            system.step()
        return timer.per_step(steps)

    builds = {"no flags (all choices at run time, every term in)": make(None),
              "scene flags, viscosity compiled in (alpha = 0)":
                  make(dict(flags, PARTICLES_SPH_VISCOSITY=1)),
              "scene flags (" + ", ".join(f"{k[10:]}={v}" for k, v in sorted(flags.items())
                                          if k.startswith("PARTICLES_SPH")) + ")": make(flags)}
    n = make(flags)().n
    return median_of(builds, rounds, run), (f"scene hydrostatic at resolution {resolution}, "
                                            f"visc_alpha = 0 ({n} particles), {steps} steps")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--baseline-ref", default="fc51399",
                        help="a commit whose kernels/ has no SPH code (default: main before SPH)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "MODEL_FLAGS.md"))
    args = parser.parse_args()
    command = "python3 scripts/bench_model_flags.py " + shlex.join(sys.argv[1:])
    card = device_name()
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")

    default = load_scene("default")
    builds = {
        "SPH compiled in, unused (no flags)": lambda: dem_system(default, defines={}),
        "the scene's flags (PARTICLES_SPH=0: no SPH code)": lambda: dem_system(default),
    }
    tmp = tempfile.TemporaryDirectory()
    try:
        base_dir = kernel_dir_at(args.baseline_ref, Path(tmp.name) / "kernels")
        # the baseline's SimParams is the sample's 16 fields: the prefix of ours
        names = [n for n, _ in SimParams._fields_]
        old_bytes = getattr(SimParams, names[names.index("boundaryDamping")]).offset + 4
        label = f"kernels of {args.baseline_ref} (before SPH; sorted by today's radix kernels)"
        builds[label] = lambda: dem_system(default, defines={}, kernel_dir=base_dir,
                                           params_bytes=old_bytes)
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        print(f"no baseline from git ({exc}); comparing the two builds of this tree",
              file=sys.stderr)
    whole = median_of(builds, args.rounds,
                      lambda make: time_dem(make, args.steps, 0.5, per_kernel=False))
    kernels = median_of(builds, args.rounds,
                        lambda make: time_dem(make, args.steps, 0.5, per_kernel=True))
    tmp.cleanup()

    drop = load_scene("sphere-drop")
    collider = median_of({
        "collider compiled in (radius 0)": lambda: dem_system(
            drop, defines=dict(drop.model_flags(), PARTICLES_COLLIDER=1)),
        "collider left out (scene's flags)": lambda: dem_system(drop),
    }, args.rounds, lambda make: time_dem(make, args.steps, 0.5, per_kernel=True))
    sph, sph_note = sph_measurement(max(20, args.steps // 10), args.rounds)

    names = list(whole)
    off, none = whole[names[0]]["step"], whole[names[1]]["step"]
    ratio = off / none
    lines = [
        "# What the model flags save",
        "",
        f"Card: {card}; date: {date}; command: `{command}`",
        (f"(medians of {args.rounds} alternating runs of {args.steps} steps after 10 warm-up "
         f"steps, CUDA events)."),
        "",
        "## DEM default scene: SPH compiled in but off, against no SPH code at all",
        "",
        "| build | ms per step | " + " | ".join(DEM_CALLS) + " |",
        "|---|---|" + "---|" * len(DEM_CALLS),
    ]
    for name in names:
        k = kernels[name]
        lines.append(f"| {name} | {whole[name]['step']:.4f} | "
                     + " | ".join(f"{k.get(c, 0):.4f}" for c in DEM_CALLS) + " |")
    lines += ["", (f"SPH off / no SPH code: {ratio:.4f} ({100 * (ratio - 1):+.2f} %); "
                   f"{'within' if abs(ratio - 1) <= 0.02 else 'NOT within'} 2 %."), "",
              "## DEM collideD with the collider term in and out (sphere-drop scene)", "",
              "| build | collideD ms | whole step ms (sum of the calls) |", "|---|---|---|"]
    for name, k in collider.items():
        lines.append(f"| {name} | {k['collide']:.4f} | {sum(k.values()):.4f} |")
    lines += ["", "## SPH: a scene without viscosity", ""]
    if sph is None:
        lines.append(sph_note)
    else:
        lines += [sph_note, "", "| build | " + " | ".join(SPH_CALLS) + " |",
                  "|---|" + "---|" * len(SPH_CALLS)]
        for name, k in sph.items():
            lines.append(f"| {name} | " + " | ".join(f"{k.get(c, 0):.4f}" for c in SPH_CALLS)
                         + " |")
        lines.append("")
        lines.append("(ms per step; each step evaluates the forces twice: predictor and "
                     "corrector)")
    text = "\n".join(lines) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps(
        {"card": card, "date": date, "command": command, "dem_step": whole,
         "dem_kernels": kernels, "collider": collider, "sph": sph}, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
