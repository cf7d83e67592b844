"""Time SPH steps of a scene: ms per step, steps per second and particle-steps per second.

    python3 scripts/bench_sph.py --scene dambreak --resolution 100 --steps 200 --backend cuda

The steps run as a user's run does (``advance``: on the GPU one captured graph per step,
the time step on the device, the record read every few steps), after 10 steps of warm-up,
timed by the host clock with the device synchronised at both ends. Prints one line per
resolution with the device, so that the resolution of a validation can be chosen to fit a
time budget (steps of a full run: printed too).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from particles.models import sph
from particles.scene import cases


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scene", choices=("hydrostatic", "dambreak", "dambreak-slab"),
                    default="dambreak")
    ap.add_argument("--resolution", type=int, action="append")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--integrator", choices=sph.INTEGRATORS, default=None,
                    help="the scene's integrator (default: the scene's own)")
    ap.add_argument("--json", metavar="FILE", help="also write the lines as JSON (a list)")
    args = ap.parse_args(argv)
    rows = []
    for res in args.resolution or [20]:
        try:
            scene = cases.SCENES[args.scene](res)
            if args.integrator:
                scene = scene.replace(integrator=args.integrator)
            s = sph.SPHSystem(scene, backend=args.backend)
        except (MemoryError, ValueError) as exc:  # too big for this machine: say so, go on
            print(f"{args.scene} res {res}: skipped ({exc})", flush=True)
            continue
        s.advance(10)
        t_sim0 = s.time  # a read of the clock: the device has caught up
        t0 = time.perf_counter()
        s.advance(args.steps)
        s.backend.synchronize()
        wall = time.perf_counter() - t0
        dt = (s.time - t_sim0) / args.steps
        full = math.ceil(scene.t_end / dt)
        print(f"{args.scene} res {res}: {s.n} particles, {1e3 * wall / args.steps:.4f} ms per "
              f"step, {args.steps / wall:.1f} steps/s, "
              f"{s.n * args.steps / wall / 1e6:.2f} Mparticle-steps/s, dt {dt:.3g} s, "
              f"full run ~{full} steps ~{full / (args.steps / wall):.0f} s  [{s.backend_note}]",
              flush=True)
        rows.append({"scene": args.scene, "resolution": res, "integrator": scene.integrator,
                     "particles": s.n, "ms_per_step": 1e3 * wall / args.steps,
                     "steps_per_s": args.steps / wall, "dt": dt,
                     "full_steps": full, "full_run_s": full / (args.steps / wall),
                     "backend": s.backend_note})
        del s
        if args.json:  # after every resolution, so a run cut short leaves what it measured
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
