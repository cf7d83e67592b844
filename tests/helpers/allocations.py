"""The house rule that a step allocates nothing, checked on the GPU: no cupy allocation at all
while ``run`` goes (or, where asked, only the pool's bytes), and the memory pool's used and
total bytes as before. Needs cupy."""
from __future__ import annotations


def updates(system, count: int = 20, dt: float = 0.5) -> None:
    """``count`` updates of a DEM system, then a wait for the GPU."""
    for _ in range(count):
        system.update(dt)
    system.synchronize()


def assert_allocates_nothing(run, count_mallocs: bool = True) -> None:
    """Calls ``run()`` (its work warmed up and synchronized before, and synchronizing at its
    end) under a hook counting cupy's allocations (``count_mallocs`` False: the pool's bytes
    alone)."""
    import cupy as cp
    from cupy.cuda import memory_hook

    class CountMallocs(memory_hook.MemoryHook):
        """Counts every allocation from cupy's pools (cached blocks too)."""

        name = "CountMallocs"

        def __init__(self):
            self.calls = 0

        def malloc_preprocess(self, **kwargs):
            self.calls += 1

    pool = cp.get_default_memory_pool()
    used, total = pool.used_bytes(), pool.total_bytes()
    if count_mallocs:
        with CountMallocs() as hook:
            run()
        assert hook.calls == 0
    else:
        run()
    assert (pool.used_bytes(), pool.total_bytes()) == (used, total)
