"""Frames for ParaView and a diagnostics table.

``FrameWriter`` writes one VTK XML UnstructuredGrid (``.vtu``) per frame, each
particle a vertex cell whose point arrays are the named fields (scalars or
3-vectors), and keeps a ``.pvd`` collection naming every frame with its time,
so ParaView opens the whole run as a time series. Data are base64 inline
binary (``format="binary"``, UInt64 headers): compact, and readable by VTK,
ParaView and meshio without an appended-data section.
"""
from __future__ import annotations

import base64
import csv
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

_VTK_TYPES = {np.dtype(np.float32): "Float32", np.dtype(np.float64): "Float64",
              np.dtype(np.int32): "Int32", np.dtype(np.int64): "Int64",
              np.dtype(np.uint8): "UInt8", np.dtype(np.uint32): "UInt32"}
_VTK_VERTEX = 1


def _encode(array: np.ndarray) -> str:
    data = np.ascontiguousarray(array).tobytes()
    return base64.b64encode(np.uint64(len(data)).tobytes() + data).decode("ascii")


def _data_array(name: str, array: np.ndarray) -> str:
    array = np.asarray(array)
    if array.dtype not in _VTK_TYPES:
        array = array.astype(np.float32 if array.dtype.kind == "f" else np.int64)
    components = 1 if array.ndim == 1 else array.shape[1]
    return (f'<DataArray type="{_VTK_TYPES[array.dtype]}" Name={quoteattr(name)} '
            f'NumberOfComponents="{components}" format="binary">{_encode(array)}</DataArray>')


def write_vtu(path: str | Path, points: np.ndarray, point_data: Mapping[str, np.ndarray]) -> Path:
    """One frame: ``points`` (N, 3) and arrays of N scalars or (N, 3) vectors."""
    path = Path(path)
    points = np.asarray(points)  # float32, or float64 from a float64 state
    if points.dtype != np.float64:
        points = points.astype(np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    n = len(points)
    for name, values in point_data.items():
        if len(values) != n:
            raise ValueError(f"point array {name!r} has {len(values)} values for {n} points")
    arrays = "".join(_data_array(name, values) for name, values in point_data.items())
    cells = (_data_array("connectivity", np.arange(n, dtype=np.int64))
             + _data_array("offsets", np.arange(1, n + 1, dtype=np.int64))
             + _data_array("types", np.full(n, _VTK_VERTEX, dtype=np.uint8)))
    xml = ('<?xml version="1.0"?>\n'
           '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
           'header_type="UInt64">\n<UnstructuredGrid>\n'
           f'<Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n'
           f'<PointData>{arrays}</PointData>\n'
           f'<Points>{_data_array("Points", points)}</Points>\n'
           f'<Cells>{cells}</Cells>\n'
           '</Piece>\n</UnstructuredGrid>\n</VTKFile>\n')
    path.write_text(xml)
    return path


class FrameWriter:
    """``frame_00000.vtu``, ... in ``directory`` and ``<name>.pvd`` listing them with times."""

    def __init__(self, directory: str | Path, name: str = "particles"):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.pvd_path = self.directory / f"{name}.pvd"
        self.frames: list[tuple[float, str]] = []

    def resume(self, until_time: float) -> int:
        """Continue an earlier run's series: keep its frames up to ``until_time``, number on.

        Returns how many frames were kept. Frames after ``until_time`` (written
        past the checkpoint a restart starts from) are dropped from the .pvd
        and will be written again.
        """
        if not self.pvd_path.exists():
            return 0
        try:
            root = ET.parse(self.pvd_path).getroot()
        except ET.ParseError as exc:
            raise ValueError(f"{self.pvd_path}: not a readable .pvd collection ({exc})") from None
        kept = [(float(d.get("timestep")), d.get("file"))
                for d in root.findall("./Collection/DataSet")
                if float(d.get("timestep")) <= until_time * (1 + 1e-12) + 1e-300]
        self.frames = kept
        self._write_collection()
        return len(kept)

    def write(self, time: float, points: np.ndarray, point_data: Mapping[str, np.ndarray]) -> Path:
        if not math.isfinite(time):
            raise ValueError(f"frame time must be finite, got {time}")
        fname = f"frame_{len(self.frames):05d}.vtu"
        path = write_vtu(self.directory / fname, points, point_data)
        self.frames.append((float(time), fname))
        self._write_collection()  # after every frame, so an interrupted run stays readable
        return path

    def _write_collection(self) -> None:
        entries = "\n".join(f'  <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(f)}/>'
                            for t, f in self.frames)
        self.pvd_path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" '
                                 'version="0.1" byte_order="LittleEndian">\n<Collection>\n'
                                 f'{entries}\n</Collection>\n</VTKFile>\n')


class DiagnosticsWriter:
    """A CSV file with one row per output; the header comes from the first row's keys.

    ``resume_after_step``: continue an existing file, keeping its rows whose
    ``step`` is at most that (a restart from a checkpoint at that step).
    """

    def __init__(self, path: str | Path, resume_after_step: int | None = None):
        self.path = Path(path)
        self._file = None
        self._writer = None
        self._kept: list[dict] = []
        if resume_after_step is not None and self.path.exists():
            with self.path.open(newline="") as f:
                self._kept = [r for r in csv.DictReader(f)
                              if "step" in r and int(r["step"]) <= resume_after_step]

    def write(self, row: Mapping[str, float]) -> None:
        if self._writer is None:
            self._file = self.path.open("w", newline="")
            self._writer = csv.DictWriter(self._file, fieldnames=list(row))
            self._writer.writeheader()
            for old in self._kept:
                self._writer.writerow({k: old.get(k, "") for k in row})
        self._writer.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v)
                               for k, v in row.items()})
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
