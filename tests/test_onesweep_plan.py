"""The one-sweep sort's host side without a GPU: its plan (radix_plan.onesweep_plan), its
NumPy twins, the sort option, the memory budget and the bytes model. The kernels
themselves: tests/emulation/test_onesweep_emulated.py, tests/gpu/test_onesweep_gpu.py."""
import numpy as np
import pytest

from particles import ParticleSystem, perf
from particles.backends.radix_plan import (
    ONESWEEP_DIGITS,
    ONESWEEP_ITEMS,
    ONESWEEP_PREFIX,
    ONESWEEP_THREADS,
    onesweep_items,
    onesweep_plan,
)
from particles.backends.reference.onesweep import onesweep_sort
from particles.grid import SORTS, sort_extra_bytes


@pytest.mark.parametrize("n", [1, 2, 255, 256, 257, 65539, 2 ** 20, 2 ** 24 + 3])
@pytest.mark.parametrize("key_bits", [1, 7, 18, 24, 32])
def test_the_plan_covers_the_key_bits_and_its_scratch_does_not_overlap(n, key_bits):
    items = onesweep_items(n)
    plan = onesweep_plan(n, key_bits, items)
    # the passes cover the key bits once, in order, digits of at most 8 bits
    covered = [b for shift, bits in plan.passes for b in range(shift, shift + bits)]
    assert covered == list(range(key_bits))
    assert all(bits == plan.digit_bits for _, bits in plan.passes[:-1])
    assert plan.tiles * ONESWEEP_THREADS * items >= n > (plan.tiles - 1) * ONESWEEP_THREADS * items
    # counters, then histograms, then each pass's status words, one after the other
    assert len(plan.passes) <= plan.hist
    regions = [(plan.hist, plan.hist + ONESWEEP_DIGITS * len(plan.passes))]
    regions += [(at, at + (plan.tiles << bits)) for at, (_, bits) in zip(plan.status, plan.passes)]
    assert all(a[1] <= b[0] for a, b in zip(regions, regions[1:]))
    assert regions[-1][1] == plan.zero_words
    # the grid's memory budget holds what the sorter allocates for a capacity
    assert sort_extra_bytes("cuda", "onesweep", n, key_bits) * n >= 4 * plan.zero_words
    assert sort_extra_bytes("numpy", "onesweep", n, key_bits) == 0


def test_items_grow_with_the_keys_and_bad_items_are_refused():
    assert [onesweep_items(n) for n in (1, 2 ** 20 - 1, 2 ** 20, 2 ** 22 - 1, 2 ** 22)] == \
        [1, 1, 4, 4, 16]
    assert set(onesweep_items(2 ** k) for k in range(31)) == set(ONESWEEP_ITEMS)
    with pytest.raises(ValueError, match="items must be one of"):
        onesweep_plan(100, 18, 8)


def test_the_twins_sort_stably_and_leave_every_tiles_prefix():
    rng = np.random.default_rng()
    n, key_bits = 10_000, 18
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint32)
    keys[: n // 2] = rng.integers(0, 5, n // 2, dtype=np.uint32)
    values = rng.permutation(n).astype(np.uint32)
    plan = onesweep_plan(n, key_bits, 1)
    out = onesweep_sort(keys, values, plan)
    order = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(out["keys"], keys[order])
    np.testing.assert_array_equal(out["values"], values[order])
    for p, (shift, bits) in enumerate(plan.passes):
        digits = (keys >> shift) & ((1 << bits) - 1)
        assert out["hist"][p].sum() == n
        np.testing.assert_array_equal(out["hist"][p][: 1 << bits],
                                      np.bincount(digits, minlength=1 << bits))
        status = out["status"][p]
        assert (status & ONESWEEP_PREFIX).all()
        np.testing.assert_array_equal(status[-1] & ~np.uint32(ONESWEEP_PREFIX),
                                      out["hist"][p][: 1 << bits])  # the last tile: all


def test_the_sort_option_takes_onesweep_and_names_it_when_refusing():
    assert "onesweep" in SORTS
    ps = ParticleSystem(4096, 32, backend="numpy", sort="onesweep")
    assert ps.sort == "onesweep"
    with pytest.raises(ValueError, match=r"sort must be one of .*'onesweep'.*; got 'one-sweep'"):
        ParticleSystem(10, 16, backend="numpy", sort="one-sweep")


def test_the_bytes_model_of_the_onesweep_sort():
    """Keys read once for the histograms, then per pass keys and values read and written
    once: less than the three-kernel radix sort's per pass, more than nothing."""
    assert perf.sort_bytes(1, 18, "onesweep") == 0
    for n in (16384, 2 ** 20, 2 ** 24):
        one, radix = perf.sort_bytes(n, 18, "onesweep"), perf.sort_bytes(n, 18, "radix")
        assert 4 * n + 3 * 16 * n < one < radix
    with pytest.raises(ValueError, match="'onesweep'"):
        perf.sort_bytes(100, 18, "bogus")
