"""radixSortBlockD (kernels/radixsort_block.cuh) compiled for the host with every CUDA
thread a std::thread and its barriers and shuffles real (tests/emulation/emu_block.cpp), against
NumPy's stable argsort: a check of the kernel's logic without a GPU (needs g++ with C++20).
The GPU test is tests/gpu/test_cuda_backend.py's."""
from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
POISON = 0xDEADBEEF

pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")


@pytest.fixture(scope="module")
def emu(tmp_path_factory):
    out = tmp_path_factory.mktemp("emu_block") / "emu_block.so"
    subprocess.run(["g++", "-std=c++20", "-O2", "-pthread", "-shared", "-fPIC", "-w",
                    f"-I{ROOT}", str(HERE / "emu_block.cpp"), "-o", str(out)],
                   check=True)
    return ctypes.CDLL(str(out))


def _sort(emu, keys, values, key_bits):
    n = len(keys)
    bufs = [keys.copy(), values.copy(), np.full(n, POISON, np.uint32),
            np.full(n, POISON, np.uint32)]
    ptr = [ctypes.c_void_p(b.ctypes.data) for b in bufs]
    emu.emuRadixSortBlock(*ptr, ctypes.c_uint(n), ctypes.c_uint(key_bits))
    passes = math.ceil(key_bits / emu.emuRadixBlockDigitBits())
    return (bufs[2], bufs[3]) if passes % 2 else (bufs[0], bufs[1])


@pytest.mark.parametrize("n, key_bits", [(1, 3), (2, 9), (1000, 18), (1023, 4), (1025, 24),
                                         (5000, 21), (16383, 18), (16384, 18)])
def test_the_block_sort_equals_numpy_stable_argsort(emu, n, key_bits):
    rng = np.random.default_rng()  # fresh inputs every run
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint32)
    keys[: n // 3] = rng.integers(0, min(16, 2 ** key_bits), n // 3, dtype=np.uint32)  # runs
    values = rng.permutation(n).astype(np.uint32)
    out_keys, out_values = _sort(emu, keys, values, key_bits)
    order = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(out_keys, keys[order])
    np.testing.assert_array_equal(out_values, values[order])


def test_the_host_constants_are_the_headers(emu):
    """particles/backends/radix_plan.py plans what radixsort_block.cuh does."""
    import re

    from particles.backends import radix_plan
    text = (ROOT / "kernels" / "radixsort_block.cuh").read_text()
    threads = int(re.search(r"#define RADIX_BLOCK_THREADS (\d+)", text).group(1))
    assert radix_plan.RADIX_BLOCK_THREADS == threads
    assert radix_plan.RADIX_BLOCK_MAX_KEYS == emu.emuRadixBlockMaxKeys()
    assert radix_plan.RADIX_BLOCK_DIGIT_BITS == emu.emuRadixBlockDigitBits()
    assert [radix_plan.block_passes(b) for b in (0, 1, 4, 5, 18, 24)] == [0, 1, 1, 2, 5, 6]
