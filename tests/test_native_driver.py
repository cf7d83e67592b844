"""scripts/native: the native sample's driver prints what bench.py's parse_native reads, takes
the arguments run_native gives, and (where nvcc and the sample's sources are here) builds.

The printed lines come from the driver's own printf formats, read out of driver.cu and
filled with fresh values, so a format changed on one side only fails here."""
import os
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ROOT / "scripts" / "native"
sys.path.insert(0, str(ROOT / "scripts"))

import bench
import bench_report

C_SPEC = re.compile(r"%(?:\.(\d+))?(llu|ld|u|d|f|g|s)")


def printf_formats(source: str) -> list[str]:
    """Every printf format (adjacent string literals joined) that starts with "native"."""
    out = []
    for call in re.finditer(r"\bprintf\(((?:\s*\"(?:[^\"\\]|\\.)*\")+)", source):
        text = "".join(re.findall(r"\"((?:[^\"\\]|\\.)*)\"", call.group(1)))
        text = text.encode().decode("unicode_escape")
        if text.startswith("native"):
            out.append(text)
    return out


def fill(fmt: str, rng: random.Random) -> tuple[str, dict]:
    """The line printf would print for fresh values; the values by key."""
    values = {}

    def one(m):
        key = re.search(r"(\w+)=$", fmt[:m.start()]).group(1)
        kind = m.group(2)
        if kind == "s":
            v = f"Card_{rng.randrange(1000)}"
            text = v
        elif kind in ("f", "g"):
            v = rng.uniform(0.001, 20.0)
            text = f"%.{m.group(1) or 6}{kind}" % v
            v = float(text)
        else:  # llu: the checksums, past 2^53 at 16M particles
            v = rng.randrange(2 ** 60 if kind == "llu" else 2 ** 31)
            text = str(v)
        values[key] = v
        return text
    return C_SPEC.sub(one, fmt), values


@pytest.fixture(scope="module")
def formats():
    fmts = printf_formats((NATIVE / "driver.cu").read_text())
    assert {f.split()[0] for f in fmts} == {"native_init", "native", "native_kernels",
                                          "native_end"}
    return fmts


def test_parse_native_reads_every_line_the_driver_prints(formats):
    rng = random.Random(17)
    lines, expect, kernels = ["GPU Device 0: noise the sample's cudaInit prints"], {}, {}
    for fmt in formats:
        line, values = fill(fmt, rng)
        lines.append(line.rstrip("\n"))
        head = fmt.split()[0]
        if head == "native_kernels":
            kernels.update(values)
        elif head in ("native", "native_init"):
            expect.update(values)
    out = bench.parse_native("\n".join(lines))
    got_kernels = out.pop("kernels_ms")
    assert got_kernels == pytest.approx(kernels)
    assert out == pytest.approx(expect)
    assert isinstance(out["init_checksum"], int) and isinstance(out["steps"], int)
    # what bench.py and its report take from the lines
    for key in ("ms_median", "ms_mean", "steps", "init_checksum", "n", "grid", "radius"):
        assert key in out
    assert set(bench_report.NATIVE_LABEL) <= set(got_kernels)


def test_the_native_line_carries_the_initial_checksum_even_alone(formats):
    # bench.py compares it with ours; native_init comes first, native repeats it
    native = next(f for f in formats if f.split()[0] == "native")
    assert "init_checksum=%llu" in native


def test_the_cases_fit_the_driver_and_span_the_sample_box():
    source = (NATIVE / "driver.cu").read_text()
    max_n = eval(re.search(r"kMaxParticles = ([^;]+);", source).group(1).replace("L", ""))
    max_grid = int(re.search(r'parse_int\(argv\[2\], "GRID", 1, (\d+)\)', source).group(1))
    for case in bench.CASES + bench.TEST_CASES:
        if case.kind != "dem":
            continue
        assert 1 <= case.n <= max_n and case.grid <= max_grid, case.name
        assert case.grid & (case.grid - 1) == 0
        # the sample's cell is one diameter; the grid covers its box [-1, 1] exactly
        assert case.grid * 2 * case.radius == 2.0, case.name
        assert float(repr(case.radius)) == case.radius  # run_native passes repr(radius)


def test_our_parameters_are_the_sample_constructors():
    """SimParams.defaults against the m_params lines of the sample's particleSystem.cpp
    (its radius replaced by the driver's, as HeadlessParticleSystem does)."""
    import numpy as np

    from particles.params import SimParams
    samples = _samples_dir()
    if samples is None:
        pytest.skip("no cuda-samples checkout (CUDA_SAMPLES_DIR)")
    cpp = next(samples.glob("Samples/*/particles/particleSystem.cpp")).read_text()
    ctor = cpp[cpp.index("ParticleSystem::ParticleSystem"):cpp.index("_initialize(numParticles)")]
    f = np.float32
    radius = 1 / 128
    ours = SimParams.defaults(2 ** 21, (128, 128, 128), radius)
    seen = set()
    for name, value in re.findall(r"m_params\.(\w+)\s*=\s*([^;]+);", ctor):
        if name in ("gridSize", "numCells", "numBodies", "particleRadius"):
            continue  # the case's, not the constructor's
        if name == "cellSize":  # one diameter
            want = np.full(3, f(radius) * f(2), dtype=f)
        elif value.startswith("make_float3"):
            want = np.array([float(v.rstrip("f")) for v in
                             re.findall(r"[-\d.]+f?", value[len("make_float3"):])], dtype=f)
        else:
            want = f(float(value.rstrip("f")))
        got = getattr(ours, name)
        got = got.as_array() if hasattr(got, "as_array") else f(got)
        assert np.array_equal(got, want), name
        seen.add(name)
    assert {"colliderPos", "colliderRadius", "worldOrigin", "spring", "damping", "shear",
            "attraction", "boundaryDamping", "gravity", "globalDamping"} <= seen


def _samples_dir():
    """The cuda-samples checkout CUDA_SAMPLES_DIR names, where it holds the sample."""
    path = os.environ.get("CUDA_SAMPLES_DIR")
    if path and (Path(path) / "Common" / "helper_math.h").exists():
        return Path(path)
    return None


@pytest.mark.skipif(shutil.which("nvcc") is None, reason="no nvcc")
def test_build_sh_compiles_and_links_the_driver(tmp_path):
    samples = _samples_dir()
    if samples is None:
        pytest.skip("no cuda-samples checkout (CUDA_SAMPLES_DIR)")
    result = subprocess.run(["bash", str(NATIVE / "build.sh"), str(samples), str(tmp_path)],
                            capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    binary = tmp_path / "particles_native"
    assert os.access(binary, os.X_OK)
    assert (tmp_path / "SOURCE_COMMIT").read_text().strip()
    # the arguments are checked before any device is touched: one line, exit 2
    bad = subprocess.run([str(binary), "16384", "48", "0.015625"], capture_output=True,
                         text=True, timeout=30, check=False)
    assert bad.returncode == 2 and "GRID must be a power of two" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_build_sh_refuses_a_folder_without_the_sample(tmp_path):
    result = subprocess.run(["bash", str(NATIVE / "build.sh"), str(tmp_path), str(tmp_path / "o")],
                            capture_output=True, text=True, timeout=30, check=False,
                            env=dict(os.environ, NVCC=sys.executable))
    assert result.returncode == 2
    assert "no Samples/ folder" in result.stderr and len(result.stderr.strip().splitlines()) == 1
