"""Dam-break front against Koshizuka & Oka for variants of the model (CPU or GPU).

    python3 scripts/dambreak_study.py --resolution 20 --length 0.146 --laminar 1e-6 \
        --no-slip --alpha 0.1 --json out.json

Each run prints the front at the K&O times and the worst error; ``--snapshot T``
saves the fluid positions nearest to T (npz) to look at the tip.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from particles import validation


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolution", type=int, default=20)
    ap.add_argument("--length", type=float, default=1.0)
    ap.add_argument("--alpha", type=float, default=None)
    ap.add_argument("--laminar", type=float, default=None, help="kinematic viscosity (m^2/s)")
    ap.add_argument("--no-slip", action="store_true")
    ap.add_argument("--delta", type=float, default=None)
    ap.add_argument("--coef-sound", type=float, default=None)
    ap.add_argument("--integrator", default=None)
    ap.add_argument("--backend", default="numpy")
    ap.add_argument("--snapshot", type=float, action="append", default=[])
    ap.add_argument("--prefix", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    changes = {}
    if args.alpha is not None:
        changes["visc_alpha"] = args.alpha
    if args.laminar is not None:
        changes["laminar_nu"] = args.laminar
    if args.no_slip:
        changes["wall_no_slip"] = True
    if args.delta is not None:
        changes["delta_sph"] = args.delta
    if args.coef_sound is not None:
        changes["coef_sound"] = args.coef_sound
    if args.integrator is not None:
        changes["integrator"] = args.integrator
    t0 = time.perf_counter()
    r = validation.validate_dambreak(args.resolution, backend=args.backend, length=args.length,
                                     changes=changes, snapshots=args.snapshot)
    r["wall_seconds"] = time.perf_counter() - t0
    r["changes"] = changes
    print(json.dumps(changes), f"L = {args.length}")
    print(validation.dambreak_text(r))
    print(f"({r['wall_seconds']:.1f} s)")
    if args.prefix:
        for k, snap in enumerate(r.pop("snapshots", [])):
            np.savez(f"{args.prefix}_{k}.npz", **snap)
    r.pop("snapshots", None)
    if args.json:
        validation.write_json(r, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
