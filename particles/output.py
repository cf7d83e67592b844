"""Frames for ParaView and a diagnostics table.

``write_vtu`` writes one VTK XML UnstructuredGrid (``.vtu``): each particle a vertex cell,
the named point arrays (scalars or 3-vectors) and field data (numbers or strings: the
time as ``TimeValue``, so that a plain file series plays in time, the model, the units,
the labels of ``type``). ``write_pvd`` writes the ``.pvd`` collection naming each frame
with its time; ``FrameWriter`` keeps a run's series of both. A piece of a larger frame
(one rank's particles) is one ``write_vtu`` call.

The data are appended raw binary, compressed with zlib by default
(``ENCODINGS``; docs/FRAMES.md has the sizes and write times that chose it, measured by
scripts/bench_frames.py). VTK's XML reader (ParaView, pyvista) reads every encoding;
``read_vtu`` reads back what this module writes.
"""
from __future__ import annotations

import base64
import csv
import math
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

_VTK_TYPES = {np.dtype(np.float32): "Float32", np.dtype(np.float64): "Float64",
              np.dtype(np.int8): "Int8", np.dtype(np.int32): "Int32",
              np.dtype(np.int64): "Int64", np.dtype(np.uint8): "UInt8",
              np.dtype(np.uint32): "UInt32", np.dtype(np.uint64): "UInt64"}
_NUMPY_TYPES = {v: k for k, v in _VTK_TYPES.items()}
_VTK_VERTEX = 1
_HEADER = np.dtype("<u8")  # header_type="UInt64"
_BLOCK = 1 << 15           # VTK's own block size for compressed data

# name -> (VTK compressor or None, placement); zlib is the default (docs/FRAMES.md)
ENCODINGS = {"zlib": ("vtkZLibDataCompressor", "appended"),
             "lz4": ("vtkLZ4DataCompressor", "appended"),
             "raw": (None, "appended"),
             "base64": (None, "inline")}
DEFAULT_ENCODING = "zlib"
ZLIB_LEVEL = 1  # the fastest level: nearly the size of level 6 (docs/FRAMES.md)


def check_encoding(encoding: str) -> str:
    if encoding not in ENCODINGS:
        raise ValueError(f"frame encoding must be one of {tuple(ENCODINGS)}; got {encoding!r}")
    if encoding == "lz4":
        try:
            import lz4.block  # noqa: F401
        except ImportError:
            raise ValueError("frame encoding 'lz4' needs the lz4 package: "
                             "python3 -m pip install lz4") from None
    return encoding


def _compress(data: bytes, encoding: str) -> bytes:
    """VTK's compressed layout: [blocks, block size, last block size, compressed sizes...]
    then the blocks."""
    if encoding == "zlib":
        pack = lambda b: zlib.compress(b, ZLIB_LEVEL)
    else:
        import lz4.block
        pack = lambda b: lz4.block.compress(b, store_size=False)
    blocks = [pack(data[i:i + _BLOCK]) for i in range(0, len(data), _BLOCK)]
    header = [len(blocks), _BLOCK, len(data) % _BLOCK] + [len(b) for b in blocks]
    return np.asarray(header, dtype=_HEADER).tobytes() + b"".join(blocks)


def _payload(array: np.ndarray, encoding: str) -> bytes:
    data = np.ascontiguousarray(array).tobytes()
    if ENCODINGS[encoding][0] is not None:
        return _compress(data, encoding)
    return np.asarray([len(data)], dtype=_HEADER).tobytes() + data


def _as_vtk(values) -> tuple[np.ndarray, str]:
    """(array, VTK type) for numbers; strings become NUL-terminated bytes of type String."""
    if isinstance(values, str):
        values = [values]
    if isinstance(values, (list, tuple)) and values and all(isinstance(v, str) for v in values):
        raw = b"".join(v.encode("utf-8") + b"\0" for v in values)
        return np.frombuffer(raw, dtype=np.uint8), "String"
    array = np.asarray(values)
    if array.ndim == 0:
        array = array.reshape(1)
    if array.dtype not in _VTK_TYPES:
        array = array.astype(np.float64 if array.dtype.kind == "f"
                             else np.uint8 if array.dtype.kind == "b" else np.int64)
    return array, _VTK_TYPES[array.dtype]


class _Document:
    """Collects data arrays: inline, or appended with their offsets."""

    def __init__(self, encoding: str):
        self.encoding = check_encoding(encoding)
        self.inline = ENCODINGS[encoding][1] == "inline"
        self.blobs: list[bytes] = []
        self.offset = 0

    def array(self, name: str, values, field: bool = False) -> str:
        array, vtk_type = _as_vtk(values)
        count = len(values) if isinstance(values, (list, tuple)) else 1
        shape = (f'NumberOfTuples="{count if vtk_type == "String" else len(array)}"' if field
                 else f'NumberOfComponents="{1 if array.ndim == 1 else array.shape[1]}"')
        head = f'<DataArray type="{vtk_type}" Name={quoteattr(name)} {shape}'
        blob = _payload(array, self.encoding)
        if self.inline:
            return f'{head} format="binary">{base64.b64encode(blob).decode("ascii")}</DataArray>'
        self.blobs.append(blob)
        self.offset += len(blob)
        return f'{head} format="appended" offset="{self.offset - len(blob)}"/>'


def write_vtu(path: str | Path, points: np.ndarray, point_data: Mapping[str, np.ndarray],
              field_data: Mapping[str, object] | None = None,
              encoding: str = DEFAULT_ENCODING) -> Path:
    """One frame (or one piece of it): ``points`` (N, 3), point arrays of N scalars or
    (N, 3) vectors, and ``field_data`` (name -> a number, an array or strings)."""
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
    doc = _Document(encoding)
    fields = "".join(doc.array(name, value, field=True)
                     for name, value in (field_data or {}).items())
    arrays = "".join(doc.array(name, values) for name, values in point_data.items())
    coordinates = doc.array("Points", points)
    index = np.int32 if n < 2**31 - 1 else np.int64  # VTK widens them to vtkIdType itself
    cells = (doc.array("connectivity", np.arange(n, dtype=index))
             + doc.array("offsets", np.arange(1, n + 1, dtype=index))
             + doc.array("types", np.full(n, _VTK_VERTEX, dtype=np.uint8)))
    compressor = ENCODINGS[encoding][0]
    xml = ('<?xml version="1.0"?>\n'
           '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
           f'header_type="UInt64"{f" compressor={quoteattr(compressor)}" if compressor else ""}>'
           '\n<UnstructuredGrid>\n'
           + (f'<FieldData>{fields}</FieldData>\n' if fields else '')
           + f'<Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n'
           f'<PointData>{arrays}</PointData>\n'
           f'<Points>{coordinates}</Points>\n'
           f'<Cells>{cells}</Cells>\n'
           '</Piece>\n</UnstructuredGrid>\n')
    with path.open("wb") as f:
        f.write(xml.encode("utf-8"))
        if doc.blobs:
            f.write(b'<AppendedData encoding="raw">\n_')
            for blob in doc.blobs:
                f.write(blob)
            f.write(b"\n</AppendedData>\n")
        f.write(b"</VTKFile>\n")
    return path


def write_pvd(path: str | Path, frames: Sequence[tuple[float, str]]) -> Path:
    """The collection: each (time, file name relative to the .pvd) as one DataSet."""
    path = Path(path)
    entries = "\n".join(f'  <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(f)}/>'
                        for t, f in frames)
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" '
                    'version="0.1" byte_order="LittleEndian">\n<Collection>\n'
                    f'{entries}\n</Collection>\n</VTKFile>\n')
    return path


def read_pvd(path: str | Path) -> list[tuple[float, Path]]:
    """(time, frame path) of each DataSet of a collection, in its order."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ValueError(f"{path}: not a readable .pvd collection ({exc})") from None
    return [(float(d.get("timestep")), path.parent / d.get("file"))
            for d in root.findall("./Collection/DataSet")]


def _decompress(data: bytes, start: int, compressor: str | None) -> tuple[bytes, int]:
    """(the array's bytes, where the next one starts)."""
    if compressor is None:
        size = int(np.frombuffer(data, _HEADER, 1, start)[0])
        start += _HEADER.itemsize
        return data[start:start + size], start + size
    blocks = int(np.frombuffer(data, _HEADER, 1, start)[0])
    header = np.frombuffer(data, _HEADER, 3 + blocks, start)
    if compressor == "vtkZLibDataCompressor":
        unpack = zlib.decompress
    else:
        import lz4.block
        unpack = lambda b: lz4.block.decompress(b, uncompressed_size=int(header[1]))
    pos = start + (3 + blocks) * _HEADER.itemsize
    out = []
    for size in header[3:]:
        out.append(unpack(data[pos:pos + int(size)]))
        pos += int(size)
    return b"".join(out), pos


def read_vtu(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, object]]:
    """(points, point arrays, field data) of a frame this module wrote (any encoding);
    String field data come back as lists of str."""
    path = Path(path)
    raw = path.read_bytes()
    cut = raw.find(b'<AppendedData encoding="raw">')
    appended = b""
    if cut >= 0:
        start = raw.index(b"_", cut) + 1
        appended = raw[start:raw.rindex(b"\n</AppendedData>")]
        raw = raw[:cut] + b"</VTKFile>"
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise ValueError(f"{path}: not a readable .vtu frame ({exc})") from None
    compressor = root.get("compressor")

    def values(element) -> object:
        if element.get("format") == "appended":
            data, _ = _decompress(appended, int(element.get("offset")), compressor)
        else:
            data, _ = _decompress(base64.b64decode(element.text), 0, compressor)
        if element.get("type") == "String":
            return [s.decode("utf-8") for s in data.split(b"\0")[:-1]]
        array = np.frombuffer(data, _NUMPY_TYPES[element.get("type")])
        components = int(element.get("NumberOfComponents", "1"))
        return array.reshape(-1, components) if components > 1 else array

    grid = root.find("UnstructuredGrid")
    field = {e.get("Name"): values(e) for e in grid.findall("./FieldData/DataArray")}
    piece = grid.find("Piece")
    points = values(piece.find("./Points/DataArray"))
    data = {e.get("Name"): values(e) for e in piece.findall("./PointData/DataArray")}
    return points, data, field


class FrameWriter:
    """``frame_00000.vtu``, ... in ``directory`` and ``<name>.pvd`` listing them with times.

    ``field_data``: what every frame carries besides its ``TimeValue`` (model, units, ...).
    """

    def __init__(self, directory: str | Path, name: str = "particles",
                 field_data: Mapping[str, object] | None = None,
                 encoding: str = DEFAULT_ENCODING):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.pvd_path = self.directory / f"{name}.pvd"
        self.field_data = dict(field_data or {})
        self.encoding = check_encoding(encoding)
        self.frames: list[tuple[float, str]] = []

    def resume(self, until_time: float) -> int:
        """Continue an earlier run's series: keep its frames up to ``until_time``, number on.

        Returns how many frames were kept. Frames after ``until_time`` (written
        past the checkpoint a restart starts from) are dropped from the .pvd
        and will be written again.
        """
        if not self.pvd_path.exists():
            return 0
        kept = [(t, p.name) for t, p in read_pvd(self.pvd_path)
                if t <= until_time * (1 + 1e-12) + 1e-300]
        self.frames = kept
        write_pvd(self.pvd_path, self.frames)
        return len(kept)

    def write(self, time: float, points: np.ndarray, point_data: Mapping[str, np.ndarray],
              field_data: Mapping[str, object] | None = None) -> Path:
        """One frame; ``field_data``: this frame's own, besides the writer's."""
        if not math.isfinite(time):
            raise ValueError(f"frame time must be finite, got {time}")
        fname = f"frame_{len(self.frames):05d}.vtu"
        path = write_vtu(self.directory / fname, points, point_data,
                         {"TimeValue": np.float64(time), **self.field_data,
                          **(field_data or {})}, self.encoding)
        self.frames.append((float(time), fname))
        write_pvd(self.pvd_path, self.frames)  # each time: an interrupted run stays readable
        return path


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
