"""Frames of a decomposed run: each process writes its piece, process 0 the whole.

Per frame, process k writes ``frame_00000/piece_000k.vtu`` (output.write_vtu, its owned
particles with their global ``id``); process 0 writes ``frame_00000.pvtu``, the parallel
VTK file naming the pieces, and the ``<name>.pvd`` series over the .pvtu files, so
ParaView opens the run as one time series. Collective: every process calls ``write``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .output import DEFAULT_ENCODING, FrameWriter, _as_vtk, write_pvd, write_vtu


def write_pvtu(path: Path, pieces: list[str], points: np.ndarray,
               point_data: Mapping[str, np.ndarray]) -> Path:
    """The .pvtu naming ``pieces`` (paths relative to it); arrays declared as in
    ``points`` and ``point_data`` (one piece's, each piece has the same arrays)."""
    def declare(name, array):
        array = np.asarray(array)
        components = 1 if array.ndim == 1 else array.shape[1]
        return (f'<PDataArray type="{_as_vtk(array)[1]}" Name={quoteattr(name)} '
                f'NumberOfComponents="{components}"/>')
    points = np.asarray(points)
    point_type = "Float64" if points.dtype == np.float64 else "Float32"
    xml = ('<?xml version="1.0"?>\n'
           '<VTKFile type="PUnstructuredGrid" version="1.0" byte_order="LittleEndian" '
           'header_type="UInt64">\n<PUnstructuredGrid GhostLevel="0">\n'
           f'<PPointData>{"".join(declare(k, v) for k, v in point_data.items())}</PPointData>\n'
           f'<PPoints><PDataArray type="{point_type}" Name="Points" '
           f'NumberOfComponents="3"/></PPoints>\n'
           + "".join(f"<Piece Source={quoteattr(p)}/>\n" for p in pieces)
           + '</PUnstructuredGrid>\n</VTKFile>\n')
    path.write_text(xml)
    return path


class ParallelFrameWriter(FrameWriter):
    """FrameWriter's series, each frame a .pvtu over one .vtu piece per process."""

    def __init__(self, directory, name: str, transport, field_data=None,
                 encoding: str = DEFAULT_ENCODING):
        self.transport = t = transport
        init = super().__init__
        # the folder exists before any process writes into it; a failure on one process
        # (here and below) stops all of them with its line (Transport.agree)
        t.agree(lambda: init(directory, name, field_data, encoding) if t.is_root else None)
        t.agree(lambda: None if t.is_root else init(directory, name, field_data, encoding))

    def resume(self, until_time: float) -> int:
        t = self.transport
        kept = t.agree(lambda: FrameWriter.resume(self, until_time) if t.is_root else 0)
        self.frames = self.transport.bcast(self.frames)
        return self.transport.bcast(kept)

    def write(self, time: float, points: np.ndarray, point_data: Mapping[str, np.ndarray],
              field_data: Mapping[str, object] | None = None):
        if not math.isfinite(time):
            raise ValueError(f"frame time must be finite, got {time}")
        t = self.transport
        stem = f"frame_{len(self.frames):05d}"
        folder = self.directory / stem
        fname = f"{stem}.pvtu"

        def piece():
            folder.mkdir(exist_ok=True)
            write_vtu(folder / f"piece_{t.rank:04d}.vtu", points, point_data,
                      {"TimeValue": np.float64(time), **self.field_data,
                       **(field_data or {})}, self.encoding)

        def whole():
            if t.is_root:
                pieces = [f"{stem}/piece_{r:04d}.vtu" for r in range(t.size)]
                write_pvtu(self.directory / fname, pieces, points, point_data)
                write_pvd(self.pvd_path, self.frames + [(float(time), fname)])

        t.agree(piece)  # every piece is complete before the .pvtu names it
        t.agree(whole)
        self.frames.append((float(time), fname))
        return self.directory / fname
