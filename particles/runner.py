"""``particles run``: step a scene, show progress, write frames, diagnostics and checkpoints.

Outputs in the run's folder (``--out``, default ``out/<scene>``):

- ``frame_00000.vtu`` ... and ``<scene>.pvd``: VTK XML frames (ParaView,
  pyvista) at the start, then every ``every`` steps or, with ``every_time``, at the
  first step that reaches each multiple of that simulated time (DualSPHysics's
  TimeOut), and at the end unless the last frame is less than half an interval
  before it; points carry ``velocity`` and ``id``, DEM ``radius``, SPH ``density``,
  ``pressure``, ``type``, ``mass`` and ``smoothing_length``; the field data the
  time (``TimeValue``), the model, the scene, the units and the ``type`` labels;
- ``diagnostics.csv``: one row per frame (step, time, dt, kinetic energy,
  largest speed, density min/mean/max, particles lost);
- ``probes.csv`` (a scene with [probes]): one row every ``every`` steps of [probes]
  (step, time, each probe's value: SPH's pressure in Pa, models/sph/probes.py);
- ``checkpoint_<step>.npz``: every ``checkpoint_every`` steps, at the end
  and when stopped; ``--restart`` continues from one bit for bit.

The run's end is absolute: ``--steps N`` stops at step N and ``--time T`` at
simulated time T, so a stopped run restarted with the same command finishes
the run it was. Ctrl-C (SIGINT) stops after the step in progress: the last
frame, its diagnostics row and a checkpoint are written, files stay readable,
and the exit status is 130.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from .distributed import open_simulation
from .output import DEFAULT_ENCODING, DiagnosticsWriter, FrameWriter, check_encoding


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """One status line on stderr: step, simulated time, particles per second, time left.

    On a terminal the line is redrawn in place (at most 10 times a second);
    otherwise a line is printed at every tenth of the run (and at least every
    5 s), so logs stay short.
    """

    WIDTH = 24

    def __init__(self, stream: TextIO, num_particles: int, end_step: int | None,
                 end_time: float | None, start_step: int, start_time: float):
        self.stream = stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.n = num_particles
        self.end_step, self.end_time = end_step, end_time
        self.start_step, self.start_time = start_step, start_time
        self.t0 = time.perf_counter()
        self.last_draw = -math.inf
        self.last_fraction = -1.0
        self.last_step = None
        self.line = ""

    def fraction(self, step: int, sim_time: float) -> float:
        if self.end_step is not None:
            span = self.end_step - self.start_step
            return 1.0 if span <= 0 else (step - self.start_step) / span
        span = self.end_time - self.start_time
        return 1.0 if span <= 0 else min(1.0, (sim_time - self.start_time) / span)

    def text(self, step: int, sim_time: float) -> str:
        elapsed = time.perf_counter() - self.t0
        done = step - self.start_step
        frac = self.fraction(step, sim_time)
        rate = done * self.n / elapsed if elapsed > 0 and done else 0.0
        left = elapsed * (1.0 - frac) / frac if frac > 0 else math.inf
        filled = int(round(frac * self.WIDTH))
        bar = "#" * filled + "." * (self.WIDTH - filled)
        total = f"/{self.end_step}" if self.end_step is not None else ""
        end_t = f"/{self.end_time:.6g}" if self.end_time is not None else ""
        return (f"step {step}{total}  t = {sim_time:.6g}{end_t}  [{bar}] {100 * frac:5.1f}%  "
                f"{rate / 1e6:.3g} M particles/s  left {_clock(left)}")

    def steps_until_due(self, step: int) -> int:
        """Steps the run may take before the next call of update() (about a tenth of a
        second's worth at the rate so far, at least one)."""
        elapsed = time.perf_counter() - self.t0
        done = step - self.start_step
        due = 1 if done <= 0 or elapsed <= 0 else max(1, int(0.1 * done / elapsed))
        if not self.tty and self.end_step is not None:  # a log line at every tenth
            span = self.end_step - self.start_step
            tenth = self.start_step + math.ceil((self.last_fraction + 0.1) * span - 1e-9)
            due = min(due, max(1, tenth - step))
        return due

    def update(self, step: int, sim_time, force: bool = False) -> None:
        """``sim_time``: the simulated time, or a function giving it (called only when the
        line is drawn, or its fraction needs it)."""
        now = time.perf_counter()
        if step == self.last_step and not self.tty:
            return
        if self.tty and not force and now - self.last_draw < 0.1:
            return
        given = sim_time  # a number, or the function giving it
        read = given if callable(given) else (lambda: given)
        sim_time = None if self.end_step is not None and not self.tty else read()
        frac = self.fraction(step, sim_time)
        if not self.tty and not force and frac - self.last_fraction < 0.1 \
                and now - self.last_draw < 5.0:
            return
        sim_time = read() if sim_time is None else sim_time
        line = self.text(step, sim_time)
        if self.tty:
            pad = max(0, len(self.line) - len(line))
            self.stream.write("\r" + line + " " * pad)
            self.line = line
        else:
            self.stream.write(line + "\n")
            self.last_fraction = frac
        self.stream.flush()
        self.last_draw = now
        self.last_step = step

    def close(self) -> None:
        if self.tty and self.line:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class RunResult:
    status: int              # 0 finished, 130 stopped by SIGINT
    steps: int
    time: float
    out: Path
    checkpoint: Path | None
    frames: int


class _Stop:
    """SIGINT sets a flag that the loop reads between steps; a second one stops at once."""

    def __init__(self):
        self.requested = False
        self._old = None

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread: Ctrl-C stays Python's KeyboardInterrupt
            self._old = None
        return self

    def _handle(self, _signum, _frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def _check_end_beyond(sim, restart, steps, end_time, asked: str) -> None:
    """A restarted run's end (absolute, as a first run's) must lie beyond the checkpoint:
    one that does not is refused rather than taken as a run of no steps."""
    if steps is not None and steps > sim.steps or end_time is not None \
            and end_time - sim.time > 1e-12:
        return
    raise ValueError(f"{asked} is not beyond the checkpoint {restart} (step {sim.steps}, "
                     f"t = {sim.time:.6g}): --steps and --time give the run's end, not steps "
                     f"to add; ask for more than step {sim.steps} or t = {sim.time:.6g}")


def run_scene(scene, steps: int | None = None, end_time: float | None = None,
              out: str | Path | None = None, every: int | None = None, backend: str = "auto",
              restart: str | Path | None = None, verbose: bool = False,
              checkpoint_every: int | None = None, log: TextIO | None = None,
              cuda_graph: bool = True, every_time: float | None = None,
              frame_encoding: str = DEFAULT_ENCODING, link: str = "auto",
              overlap: bool = False) -> RunResult:
    """Run ``scene`` to step ``steps`` or time ``end_time`` (absolute; defaults from the scene);
    a frame every ``every`` steps or every ``every_time`` of simulated time; ``link``:
    how a decomposed run's processes exchange particles (transport.LINKS)."""
    if steps is not None and end_time is not None:
        raise ValueError("give --steps or --time, not both")
    if every is not None and every_time is not None:
        raise ValueError("give --every or --every-time, not both")
    if every_time is not None and (isinstance(every_time, bool) or
                                   not (math.isfinite(every_time) and every_time > 0)):
        raise ValueError(f"--every-time must be a finite number > 0, got {every_time!r}")
    asked = f"--steps {steps}" if steps is not None else \
        f"--time {end_time:.6g}" if end_time is not None else None
    if steps is None and end_time is None:
        if scene.steps:
            steps = scene.steps
        else:
            end_time = scene.t_end
        asked = f"the scene's end ({f'step {steps}' if steps else f't = {end_time:.6g}'})"
    if steps is not None and (isinstance(steps, bool) or steps < 0):
        raise ValueError(f"--steps must be an integer >= 0, got {steps!r}")
    if end_time is not None and not (math.isfinite(end_time) and end_time >= 0):
        raise ValueError(f"--time must be a finite number >= 0, got {end_time!r}")
    log = sys.stderr if log is None else log
    every = scene.output_every if every is None else every
    if isinstance(every, bool) or every < 1:
        raise ValueError(f"--every must be an integer >= 1, got {every!r}")
    check_encoding(frame_encoding)
    checkpoint_every = scene.checkpoint_every if checkpoint_every is None else checkpoint_every
    out = Path(out) if out is not None else Path("out") / scene.name

    # under an MPI launcher with several processes: decomposed (distributed.py), the log,
    # the progress and the diagnostics from process 0
    sim = open_simulation(scene, backend, cuda_graph=cuda_graph, link=link, overlap=overlap)
    parallel = getattr(sim, "transport", None)
    if parallel is not None and not parallel.is_root:
        log = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the run
    if end_time is not None and sim.model.timestep is not None:  # a fixed step: a step count
        steps = int(math.ceil(end_time / sim.model.timestep - 1e-9))
        end_time = None
    if restart is not None:
        sim.load_checkpoint(restart)
        _check_end_beyond(sim, restart, steps, end_time, asked)
    def shared(action, *args):
        """``action(*args)``; under MPI a failure on one process stops every process."""
        return action(*args) if parallel is None else parallel.agree(action, *args)

    shared(lambda: out.mkdir(parents=True, exist_ok=True))
    if parallel is None:
        frames = FrameWriter(out, scene.name, encoding=frame_encoding)
    else:
        from .parallel_output import ParallelFrameWriter
        frames = ParallelFrameWriter(out, scene.name, parallel, encoding=frame_encoding)
    diag = shared(DiagnosticsWriter, out / "diagnostics.csv" if parallel is None or
                  parallel.is_root else os.devnull,
                  sim.steps if restart is not None else None)
    probe_every = sim.probe_every if parallel is None else 0
    if parallel is not None and scene.sph is not None and scene.sph.probes:
        raise ValueError(f"scene {scene.name!r} has [probes], which read one process's "
                         f"particles; allowed: run it on one process, or without [probes]")
    probes = DiagnosticsWriter(out / "probes.csv", sim.steps if restart is not None else None) \
        if probe_every else None
    if restart is not None:
        frames.resume(sim.time)
    print(f"scene {scene.name!r} ({scene.source}): {sim.num_particles} particles, "
          f"{sim.model.kind.upper()}, grid mode {scene.grid_mode}; {sim.backend_note}", file=log)
    if verbose:
        print("model flags: "
              f"{' '.join(f'-D{k}={v}' for k, v in sorted(scene.model_flags().items()))}",
              file=log)
        print(f"compiler options: {' '.join(sim.model_options)}", file=log)
        if restart is not None:
            print(f"restarted from {restart} at step {sim.steps}, t = {sim.time:.6g}", file=log)
        print(f"output: {out} (every "
              f"{f'{every_time:.6g} of time' if every_time is not None else f'{every} steps'}"
              f"{f', checkpoint every {checkpoint_every}' if checkpoint_every else ''})", file=log)

    def steps_to_go() -> int:
        """Steps that surely do not pass the end (0: the run is over); a run to a time
        reads the clock only here, when the steps taken may have reached it."""
        if steps is not None:
            return max(0, steps - sim.steps)
        left = end_time - sim.time
        return 0 if left <= 1e-12 else sim.safe_steps(left)

    # frames by time: frame k is due at the first step whose time reaches k * every_time
    next_frame = [0]

    def schedule_after(t: float) -> None:
        next_frame[0] = int(math.floor(t / every_time * (1 + 1e-12) + 1e-9)) + 1

    def frame_due() -> bool:
        if every_time is None:
            return sim.steps % every == 0
        return sim.time >= next_frame[0] * every_time * (1 - 1e-12)

    def steps_to_frame() -> int:
        if every_time is None:
            return every - sim.steps % every
        return sim.safe_steps(max(next_frame[0] * every_time - sim.time, 0.0))

    def far_enough(step: int, t: float) -> bool:
        """The end is worth a frame of its own: at least half an interval after the last."""
        if every_time is None:
            return 2 * (sim.steps - step) >= every
        return 2 * (sim.time - t) >= every_time

    last_output = (sim.steps, sim.time)

    def write_output() -> None:
        nonlocal last_output
        points, data = shared(sim.fields)
        frames.write(sim.time, points, data, sim.frame_metadata())
        shared(diag.write, sim.diagnostics(points, data))
        last_output = (sim.steps, sim.time)
        if every_time is not None:
            schedule_after(sim.time)

    checkpoint = None
    progress = Progress(log, sim.num_particles, steps, end_time, sim.steps, sim.time)
    status = 0
    try:
        with _Stop() as stop:
            if every_time is not None:
                schedule_after(sim.time)
            if restart is None or len(frames.frames) == 0:
                write_output()
            if probes is not None and restart is None:
                probes.write(sim.probe_row())
            # else: the checkpoint's frame, if any, was written by the first run
            while (todo := steps_to_go()) > 0:
                # as far as the next frame, checkpoint or progress line, in one go
                todo = min(todo, steps_to_frame(), progress.steps_until_due(sim.steps))
                if checkpoint_every:
                    todo = min(todo, checkpoint_every - sim.steps % checkpoint_every)
                if probes is not None:
                    todo = min(todo, probe_every - sim.steps % probe_every)
                if parallel is not None:  # process 0 paces the run: all step alike
                    todo = parallel.bcast(todo)
                sim.advance(todo)
                if probes is not None and sim.steps % probe_every == 0:
                    probes.write(sim.probe_row())
                if frame_due():
                    write_output()
                if checkpoint_every and sim.steps % checkpoint_every == 0:
                    checkpoint = sim.save_checkpoint(out / f"checkpoint_{sim.steps:08d}.npz")
                progress.update(sim.steps, lambda: sim.time)
                if stop.requested if parallel is None else parallel.bcast(stop.requested):
                    status = 130
                    break
            if last_output[0] != sim.steps and (status == 130 or far_enough(*last_output)):
                write_output()
            checkpoint = sim.save_checkpoint(out / f"checkpoint_{sim.steps:08d}.npz")
            progress.update(sim.steps, lambda: sim.time, force=True)
    finally:
        progress.close()
        diag.close()
        if probes is not None:
            probes.close()
    if parallel is not None and verbose:
        print(sim.summary(), file=log)
    if status == 130:
        print(f"stopped by Ctrl-C at step {sim.steps} (t = {sim.time:.6g}); frames, diagnostics "
              f"and {checkpoint} are written; continue with --restart {checkpoint}", file=log)
    else:
        print(f"done: {sim.steps} steps, t = {sim.time:.6g}; {len(frames.frames)} frames in "
              f"{frames.pvd_path}; checkpoint {checkpoint}", file=log)
    return RunResult(status, sim.steps, sim.time, out, checkpoint, len(frames.frames))
