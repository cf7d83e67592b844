"""The one-sweep radix sort (kernels/onesweep.cuh) compiled for the host
(tests/emulation/emu_onesweep.cpp: every CUDA thread a fiber, resumed in a shuffled order
at each barrier; its barriers, shuffles and matches real), launched in the order
OnesweepSorter launches it (the plan of particles/backends/radix_plan.py), against NumPy's
stable argsort and the kernels' twins (particles/backends/reference/onesweep.py):
histograms, digit starts and every tile's status words. Blocks run in launch order, in a
shuffled order, and on three emulated multiprocessors at once (each a copy of the library,
with its own shared memory), where a tile's look-back meets predecessors that are still
running. The last pass fused with the reorder's gather (onesweepReorderPass<I>D) and the
cells found after it (findCellStartD) against their twin, the sort then
reorderDataAndFindCellStartD's arrays (particles/backends/reference/grid.py). A check of the
kernels' logic without a GPU (needs g++ with C++20); the GPU test is
tests/gpu/test_onesweep_gpu.py."""
from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

from particles.backends import radix_plan
from particles.backends.radix_plan import ONESWEEP_THREADS, onesweep_plan
from particles.backends.reference.grid import find_cell_ranges
from particles.backends.reference.onesweep import onesweep_sort

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
POISON = 0xDEADBEEF
U = ctypes.c_uint

pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")


@pytest.fixture(scope="module")
def sms(tmp_path_factory):
    """Three loads of the emulation: three multiprocessors, each its own shared memory."""
    d = tmp_path_factory.mktemp("emu_onesweep")
    built = d / "emu_onesweep.so"
    # -fno-gnu-unique, -Bsymbolic: each copy keeps its own statics (a template's static
    # locals are otherwise one object for the whole process)
    subprocess.run(["g++", "-std=c++20", "-O2", "-pthread", "-shared", "-fPIC", "-w",
                    "-fno-gnu-unique", "-Wl,-Bsymbolic", f"-I{ROOT}",
                    str(HERE / "emu_onesweep.cpp"), "-o", str(built)], check=True)
    out = []
    for k in range(3):  # a path of its own, so that the loader maps a copy of its own
        copy = d / f"emu_onesweep_sm{k}.so"
        shutil.copy(built, copy)
        lib = ctypes.CDLL(str(copy))
        lib.emuWaits.restype = ctypes.c_ulong
        lib.emuConstant.restype = ctypes.c_uint
        out.append(lib)
    seed(out, stall=0)
    return out


def seed(libs, stall: int) -> None:
    """A fresh order of each block's threads; ``stall``: per mille of barrier rounds at
    which a multiprocessor sleeps (20 ms), so that tiles overtake their predecessors."""
    for lib in libs:
        lib.emuSeed(ctypes.c_ulong(int(np.random.default_rng().integers(1, 2 ** 63))),
                    ctypes.c_uint(stall))


def ptr(a: np.ndarray, offset: int = 0):
    return ctypes.c_void_p(a.ctypes.data + 4 * offset)


def launch(libs, name: str, grid: int, order: str, rng, *args, lead=()) -> list:
    """One kernel launch of ``grid`` blocks on ``libs`` (multiprocessors), blocks taken from
    one queue in ``order``: "launch" (0, 1, ...) or "shuffled". Returns each call's result."""
    queue = np.zeros(1, np.uint32)
    blocks = np.arange(grid, dtype=np.uint32)
    if order == "shuffled":
        blocks = rng.permutation(blocks).astype(np.uint32)
    call = [*lead, U(grid), ptr(queue), ptr(blocks), *args]
    results = []
    threads = [threading.Thread(target=lambda lib=lib: results.append(getattr(lib, name)(*call)))
               for lib in libs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert int(queue[0]) >= grid  # every block was taken
    return results


def emulated_sort(libs, keys, values, key_bits, items, order, rng, capacity=None,
                  reorder=None):
    """OnesweepSorter.sort's launches on the host; returns (keys, values, scratch, plan).
    ``reorder``: (sorted_pos, sorted_vel, old_pos, old_vel), float32 (n, 4): the last pass
    is the fused one, as OnesweepSorter.sort(..., reorder=...) launches it."""
    n = len(keys)
    plan = onesweep_plan(n, key_bits, items)
    held = onesweep_plan(max(n, capacity or n), key_bits, items)  # the scratch allocated
    scratch = np.full(held.zero_words, POISON, np.uint32)
    scratch[: plan.zero_words] = 0  # the sorter's one memset
    src = [keys.copy(), values.copy()]
    dst = [np.full(n, POISON, np.uint32), np.full(n, POISON, np.uint32)]
    launch(libs, "emuHistogram", plan.hist_blocks, order, rng, ptr(scratch, plan.hist),
           ptr(src[0]), U(n), U(len(plan.passes)), U(plan.digit_bits), U(plan.key_bits))
    launch(libs, "emuScan", len(plan.passes), order, rng, ptr(scratch, plan.hist))
    for p, (shift, bits) in enumerate(plan.passes):
        tail = (U(n), ptr(scratch, plan.hist + 256 * p), ptr(scratch, plan.status[p]),
                ptr(scratch, p), U(shift), U(1 << bits))
        if reorder is not None and p == len(plan.passes) - 1:
            sorted_pos, sorted_vel, old_pos, old_vel = reorder
            rcs = launch(libs, "emuReorderPass", plan.tiles, order, rng, ptr(dst[0]),
                         ptr(dst[1]), ptr(sorted_pos), ptr(sorted_vel), ptr(src[0]),
                         ptr(src[1]), ptr(old_pos), ptr(old_vel), *tail, lead=(U(items),))
        else:
            rcs = launch(libs, "emuPass", plan.tiles, order, rng, ptr(dst[0]), ptr(dst[1]),
                         ptr(src[0]), ptr(src[1]), *tail, lead=(U(items),))
        assert rcs == [0] * len(libs), f"no pass kernel of {items} items"
        src, dst = dst, src
    return src[0], src[1], scratch, plan


def check(libs, keys, values, key_bits, items, order, rng, capacity=None):
    out_k, out_v, scratch, plan = emulated_sort(libs, keys, values, key_bits, items, order, rng,
                                                capacity)
    expect = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(out_k, keys[expect])
    np.testing.assert_array_equal(out_v, values[expect])
    twin = onesweep_sort(keys, values, plan)
    passes = len(plan.passes)
    np.testing.assert_array_equal(scratch[:passes], plan.tiles)  # every tile took an id
    hist = scratch[plan.hist: plan.hist + 256 * passes].reshape(passes, 256)
    np.testing.assert_array_equal(hist, twin["digit_start"])
    for p, (_, bits) in enumerate(plan.passes):
        words = scratch[plan.status[p]: plan.status[p] + (plan.tiles << bits)]
        np.testing.assert_array_equal(words.reshape(plan.tiles, 1 << bits), twin["status"][p])
    if capacity:  # the scratch beyond this sort's is untouched
        assert (scratch[plan.zero_words:] == POISON).all()


def random_keys(rng, n, key_bits, runs=True):
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint64).astype(np.uint32)
    if runs and n > 2:  # long runs of few keys, as sorted particles make
        keys[: n // 3] = rng.integers(0, min(16, 2 ** key_bits), n // 3, dtype=np.uint32)
    return keys


def sizes(items):
    tile = ONESWEEP_THREADS * items
    return [1, 2, tile - 1, tile, tile + 1, 3 * tile + 77]


@pytest.mark.parametrize("items", radix_plan.ONESWEEP_ITEMS)
@pytest.mark.parametrize("order", ["launch", "shuffled"])
def test_sizes_around_a_tile_on_one_multiprocessor(sms, items, order):
    rng = np.random.default_rng()  # fresh inputs every run
    for n in sizes(items):
        key_bits = int(rng.integers(1, 25))
        keys = random_keys(rng, n, key_bits)
        check(sms[:1], keys, rng.permutation(n).astype(np.uint32), key_bits, items, order, rng)


@pytest.mark.parametrize("key_bits", list(range(1, 25)) + [32])
def test_every_key_width(sms, key_bits):
    """1 to 24 bits (passes of 1 to 8 bits, a last pass narrower) and all 32."""
    rng = np.random.default_rng()
    n = 1537
    keys = random_keys(rng, n, key_bits)
    check(sms[:1], keys, rng.permutation(n).astype(np.uint32), key_bits, 1, "shuffled", rng)


@pytest.mark.parametrize("items", radix_plan.ONESWEEP_ITEMS)
def test_look_back_past_running_tiles_on_three_multiprocessors(sms, items):
    """Tiles of one pass run at once and stall at random: a look-back waits for
    predecessors that have not published yet, or sums over some that have published only
    their own count. Sorted again until a look-back has waited at least once."""
    rng = np.random.default_rng()
    n = 7 * ONESWEEP_THREADS * items + 5
    waited = sum(lib.emuWaits() for lib in sms)
    seed(sms, stall=50)
    try:
        for attempt in range(6):
            key_bits = (4, 18, 32)[attempt % 3]
            keys = random_keys(rng, n, key_bits)
            check(sms, keys, rng.permutation(n).astype(np.uint32), key_bits, items, "shuffled",
                  rng)
            if attempt >= 2 and sum(lib.emuWaits() for lib in sms) > waited:
                break
    finally:
        seed(sms, stall=0)
    assert sum(lib.emuWaits() for lib in sms) > waited, "no look-back ever waited"


def test_duplicate_heavy_keys_and_odd_sizes(sms):
    rng = np.random.default_rng()
    for n in (3, 255, 257, 1023, 2 ** 16 + 3):
        sets = (np.zeros(n, np.uint32),                          # one key
                rng.integers(0, 3, n, dtype=np.uint32),          # three keys
                np.full(n, 2 ** 18 - 1, np.uint32),              # the largest key
                np.arange(n, dtype=np.uint32)[::-1] % 2 ** 18)   # descending
        for keys in sets if n < 4096 else sets[1::2]:
            items = 16 if n > 4096 else 1
            check(sms[:1], keys, rng.permutation(n).astype(np.uint32), 18, items, "shuffled", rng)


def test_a_sorter_held_for_more_keys_touches_only_its_sort_scratch(sms):
    rng = np.random.default_rng()
    n = 3000
    keys = random_keys(rng, n, 18)
    check(sms[:1], keys, np.arange(n, dtype=np.uint32), 18, 4, "launch", rng, capacity=50_000)


# -- the last pass fused with the reorder, and the cells found after it --------------------
def check_fused(libs, keys, key_bits, items, order, rng, cells=None):
    """The fused sort and findCellStartD on poisoned outputs against the twin: the sorted
    keys and indices, pos and vel gathered to their slots, every cell's start and end."""
    n = len(keys)
    cells = cells or 1 << key_bits
    index = np.arange(n, dtype=np.uint32)  # as calcHashD leaves it
    old_pos = rng.standard_normal((n, 4)).astype(np.float32)
    old_vel = rng.standard_normal((n, 4)).astype(np.float32)
    sorted_pos = np.full((n, 4), np.nan, np.float32)
    sorted_vel = np.full((n, 4), np.nan, np.float32)
    out_k, out_v, _, _ = emulated_sort(libs, keys, index, key_bits, items, order, rng,
                                       reorder=(sorted_pos, sorted_vel, old_pos, old_vel))
    cell_start = np.full(cells, 0xFFFFFFFF, np.uint32)  # the host's fill before the kernel
    cell_end = np.full(cells, POISON, np.uint32)
    grid = -(-n // ONESWEEP_THREADS)
    launch(libs, "emuFindCellStart", grid, order, rng, ptr(cell_start), ptr(cell_end),
           ptr(out_k), U(n))
    # the twin: the stable sort, then reorderDataAndFindCellStartD's gather and cells
    expect = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(out_k, keys[expect])
    np.testing.assert_array_equal(out_v, expect.astype(np.uint32))
    np.testing.assert_array_equal(sorted_pos.view(np.uint32), old_pos[expect].view(np.uint32))
    np.testing.assert_array_equal(sorted_vel.view(np.uint32), old_vel[expect].view(np.uint32))
    twin_start = np.full(cells, POISON, np.uint32)
    twin_end = np.full(cells, POISON, np.uint32)
    find_cell_ranges(twin_start, twin_end, keys[expect])
    np.testing.assert_array_equal(cell_start, twin_start)
    np.testing.assert_array_equal(cell_end, twin_end)


@pytest.mark.parametrize("items", radix_plan.ONESWEEP_ITEMS)
def test_fused_reorder_pass_and_cells_around_a_tile(sms, items):
    """n = 1, a tile and either side of it, three tiles and a bit; keys with long runs,
    blocks in a shuffled order."""
    rng = np.random.default_rng()
    for n in sizes(items):
        key_bits = int(rng.integers(1, 19))
        check_fused(sms[:1], random_keys(rng, n, key_bits), key_bits, items, "shuffled", rng)


def test_fused_reorder_with_duplicate_heavy_keys(sms):
    """One key, three keys, the largest key: cells that span tiles; and 32 key bits (four
    passes, the fused one the fourth) over few cells."""
    rng = np.random.default_rng()
    for n in (2, 257, 3000):
        for keys in (np.zeros(n, np.uint32), rng.integers(0, 3, n, dtype=np.uint32),
                     np.full(n, 2 ** 12 - 1, np.uint32)):
            check_fused(sms[:1], keys, 12, 1 if n < 3000 else 4, "shuffled", rng)


def test_fused_reorder_past_running_tiles_on_three_multiprocessors(sms):
    rng = np.random.default_rng()
    n = 5 * ONESWEEP_THREADS * 4 + 3
    seed(sms, stall=50)
    try:
        check_fused(sms, random_keys(rng, n, 18), 18, 4, "shuffled", rng)
    finally:
        seed(sms, stall=0)


def test_the_host_constants_are_the_headers(sms):
    """particles/backends/radix_plan.py plans what onesweep.cuh does."""
    lib = sms[0]
    assert [lib.emuConstant(k) for k in range(6)] == [
        radix_plan.ONESWEEP_THREADS, radix_plan.ONESWEEP_DIGITS, 4, radix_plan.ONESWEEP_MAX_KEYS,
        radix_plan.ONESWEEP_AGGREGATE, radix_plan.ONESWEEP_PREFIX]
    text = (ROOT / "kernels" / "onesweep.cuh").read_text()
    kernels = sorted(int(i) for i in re.findall(r"^ONESWEEP_PASS_KERNEL\((\d+)\)", text, re.M))
    assert tuple(kernels) == radix_plan.ONESWEEP_ITEMS
    fused = sorted(int(i) for i in
                   re.findall(r"^ONESWEEP_REORDER_PASS_KERNEL\((\d+)\)", text, re.M))
    assert tuple(fused) == radix_plan.ONESWEEP_ITEMS
    assert radix_plan.onesweep_items(1000) == 1
    assert radix_plan.onesweep_items(2 ** 20) == 4
    assert radix_plan.onesweep_items(2 ** 24) == 16
