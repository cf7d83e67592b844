"""The pair kernels' launch shape and loads, measured on one state (issue 7's collide).

    python3 scripts/collide_study.py --out collide_study.txt

For DEM sizes (the sample's reset("grid"), stepped as the bench does) and the SPH dam
break, times collideD / collideSPHD on the state left by the last step (CUDA events, the
median of repeats) for launch blocks of 64, 128 and 256 threads, and with the pointer
arguments of the pair kernels marked __restrict__ (a copy of kernels/ compiled alongside:
the loads may then go through the read-only data cache). Each variant's output is
compared with the plain kernel's to the bit. Prints one table; GPU only.
"""
from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

try:  # GPU only; without cupy (CI) the module still gives restrict_copy to its test
    import cupy as cp

    from particles import sph
    from particles.backends.cuda import CudaBackend
    from particles.system import ParticleSystem, grid_positions
except ImportError:  # pragma: no cover - machines without cupy
    cp = None

DEM_CASES = {262144: (64, 1 / 64), 2097152: (128, 1 / 128), 16777216: (256, 1 / 256)}
BLOCKS = (64, 128, 256)


def restrict_copy(dst: Path) -> Path:
    """kernels/ with every const pointer argument of the pair kernels __restrict__."""
    shutil.copytree(ROOT / "kernels", dst)
    for name, pattern in (("particles_kernel_impl.cuh", r"const (float4|uint) \*(?=old|cell|grid)"),
                          ("sph_kernel_impl.cuh", r"const (real4|real|uint) \*(?=sorted|cell|grid)")):
        path = dst / name
        text, count = re.subn(pattern, lambda m: m.group(0) + "__restrict__ ", path.read_text())
        assert count > 5, (name, count)
        path.write_text(text)
    return dst


def timed(launch, repeats: int) -> float:
    launch()
    cp.cuda.Device().synchronize()
    ms = []
    for _ in range(repeats):
        a, b = cp.cuda.Event(), cp.cuda.Event()
        a.record()
        launch()
        b.record()
        b.synchronize()
        ms.append(cp.cuda.get_elapsed_time(a, b))
    return float(np.median(ms))


def dem_case(n: int, steps: int, variants: dict, repeats: int) -> list[str]:
    grid, radius = DEM_CASES[n]
    ps = ParticleSystem(n, grid, backend="cuda", particle_radius=radius,
                        fuse_integrate_hash=True, sort="cupy")
    ps.set_array("position", grid_positions(n, radius))
    ps.set_array("velocity", np.zeros((n, 4), np.float32))
    for _ in range(steps):
        ps.update(0.5)
    cp.cuda.Device().synchronize()
    index = ps.backend.sorter.alt_values  # the cupy sort's sorted indices
    args = (ps._sorted_pos, ps._sorted_vel, index, ps._cell_start, ps._cell_end, np.uint32(n))
    rows, base = [], None
    for label, backend in variants.items():
        backend.set_parameters(ps.params)
        for block in BLOCKS:
            out = cp.full((n, 4), np.nan, np.float32)
            f = backend.module.get_function("collideD")
            ms = timed(lambda: f(((n + block - 1) // block,), (block,), (out,) + args), repeats)
            bits = out.view(cp.uint32)
            if base is None:
                base = bits.copy()
            same = bool((bits == base).all())
            rows.append(f"| dem {n} (grid {grid}, {steps} steps, max {ps.dump_grid()} per cell) "
                        f"| collideD | {label} | {block} | {ms:.4f} | {same} |")
    return rows


def sph_case(resolution: int, steps: int, variants: dict, repeats: int) -> list[str]:
    s = sph.SPHSystem(sph.dambreak(resolution), backend="cuda", check_every=0)
    for _ in range(steps):
        s.step()
    cp.cuda.Device().synchronize()
    n = s.n
    args = (s.sorted_pos, s.sorted_vel, s.sorted_rho, s.sorted_press, s.sorted_mass,
            s.sorted_type, s._sorted_index, s.cell_start, s.cell_end, np.uint32(n))
    rows, base = [], None
    for label, kernel_dir in variants.items():
        backend = CudaBackend(s._backend.defines, kernel_dir=kernel_dir)
        backend.set_parameters(s.params)
        f = backend.module.get_function("collideSPHD")
        for block in BLOCKS:
            acc, drho = cp.full((n, 4), np.nan, s.real), cp.full(n, np.nan, s.real)
            ms = timed(lambda: f(((n + block - 1) // block,), (block,), (acc, drho) + args),
                       repeats)
            bits = cp.concatenate([acc.ravel(), drho]).view(cp.uint32)
            if base is None:
                base = bits.copy()
            rows.append(f"| sph dam break {resolution} (N = {n}, {steps} steps) | collideSPHD "
                        f"| {label} | {block} | {ms:.4f} | {bool((bits == base).all())} |")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="2097152,16777216")
    ap.add_argument("--steps", type=int, default=210)
    ap.add_argument("--sph", type=int, default=707, help="dam-break resolution (0: none)")
    ap.add_argument("--sph-steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    restricted = restrict_copy(tmp / "kernels")
    lines = [f"card: {cp.cuda.runtime.getDeviceProperties(0)['name'].decode()}",
             "| case | kernel | loads | block | ms (median) | same bits as plain, block 64 |",
             "| --- | --- | --- | ---: | ---: | --- |"]
    for n in [int(v) for v in args.sizes.split(",") if v]:
        variants = {"plain": CudaBackend(), "__restrict__": CudaBackend(kernel_dir=restricted)}
        lines += dem_case(n, args.steps, variants, args.repeats)
        print("\n".join(lines[-6:]), flush=True)
    if args.sph:
        lines += sph_case(args.sph, args.sph_steps, {"plain": None, "__restrict__": restricted},
                          args.repeats)
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
