"""Frames that ParaView opens: read back with our reader and with VTK's own XML reader."""
import csv
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from particles.output import (
    DEFAULT_ENCODING,
    ENCODINGS,
    DiagnosticsWriter,
    FrameWriter,
    read_pvd,
    read_vtu,
    write_pvd,
    write_vtu,
)


def random_frame(n, dtype=np.float32):
    rng = np.random.default_rng()
    pts = rng.uniform(-1, 1, (n, 3)).astype(dtype)
    data = {"velocity": rng.normal(size=(n, 3)).astype(dtype),
            "density": rng.uniform(990, 1010, n).astype(dtype),
            "type": rng.integers(0, 2, n).astype(np.int32),
            "id": np.arange(n, dtype=np.int32)}
    field = {"TimeValue": np.float64(rng.uniform()), "model": "SPH",
             "type_labels": ["fluid", "wall"], "particle_spacing": np.float64(0.01)}
    return pts, data, field


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
@pytest.mark.parametrize("n", [0, 1, 257, 40000])  # 40000: several compressed blocks
def test_a_frame_reads_back_in_every_encoding(tmp_path, encoding, n):
    if encoding == "lz4":
        pytest.importorskip("lz4")
    pts, data, field = random_frame(n)
    path = write_vtu(tmp_path / "f.vtu", pts, data, field, encoding=encoding)
    points, back, fields = read_vtu(path)
    np.testing.assert_array_equal(points.reshape(-1, 3), pts)
    assert sorted(back) == sorted(data)
    for name, values in data.items():
        np.testing.assert_array_equal(back[name].reshape(values.shape), values, err_msg=name)
        assert back[name].dtype == values.dtype
    assert fields["TimeValue"].tolist() == [field["TimeValue"]]
    assert fields["model"] == ["SPH"] and fields["type_labels"] == ["fluid", "wall"]


def test_float64_frames_stay_float64(tmp_path):
    pts, data, field = random_frame(100, np.float64)
    points, back, _ = read_vtu(write_vtu(tmp_path / "f.vtu", pts, data, field))
    assert points.dtype == np.float64 and back["density"].dtype == np.float64
    np.testing.assert_array_equal(points, pts)


def test_the_default_is_appended_raw_binary_compressed_with_zlib(tmp_path):
    pts, data, field = random_frame(5000)
    default = write_vtu(tmp_path / "d.vtu", pts, data, field)
    inline = write_vtu(tmp_path / "b.vtu", pts, data, field, encoding="base64")
    head = default.read_bytes()[:2000]
    assert DEFAULT_ENCODING == "zlib"
    assert b'compressor="vtkZLibDataCompressor"' in head
    assert b'<AppendedData encoding="raw">' in default.read_bytes()
    assert b'format="appended"' in head and b'format="binary"' not in head
    assert default.stat().st_size < 0.75 * inline.stat().st_size


def test_vtk_reads_every_encoding_with_its_time_and_labels(tmp_path):
    vtk = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkObject
    vtkObject.GlobalWarningDisplayOff()
    pts, data, field = random_frame(40000)
    for encoding in sorted(ENCODINGS):
        if encoding == "lz4" and not _has("lz4"):
            continue
        path = write_vtu(tmp_path / f"{encoding}.vtu", pts, data, field, encoding=encoding)
        reader = vtk.vtkXMLUnstructuredGridReader()
        reader.SetFileName(str(path))
        reader.Update()
        assert reader.GetErrorCode() == 0, encoding
        grid = reader.GetOutput()
        assert grid.GetNumberOfPoints() == grid.GetNumberOfCells() == len(pts), encoding
        assert grid.GetCellType(0) == 1  # VTK_VERTEX: ParaView draws every particle
        np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData()), pts)
        for name, values in data.items():
            np.testing.assert_array_equal(vtk_to_numpy(grid.GetPointData().GetArray(name)),
                                          values, err_msg=f"{encoding} {name}")
        fd = grid.GetFieldData()
        assert fd.GetArray("TimeValue").GetValue(0) == field["TimeValue"]
        labels = fd.GetAbstractArray("type_labels")
        assert [labels.GetValue(i) for i in range(labels.GetNumberOfValues())] == \
            ["fluid", "wall"]
        assert fd.GetAbstractArray("model").GetValue(0) == "SPH"


def test_a_file_series_plays_in_time_in_vtk(tmp_path):
    """ParaView reads the time of a plain frame_*.vtu series from TimeValue."""
    pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader
    writer = FrameWriter(tmp_path)
    times = [0.0, 0.125, 0.5]
    for t in times:
        writer.write(t, np.zeros((3, 3)), {"id": np.arange(3, dtype=np.int32)})
    seen = []
    for _, path in read_pvd(writer.pvd_path):
        reader = vtkXMLUnstructuredGridReader()
        reader.SetFileName(str(path))
        reader.Update()
        seen.append(reader.GetOutput().GetFieldData().GetArray("TimeValue").GetValue(0))
    assert seen == times


def _has(module):
    try:
        __import__(module)
    except ImportError:
        return False
    return True


def test_meshio_reads_frames_without_string_field_data(tmp_path):
    meshio = pytest.importorskip("meshio")
    pts, data, _ = random_frame(300)
    mesh = meshio.read(write_vtu(tmp_path / "f.vtu", pts, data, {"TimeValue": 0.5}))
    np.testing.assert_array_equal(mesh.points, pts)
    np.testing.assert_array_equal(mesh.point_data["velocity"], data["velocity"])
    assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == 300


def test_the_collection_lists_every_frame_with_its_time(tmp_path):
    writer = FrameWriter(tmp_path / "run", field_data={"model": "DEM"})
    for k in range(3):
        writer.write(0.5 * k, np.zeros((4, 3)), {"pressure": np.full(4, k, np.float32)})
    root = ET.parse(writer.pvd_path).getroot()
    sets = root.findall("./Collection/DataSet")
    assert [float(s.get("timestep")) for s in sets] == [0.0, 0.5, 1.0]
    _, last, field = read_vtu(tmp_path / "run" / sets[-1].get("file"))
    assert (last["pressure"] == 2).all()
    assert field["TimeValue"].tolist() == [1.0] and field["model"] == ["DEM"]


def test_write_pvd_is_the_series_alone(tmp_path):
    """The collection on its own (what a parallel writer puts over its pieces)."""
    path = write_pvd(tmp_path / "s.pvd", [(0.0, "a.vtu"), (0.25, "b.vtu")])
    assert [(t, p.name) for t, p in read_pvd(path)] == [(0.0, "a.vtu"), (0.25, "b.vtu")]


def test_bad_frames_are_refused(tmp_path):
    with pytest.raises(ValueError, match="shape"):
        write_vtu(tmp_path / "x.vtu", np.zeros((3, 2)), {})
    with pytest.raises(ValueError, match="density"):
        write_vtu(tmp_path / "x.vtu", np.zeros((3, 3)), {"density": np.zeros(2)})
    with pytest.raises(ValueError, match=r"encoding must be one of \('zlib', 'lz4', 'raw', "
                                         r"'base64'\); got 'gzip'"):
        write_vtu(tmp_path / "x.vtu", np.zeros((3, 3)), {}, encoding="gzip")
    with pytest.raises(ValueError, match="not a readable .pvd"):
        (tmp_path / "bad.pvd").write_text("<VTKFile")
        read_pvd(tmp_path / "bad.pvd")


def test_diagnostics_csv(tmp_path):
    d = DiagnosticsWriter(tmp_path / "d.csv")
    d.write({"time": 0.0, "kinetic_energy": 1.5, "lost": 0})
    d.write({"time": 0.1, "kinetic_energy": 1.25, "lost": 1})
    d.close()
    rows = list(csv.DictReader((tmp_path / "d.csv").open()))
    assert rows[1] == {"time": "0.1", "kinetic_energy": "1.25", "lost": "1"}
