"""The house rule that a step allocates nothing, checked on the GPU: no cupy allocation at all
while ``run`` goes, and the memory pool's used and total bytes as before. Needs cupy."""
from __future__ import annotations


def assert_allocates_nothing(run) -> None:
    """Calls ``run()`` (its work warmed up and synchronized before, and synchronizing at its
    end) under a hook counting cupy's allocations."""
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
    with CountMallocs() as hook:
        run()
    assert hook.calls == 0
    assert (pool.used_bytes(), pool.total_bytes()) == (used, total)
