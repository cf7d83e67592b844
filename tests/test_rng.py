"""particles.rng against the C library's rand() itself (where it is glibc)."""
import ctypes
import ctypes.util
import platform

import numpy as np
import pytest

from particles import rng
from particles.rng import RAND_MAX, CRand


def _libc():
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        pytest.skip("the oracle is glibc's rand()")
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")


@pytest.mark.parametrize("seed", [1973, 1, 0, 12345, 2**31 + 7])
def test_scalar_stream_equals_glibc(seed):
    libc = _libc()
    libc.srand(ctypes.c_uint(seed))
    expected = [libc.rand() for _ in range(2000)]
    stream = CRand(seed)
    assert [stream.rand() for _ in range(2000)] == expected


def test_vectorised_draws_continue_the_same_stream():
    libc = _libc()
    libc.srand(1973)
    expected = np.array([libc.rand() for _ in range(60000)], dtype=np.int64)
    stream = CRand(1973)
    head = stream.rand_array(7)             # scalar path
    middle = stream.rand_array(40000)       # jump-ahead lanes
    tail = [stream.rand() for _ in range(19993)]  # back to one at a time
    np.testing.assert_array_equal(np.concatenate([head, middle, tail]), expected)


def test_frand_is_float_division_by_rand_max():
    stream = CRand(1973)
    values = [stream.rand() for _ in range(100)]
    stream.srand(1973)
    got = stream.frand_array(100)
    np.testing.assert_array_equal(got, np.float32(values) / np.float32(RAND_MAX))
    assert got.dtype == np.float32 and (got >= 0).all() and (got <= 1).all()


def test_global_stream_is_shared():
    rng.srand(5)
    a = rng.rand()
    rng.srand(5)
    assert rng.rand_array(1)[0] == a


def test_negative_count_refused():
    with pytest.raises(ValueError, match="count"):
        CRand().rand_array(-1)


def test_skip_jumps_to_the_values_the_draws_would_reach():
    from particles.rng import CRand
    for count in (0, 7, 4096, 250_001):
        drawn, jumped = CRand(1973), CRand(1973)
        drawn.rand_array(count)
        jumped.skip(count)
        assert drawn.rand_array(40).tolist() == jumped.rand_array(40).tolist(), count
    copy = jumped.copy()
    assert copy.rand_array(5).tolist() == jumped.rand_array(5).tolist()
