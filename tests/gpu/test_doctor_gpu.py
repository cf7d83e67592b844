"""`particles doctor` on a GPU machine: the GPU, its memory and the CUDA versions as cupy
reads them, and the cuda backend among what the machine can run."""
import pytest

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles.doctor import format_report, report  # noqa: E402


def test_doctor_names_the_gpu_and_the_cuda_versions():
    sections, can = report()
    lines = {line.name: line for _title, rows in sections for line in rows}
    props = cp.cuda.runtime.getDeviceProperties(0)
    name = props["name"].decode() if isinstance(props["name"], bytes) else str(props["name"])
    gpu = lines["GPU 0"]
    assert gpu.ok and name in gpu.text
    assert f"{props['totalGlobalMem'] / 2**30:.1f} GiB" in gpu.text
    runtime = cp.cuda.runtime.runtimeGetVersion()
    assert lines["CUDA runtime"].text == f"{runtime // 1000}.{runtime % 1000 // 10}"
    driver = cp.cuda.runtime.driverGetVersion()
    assert lines["CUDA driver"].ok
    assert f"CUDA {driver // 1000}.{driver % 1000 // 10}" in lines["CUDA driver"].text
    assert lines["cupy"].ok and lines["cupy"].text == cp.__version__
    assert any("cuda backend" in c for c in can)
    print(format_report(sections, can))
