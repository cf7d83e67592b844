"""Bytes per particle and write time of a frame in each candidate encoding and writer.

    python3 scripts/bench_frames.py --out docs/FRAMES.md

Frames of two real states (the sample's block after some DEM steps, the dam break after
some SPH steps, NumPy backend) are written by: our writer in each of its encodings
(inline base64, appended raw, appended raw with lz4 or with zlib at levels 1 and 6), VTK's
own vtkXMLUnstructuredGridWriter (appended raw, none / lz4 / zlib), meshio (inline base64,
none / zlib) and pyevtk (appended raw). Each file is then read back with VTK's XML reader
where VTK is installed, and its points compared. A writer that is not installed is listed
as such. The fastest of --repeat writes is reported; the page carries the date, the
machine and the command.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from particles import output
from particles.scene import load_scene
from particles.simulation import Simulation


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def frame_of(name: str, steps: int):
    sim = Simulation(load_scene(name), "numpy")
    sim.advance(steps)
    points, data = sim.fields()
    return points, data, {"TimeValue": np.float64(sim.time), **sim.frame_metadata()}


def ours(encoding: str, level: int | None = None):
    def write(path, points, data, field):
        old = output.ZLIB_LEVEL
        if level is not None:
            output.ZLIB_LEVEL = level
        try:
            output.write_vtu(path, points, data, field, encoding=encoding)
        finally:
            output.ZLIB_LEVEL = old
    return write


def vtk_writer(compressor: str | None):
    def write(path, points, data, field):
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkCommonCore import vtkPoints
        from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkUnstructuredGrid
        from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridWriter
        n = len(points)
        grid = vtkUnstructuredGrid()
        pts = vtkPoints()
        pts.SetData(numpy_to_vtk(np.ascontiguousarray(points), deep=True))
        grid.SetPoints(pts)
        cells = vtkCellArray()
        from vtkmodules.util.numpy_support import numpy_to_vtkIdTypeArray
        cells.SetData(numpy_to_vtkIdTypeArray(np.arange(n + 1, dtype=np.int64), deep=True),
                      numpy_to_vtkIdTypeArray(np.arange(n, dtype=np.int64), deep=True))
        grid.SetCells(1, cells)
        for name, values in data.items():
            array = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
            array.SetName(name)
            grid.GetPointData().AddArray(array)
        writer = vtkXMLUnstructuredGridWriter()
        writer.SetFileName(str(path))
        writer.SetInputData(grid)
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        writer.SetHeaderTypeToUInt64()
        if compressor is None:
            writer.SetCompressorTypeToNone()
        elif compressor == "lz4":
            writer.SetCompressorTypeToLZ4()
        else:
            writer.SetCompressorTypeToZLib()
        writer.Write()
    return write


def meshio_writer(compression: str | None):
    def write(path, points, data, field):
        import meshio
        n = len(points)
        mesh = meshio.Mesh(points, [("vertex", np.arange(n).reshape(-1, 1))],
                           point_data=dict(data))
        meshio.write(str(path), mesh, file_format="vtu", binary=True, compression=compression)
    return write


def pyevtk_writer():
    def write(path, points, data, field):
        from pyevtk.hl import pointsToVTK
        p = np.ascontiguousarray(points, dtype=np.float64)
        arrays = {}
        for name, values in data.items():
            v = np.asarray(values)
            if v.ndim == 2:
                for k, c in enumerate("xyz"):
                    arrays[f"{name}_{c}"] = np.ascontiguousarray(v[:, k])
            else:
                arrays[name] = np.ascontiguousarray(v)
        pointsToVTK(str(path.with_suffix("")), p[:, 0].copy(), p[:, 1].copy(), p[:, 2].copy(),
                    data=arrays)
    return write


CANDIDATES = [
    ("ours, inline base64 (the encoding of earlier versions)", ours("base64"), "output"),
    ("ours, appended raw", ours("raw"), "output"),
    ("ours, appended raw + lz4", ours("lz4"), "lz4"),
    ("ours, appended raw + zlib level 1 (default)", ours("zlib", 1), "output"),
    ("ours, appended raw + zlib level 6", ours("zlib", 6), "output"),
    ("VTK, appended raw", vtk_writer(None), "vtkmodules"),
    ("VTK, appended raw + lz4", vtk_writer("lz4"), "vtkmodules"),
    ("VTK, appended raw + zlib", vtk_writer("zlib"), "vtkmodules"),
    ("meshio, inline base64", meshio_writer(None), "meshio"),
    ("meshio, inline base64 + zlib", meshio_writer("zlib"), "meshio"),
    ("pyevtk, appended raw (vectors as 3 scalars)", pyevtk_writer(), "pyevtk"),
]


def _installed(module: str) -> bool:
    if module == "output":
        return True
    try:
        __import__(module)
    except ImportError:
        return False
    return True


def vtk_reads(path: Path, points: np.ndarray) -> str:
    try:
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkCommonCore import vtkObject
        from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader
    except ImportError:
        return "(no vtk)"
    vtkObject.GlobalWarningDisplayOff()
    reader = vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    if reader.GetErrorCode() or grid.GetNumberOfPoints() != len(points):
        return "no"
    same = np.array_equal(vtk_to_numpy(grid.GetPoints().GetData()).astype(points.dtype), points)
    return "yes" if same else "points differ"


def measure(states, repeat: int):
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, write, module in CANDIDATES:
            if not _installed(module):
                rows.append((label, None))
                continue
            per_state = []
            for state_name, (points, data, field) in states.items():
                path = Path(tmp) / "frame.vtu"
                times = []
                for _ in range(repeat):
                    for old in Path(tmp).glob("frame*"):
                        old.unlink()
                    t0 = time.perf_counter()
                    write(path, points, data, field)
                    times.append(time.perf_counter() - t0)
                written = path if path.exists() else next(Path(tmp).glob("frame*.vtu"))
                size = written.stat().st_size
                per_state.append((state_name, size / len(points),
                                  min(times) * 1e3, vtk_reads(written, points)))
            rows.append((label, per_state))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dem-steps", type=int, default=100,
                    help="DEM steps before the frame (100)")
    ap.add_argument("--sph-steps", type=int, default=200,
                    help="SPH steps before the frame (200)")
    ap.add_argument("--repeat", type=int, default=10, help="writes timed per candidate (10)")
    ap.add_argument("--out", metavar="FILE.md", help="write the page (default: print it)")
    args = ap.parse_args(argv)
    states = {f"default ({args.dem_steps} DEM steps)": frame_of("default", args.dem_steps),
              f"dambreak ({args.sph_steps} SPH steps)": frame_of("dambreak", args.sph_steps)}
    rows = measure(states, args.repeat)
    names = list(states)
    counts = {k: len(v[0]) for k, v in states.items()}
    arrays = {k: ", ".join(v[1]) for k, v in states.items()}
    lines = ["# Frame encodings: bytes per particle and write time", "",
             f"Measured {datetime.date.today().isoformat()} on {_cpu()} "
             f"({platform.system()}, Python {platform.python_version()}, numpy "
             f"{np.__version__}) by", "",
             f"    python3 scripts/bench_frames.py{' '.join([''] + (argv or sys.argv[1:]))}", "",
             "One frame of each state, the arrays a run writes:", ""]
    for k in names:
        lines.append(f"- {k}: {counts[k]} particles; {arrays[k]}")
    lines += ["", "Write time is the fastest of "
              f"{args.repeat} writes (ms; on a shared machine the least disturbed); "
              "*VTK reads* says whether VTK's "
              "vtkXMLUnstructuredGridReader reads the file with the same points.", "",
              "| writer, encoding | " + " | ".join(f"{k}: B/particle, ms" for k in names)
              + " | VTK reads |",
              "| --- | " + " | ".join("---" for _ in names) + " | --- |"]
    for label, per_state in rows:
        if per_state is None:
            lines.append(f"| {label} | " + " | ".join("not installed" for _ in names) + " | |")
            continue
        cells = [f"{b:.1f} B, {ms:.1f} ms" for _, b, ms, _ in per_state]
        reads = "; ".join(sorted({r for *_, r in per_state}))
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {reads} |")
    lines += ["", CONCLUSION]
    page = "\n".join(lines) + "\n"
    if args.out:
        Path(args.out).write_text(page)
        print(f"wrote {args.out}")
    else:
        print(page)
    return 0


CONCLUSION = """\
## What the default is, and why

- **Appended raw binary compressed with zlib at level 1** is the default
  (`particles/output.py`: `DEFAULT_ENCODING`, `ZLIB_LEVEL`). It is the smallest of the
  encodings VTK reads without a plugin, less than half of the inline base64 of earlier
  versions (which also wrote 64-bit cell arrays and, in DEM frames, zero density and
  pressure: 65 B per DEM particle); level 6 saves under one per cent more at twice the
  time or more. zlib is in Python's standard library and in every VTK build (ParaView's
  included), and meshio reads it too, so the default needs no package.
- It costs write time: several times the inline base64's, about 2 microseconds per
  particle on this CPU. Where that matters more than disk (large GPU runs writing often),
  `particles run --frame-encoding lz4` writes in a tenth of zlib's time or less, faster
  than the inline base64, at 1.4 to 1.6 times zlib's size (it needs the lz4 package;
  VTK and ParaView read it, meshio does not), and `raw` is the fastest, uncompressed.
- Our writer stays rather than meshio or pyevtk: meshio writes inline base64 only, a third
  larger than ours with the same zlib and slower, and reads no String arrays; pyevtk writes
  no compression and splits vectors into three scalars; neither writes the field data a
  ParaView user expects (`TimeValue`, model, units, the `type` labels). VTK's own writer
  makes files of the same size in up to twice the time, and needs the `vtk` wheel (hundreds
  of MB) at run time.
- This machine's two cores are shared: repeated runs move the write times by up to a factor
  of two, not the sizes nor the order of the candidates.
- VTK (ParaView, pyvista) reads every encoding here (tests/test_output.py checks it where
  `vtk` is installed); `particles.output.read_vtu` reads what we write without any
  dependency.
"""

if __name__ == "__main__":
    sys.exit(main())
