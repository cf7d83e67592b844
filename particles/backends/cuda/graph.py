"""A step captured once as a CUDA graph and replayed while what it bakes in stays the same."""
from __future__ import annotations

import warnings

import cupy as cp


class StepGraph:
    """A step captured once as a CUDA graph and replayed while its key stays the same.

    The key holds what the captured launches bake in (the time step, the
    number of sub-steps, the position buffer's address). On a new key the
    step runs once uncaptured (so every kernel is compiled and loaded), then
    is captured for the calls that follow. Should a capture fail (a launch
    that cannot be captured), the step has still run once, a warning says
    why, ``failure`` keeps the reason, and every later step is launched
    kernel by kernel.
    """

    def __init__(self):
        self.stream = cp.cuda.Stream()  # blocking: ordered with the legacy default stream
        self.key = None
        self.graph = None
        self.failure: str | None = None

    def run(self, key, record) -> None:
        if self.failure is not None:
            record()
            return
        if key == self.key:
            self.graph.launch(self.stream)
            return
        record()
        try:
            with self.stream:
                self.stream.begin_capture()
                try:
                    record()
                finally:
                    graph = self.stream.end_capture()
        except Exception as exc:  # noqa: BLE001 - any capture failure: launch as before
            self.failure = f"{exc.__class__.__name__}: {exc}"
            self.graph = self.key = None
            warnings.warn(f"CUDA graph capture failed ({self.failure}); the steps are "
                          f"launched kernel by kernel from now on", RuntimeWarning, stacklevel=3)
            return
        self.graph, self.key = graph, key
