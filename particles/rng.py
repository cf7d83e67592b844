"""The GNU C library's ``rand()``, so initial states equal the C++ sample's.

The sample seeds with ``srand(1973)`` and draws ``frand() = rand() / (float)
RAND_MAX``. glibc's ``rand()`` is the TYPE_3 additive generator of
``random_r.c``: 31 words of state, ``r[i] = r[i-3] + r[i-31]`` modulo 2^32 and
each output ``r[i] >> 1``, after seeding by ``16807 * r mod (2^31 - 1)`` and
310 discarded outputs.

Like C's, the stream is global to the process (``srand``, ``rand``, ``frand``
below) so that the program's own calls (placing a sphere) and the particle
system's draw from one sequence, as in the sample.

Very large draws (``rand_array`` of millions, as ``reset("grid")`` needs for
2^24 particles: three numbers each) do not loop in Python: the recurrence is
linear, so the state is jumped ahead by powers of its 31 x 31 matrix modulo
2^32 and thousands of lanes advance together. The numbers are the same as one
call at a time (tested against the C library itself where it is glibc); the
cost is about a second and 4 bytes of temporary memory per number drawn.
"""
from __future__ import annotations

import numpy as np

RAND_MAX = 2147483647
_DEGREE = 31  # words of state
_SEPARATION = 3  # r[i] = r[i - 3] + r[i - 31]
_MASK = 0xFFFFFFFF
_SCALAR_LIMIT = 4096  # draws below this run the plain loop


def _seed_state(seed: int) -> list[int]:
    """The last 31 words r[313..343] after glibc's srandom_r(seed)."""
    seed &= _MASK
    if seed == 0:
        seed = 1
    word = seed - (1 << 32) if seed >= 1 << 31 else seed  # glibc keeps it in an int32_t
    r = [0] * 344
    r[0] = seed
    for i in range(1, _DEGREE):
        # Schrage's method as glibc writes it, with C's division toward zero
        hi = abs(word) // 127773 * (1 if word >= 0 else -1)
        lo = word - hi * 127773
        word = 16807 * lo - 2836 * hi
        if word < 0:
            word += 2147483647
        r[i] = word
    for i in range(_DEGREE, 34):
        r[i] = r[i - _DEGREE]
    for i in range(34, 344):
        r[i] = (r[i - _DEGREE] + r[i - _SEPARATION]) & _MASK
    return r[-_DEGREE:]


def _transition_matrix() -> np.ndarray:
    """A with state_{i+1} = A @ state_i, state_i = (r[i-31], ..., r[i-1])."""
    a = np.zeros((_DEGREE, _DEGREE), dtype=np.uint64)
    for k in range(_DEGREE - 1):
        a[k, k + 1] = 1
    a[_DEGREE - 1, 0] = 1
    a[_DEGREE - 1, _DEGREE - _SEPARATION] = 1
    return a


def _matmul_mod32(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # uint64 products and sums wrap modulo 2^64, which is exact modulo 2^32
    return (a @ b) & np.uint64(_MASK)


def _matrix_power_mod32(a: np.ndarray, power: int) -> np.ndarray:
    result = np.eye(_DEGREE, dtype=np.uint64)
    base = a.copy()
    while power:
        if power & 1:
            result = _matmul_mod32(result, base)
        base = _matmul_mod32(base, base)
        power >>= 1
    return result


class CRand:
    """One glibc rand() stream: ``srand``, ``rand``, ``frand``, ``rand_array``."""

    def __init__(self, seed: int = 1):  # glibc's stream before any srand() is seed 1
        self.srand(seed)

    def srand(self, seed: int) -> None:
        self._state = _seed_state(int(seed))  # the last 31 words, oldest first

    def rand(self) -> int:
        s = self._state
        word = (s[0] + s[_DEGREE - _SEPARATION]) & _MASK
        del s[0]
        s.append(word)
        return word >> 1

    def frand(self) -> np.float32:
        """rand() / (float)RAND_MAX, in float arithmetic as the C expression."""
        return np.float32(self.rand()) / np.float32(RAND_MAX)

    def rand_array(self, count: int) -> np.ndarray:
        """The next ``count`` values of rand(), as int64."""
        count = int(count)
        if count < 0:
            raise ValueError(f"count must be >= 0, got {count}")
        if count < _SCALAR_LIMIT:
            return np.array([self.rand() for _ in range(count)], dtype=np.int64)
        words = self._words_vectorized(count)
        self._state = [int(w) for w in words[-_DEGREE:]]
        return (words >> 1).astype(np.int64)

    def skip(self, count: int) -> None:
        """Move on ``count`` values without drawing them (the state times A^count), so
        that a part of a long draw is made where it is needed: the same numbers after."""
        count = int(count)
        if count < 0:
            raise ValueError(f"count must be >= 0, got {count}")
        if count < _SCALAR_LIMIT:
            for _ in range(count):
                self.rand()
            return
        jump = _matrix_power_mod32(_transition_matrix(), count)
        state = _matmul_mod32(jump, np.array(self._state, dtype=np.uint64)[:, None])
        self._state = [int(w) for w in state[:, 0]]

    def copy(self) -> CRand:
        other = CRand.__new__(CRand)
        other._state = list(self._state)
        return other

    def frand_array(self, count: int) -> np.ndarray:
        return (self.rand_array(count).astype(np.float32) / np.float32(RAND_MAX)).astype(np.float32)

    def _words_vectorized(self, count: int) -> np.ndarray:
        lanes = max(1, min(8192, int(np.sqrt(count * 4))))
        steps = -(-count // lanes)
        steps += (-steps) % _SEPARATION  # lanes advance three words at a time
        jump = _matrix_power_mod32(_transition_matrix(), steps)
        lane_states = np.empty((lanes, _DEGREE), dtype=np.uint64)
        lane_states[0] = np.array(self._state, dtype=np.uint64)
        for m in range(1, lanes):
            lane_states[m] = _matmul_mod32(jump, lane_states[m - 1])
        buf = np.empty((lanes, _DEGREE + steps), dtype=np.uint32)
        buf[:, :_DEGREE] = lane_states.astype(np.uint32)
        lag = _DEGREE - _SEPARATION
        for t in range(0, steps, _SEPARATION):
            buf[:, _DEGREE + t:_DEGREE + t + 3] = buf[:, t + lag:t + lag + 3] + buf[:, t:t + 3]
        return buf[:, _DEGREE:].reshape(-1)[:count]


_global_stream = CRand()


def srand(seed: int) -> None:
    _global_stream.srand(seed)


def rand() -> int:
    return _global_stream.rand()


def frand() -> np.float32:
    return _global_stream.frand()


def frand_array(count: int) -> np.ndarray:
    return _global_stream.frand_array(count)


def rand_array(count: int) -> np.ndarray:
    return _global_stream.rand_array(count)


def stream() -> CRand:
    """The global stream itself (a part of a draw starts from a copy of it)."""
    return _global_stream
