"""A scene's model behind one face: stepping, frames, diagnostics, checkpoints.

``Simulation(scene, backend)`` builds the scene's model (models/base.py says what every
model offers) and adds what a run needs around it, the same for every model:

- ``advance(count)`` / ``step()``, ``steps``, ``time``, ``last_dt``;
- ``fields()``: what a frame holds, points (N, 3) and the point arrays the model has
  (``velocity``, ``id``; DEM ``radius``; SPH ``density``, ``pressure``, ``type``, ``mass``,
  ``smoothing_length``), in the state's dtype; ``frame_metadata()``: the frame's field
  data (model, scene, units, labels);
- ``diagnostics()``: one CSV row: time, dt, kinetic energy, largest speed, density
  min/mean/max (a model with densities), particles lost (outside the domain or not finite);
- ``save_checkpoint`` / ``load_checkpoint``: an .npz with everything the state needs
  (the model's arrays and SimParams bytes, the C rand() stream, the scene's identity)
  so that a restarted run continues bit for bit.
"""
from __future__ import annotations

import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from . import rng
from .models.base import ModelStateError

CHECKPOINT_FORMAT = 2


class CheckpointError(ValueError):
    """A checkpoint that does not belong to this scene or cannot be read."""


def _rng_state() -> np.ndarray:
    return np.array(rng._global_stream._state, dtype=np.uint32)


def _set_rng_state(words: np.ndarray) -> None:
    rng._global_stream._state = [int(w) for w in np.asarray(words, dtype=np.uint32)]


class Simulation:
    """One scene's model (see the module docstring)."""

    def __init__(self, scene, backend: str = "auto", cuda_graph: bool = True):
        self.scene = scene
        self.model = scene.create_model(backend, cuda_graph=cuda_graph)

    @property
    def system(self):
        """The model (a ParticleSystem or an SPHSystem)."""
        return self.model

    # -- description -----------------------------------------------------------------
    @property
    def num_particles(self) -> int:
        return self.model.num_particles

    @property
    def backend_note(self) -> str:
        return self.model.backend_note

    @property
    def model_options(self) -> tuple[str, ...]:
        return self.model.model_options

    @property
    def steps(self) -> int:
        return self.model.steps

    @property
    def time(self) -> float:
        return float(self.model.time)

    @property
    def last_dt(self) -> float:
        return float(self.model.last_dt)

    # -- stepping ---------------------------------------------------------------------
    def step(self) -> float:
        return self.model.step()

    def advance(self, count: int = 1) -> None:
        self.model.advance(count)

    def safe_steps(self, time_left: float) -> int:
        return self.model.safe_steps(time_left)

    def synchronize(self) -> None:
        self.model.synchronize()

    # -- outputs ----------------------------------------------------------------------
    def fields(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        return self.model.fields()

    def frame_metadata(self) -> dict:
        return {**self.model.frame_metadata(), "scene": self.scene.name}

    def lost(self, points: np.ndarray) -> int:
        return self.model.lost(points)

    def diagnostics(self, points=None, data=None) -> dict:
        return self.model.diagnostics(points, data)

    @property
    def probe_every(self) -> int:
        """Steps between two samples of the scene's probes; 0: it has none."""
        return self.model.probe_every

    def probe_row(self) -> dict:
        """One row of probes.csv: step, time and each probe's value."""
        return {"step": self.steps, "time": self.time, **self.model.probe_values()}

    # -- checkpoints --------------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """Everything the state needs, as host arrays."""
        out = {"format": np.array(CHECKPOINT_FORMAT), "model": np.array(self.model.kind),
               "scene_name": np.array(self.scene.name),
               "fingerprint": np.array(self.scene.fingerprint),
               "num_particles": np.array(self.num_particles, dtype=np.int64),
               "rng_state": _rng_state()}
        out.update(self.model.state())
        out.update(steps=np.array(self.steps, dtype=np.int64),
                   time=np.array(self.time, dtype=np.float64),
                   last_dt=np.array(self.last_dt, dtype=np.float64))
        return out

    def save_checkpoint(self, path) -> Path:
        return write_checkpoint(path, self.state_arrays())

    def load_checkpoint(self, path) -> None:
        """Restore a checkpoint, or refuse it with one line (CheckpointError) when it is not
        this program's archive, not whole, of another format, scene or particle count, or
        short of an array (all checked before the model reads it), or when the model finds
        an array of another shape or dtype."""
        data = read_checkpoint(path)
        self.check_checkpoint(path, data)
        self.load_checked(path, data)

    def check_checkpoint(self, path, data: dict) -> None:
        """Refuse ``data`` (read from ``path``) with one line unless this scene can load it."""
        path = Path(path)
        fmt = data.get("format")
        if fmt is None or fmt.shape != () or not np.issubdtype(fmt.dtype, np.integer):
            raise CheckpointError(f"checkpoint {path}: has no format number; it is not a "
                                  f"checkpoint of this program (format {CHECKPOINT_FORMAT})")
        if int(fmt) != CHECKPOINT_FORMAT:
            raise CheckpointError(f"checkpoint {path}: format {int(fmt)}, this program reads "
                                  f"format {CHECKPOINT_FORMAT}")
        if str(data.get("fingerprint")) != self.scene.fingerprint:
            raise CheckpointError(
                f"checkpoint {path} was written by scene {str(data.get('scene_name'))!r} "
                f"({str(data.get('fingerprint'))}), not by this scene {self.scene.name!r} "
                f"({self.scene.fingerprint}); restart with the scene file it came from")
        missing = [k for k in self.state_arrays() if k not in data]
        if missing:
            raise CheckpointError(f"checkpoint {path}: has no {', '.join(map(repr, missing))} "
                                  f"array{'s' if len(missing) > 1 else ''}; it holds "
                                  f"{', '.join(sorted(data))}")
        count = int(data["num_particles"])
        if count != self.num_particles:
            raise CheckpointError(f"checkpoint {path}: holds {count} particles, this scene has "
                                  f"{self.num_particles}")

    def load_checked(self, path, data: dict) -> None:
        """The model and the rand() stream from checked checkpoint ``data``."""
        try:
            self.model.load(data)
        except (ModelStateError, ValueError, KeyError) as exc:
            raise CheckpointError(f"checkpoint {path}: {exc}") from None
        _set_rng_state(data["rng_state"])


def write_checkpoint(path, arrays: dict) -> Path:
    """Write atomically (a temporary file renamed), so a reader never sees half of it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
    return path


MAPPED_FROM = 1 << 16  # bytes: smaller members are read


def _mapped_arrays(path: Path) -> dict[str, np.ndarray]:
    """read_checkpoint(mapped=True)'s arrays: each stored .npy member mapped where its
    bytes lie in the archive (after its local header), the others read."""
    out = {}
    with zipfile.ZipFile(path) as archive, open(path, "rb") as fh:
        for info in archive.infolist():
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if info.compress_type != zipfile.ZIP_STORED:
                with archive.open(info) as member:
                    out[name] = np.lib.format.read_array(member, allow_pickle=False)
                continue
            fh.seek(info.header_offset)
            local = fh.read(30)
            if local[:4] != b"PK\x03\x04":
                raise zipfile.BadZipFile(f"member {info.filename}: no local header")
            start = info.header_offset + 30 + int.from_bytes(local[26:28], "little") + \
                int.from_bytes(local[28:30], "little")
            fh.seek(start)
            version = np.lib.format.read_magic(fh)
            header = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                np.lib.format.read_array_header_2_0
            shape, fortran, dtype = header(fh)
            if dtype.hasobject:
                raise ValueError(f"member {info.filename}: holds Python objects")
            if int(np.prod(shape, dtype=np.int64)) == 0:
                out[name] = np.zeros(shape, dtype=dtype)
                continue
            mapped = np.memmap(path, dtype=dtype, mode="r", offset=fh.tell(), shape=shape,
                               order="F" if fortran else "C")
            # the small ones (scalars, the scene's name) read as plain arrays
            out[name] = mapped if mapped.nbytes >= MAPPED_FROM else np.array(mapped)
    return out


ZIP_MAGIC = b"PK\x03\x04"  # what every .npz (a zip archive) starts with


def read_checkpoint(path, mapped: bool = False) -> dict[str, np.ndarray]:
    """All arrays of a checkpoint file, or CheckpointError saying why it cannot be one.
    ``mapped``: the arrays stored uncompressed (np.savez's) as read-only memory maps of
    the file, so that a reader of a few rows (a process of a decomposed run taking its
    share) reads those pages alone."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(ZIP_MAGIC))
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path}: cannot be read ({exc.strerror or exc})") \
            from None
    if head != ZIP_MAGIC:
        raise CheckpointError(f"checkpoint {path}: not a checkpoint (an .npz archive written "
                              f"by particles run); its first bytes are {head!r}")
    if not zipfile.is_zipfile(path):  # the archive's directory, written last, is missing
        raise CheckpointError(f"checkpoint {path}: truncated (the archive ends before its "
                              f"directory, {path.stat().st_size} bytes); use an earlier "
                              f"checkpoint")
    try:
        if mapped:
            return _mapped_arrays(path)
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise CheckpointError(f"checkpoint {path}: damaged ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'no detail'})") \
            from None
