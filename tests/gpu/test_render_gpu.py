"""On the GPU: the CUDA-OpenGL interop path, and EGL against OSMesa.

Each picture is made by ``particles snapshot`` in its own process, because a
process binds PyOpenGL to one platform (EGL or OSMesa). On a GPU machine:

    python3 -m pytest -q -rs -m gpu tests/gpu/test_render_gpu.py

With PARTICLES_GPU_IMAGES=DIR the pictures are also copied to DIR to look at.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.imagediff import compare

pytestmark = pytest.mark.gpu


def _gpu_reason() -> str | None:
    try:
        import OpenGL  # noqa: F401
        import PIL  # noqa: F401
    except ImportError as exc:
        return f"needs PyOpenGL and Pillow: {exc}"
    from particles.backends import cuda_status
    usable, reason = cuda_status()
    if not usable:
        return f"needs the cuda backend: {reason}"
    from particles.render.context import nvidia_egl_status
    usable, reason = nvidia_egl_status()
    if not usable:
        return f"needs EGL on the NVIDIA GPU: {reason}"
    return None


@pytest.fixture(scope="module", autouse=True)
def gpu_with_egl():
    reason = _gpu_reason()
    if reason:
        pytest.skip(reason)


def snapshot(tmp_path, name: str, *args: str):
    from particles.render.snapshot import load_png
    out = tmp_path / f"{name}.png"
    result = subprocess.run([sys.executable, "-m", "particles", "snapshot", "default",
                             "--out", str(out), *args], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    keep = os.environ.get("PARTICLES_GPU_IMAGES")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(out, Path(keep) / out.name)
    return load_png(out), result.stdout


def test_interop_draws_the_same_image_as_the_copy_path(tmp_path):
    common = ("--backend", "cuda", "--gl", "egl", "--steps", "100")
    shared, shared_log = snapshot(tmp_path, "interop", *common, "--interop", "on")
    copied, copied_log = snapshot(tmp_path, "copy", *common, "--interop", "off")
    assert "positions by interop" in shared_log and "NVIDIA" in shared_log, shared_log
    assert "positions by copy" in copied_log, copied_log
    # the same kernels on the same start give the same floats, so the same pixels
    assert (shared == copied).all(), compare(shared, copied)


def test_egl_snapshot_matches_osmesa_within_tolerance(tmp_path):
    import ctypes.util
    if ctypes.util.find_library("OSMesa") is None:
        pytest.skip("no libOSMesa on this machine; the golden-image test below compares "
                    "EGL with the OSMesa picture made on the CPU machine")
    common = ("--backend", "numpy", "--steps", "20")
    on_gpu, gpu_log = snapshot(tmp_path, "egl", *common, "--gl", "egl")
    in_software, _ = snapshot(tmp_path, "osmesa", *common, "--gl", "osmesa")
    assert "NVIDIA" in gpu_log, gpu_log
    difference = compare(on_gpu, in_software)
    assert difference.within_tolerance, str(difference)


def test_egl_default_scene_matches_the_golden_image(tmp_path):
    from particles.render.snapshot import load_png
    image, log = snapshot(tmp_path, "golden", "--backend", "numpy", "--gl", "egl")
    golden = load_png(Path(__file__).parents[1] / "golden" / "default_step0.png")
    difference = compare(image, golden)
    assert difference.within_tolerance, f"{log}: {difference}"
