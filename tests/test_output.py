"""Frames that ParaView opens, read back with a real VTK reader (meshio)."""
import csv
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from particles.output import DiagnosticsWriter, FrameWriter, write_vtu

meshio = pytest.importorskip("meshio")


def test_a_frame_reads_back_with_points_and_fields(tmp_path):
    rng = np.random.default_rng()
    pts = rng.uniform(-1, 1, (257, 3)).astype(np.float32)
    vel = rng.normal(size=(257, 3)).astype(np.float32)
    rho = rng.uniform(990, 1010, 257).astype(np.float32)
    path = write_vtu(tmp_path / "f.vtu", pts, {"velocity": vel, "density": rho})
    mesh = meshio.read(path)
    np.testing.assert_array_equal(mesh.points, pts)
    np.testing.assert_array_equal(mesh.point_data["velocity"], vel)
    np.testing.assert_array_equal(mesh.point_data["density"].ravel(), rho)
    assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == 257


def test_the_collection_lists_every_frame_with_its_time(tmp_path):
    writer = FrameWriter(tmp_path / "run")
    for k in range(3):
        writer.write(0.5 * k, np.zeros((4, 3)), {"pressure": np.full(4, k, np.float32)})
    root = ET.parse(writer.pvd_path).getroot()
    sets = root.findall("./Collection/DataSet")
    assert [float(s.get("timestep")) for s in sets] == [0.0, 0.5, 1.0]
    last = meshio.read(tmp_path / "run" / sets[-1].get("file"))
    assert (last.point_data["pressure"] == 2).all()


def test_bad_frames_are_refused(tmp_path):
    with pytest.raises(ValueError, match="shape"):
        write_vtu(tmp_path / "x.vtu", np.zeros((3, 2)), {})
    with pytest.raises(ValueError, match="density"):
        write_vtu(tmp_path / "x.vtu", np.zeros((3, 3)), {"density": np.zeros(2)})


def test_diagnostics_csv(tmp_path):
    d = DiagnosticsWriter(tmp_path / "d.csv")
    d.write({"time": 0.0, "kinetic_energy": 1.5, "lost": 0})
    d.write({"time": 0.1, "kinetic_energy": 1.25, "lost": 1})
    d.close()
    rows = list(csv.DictReader((tmp_path / "d.csv").open()))
    assert rows[1] == {"time": "0.1", "kinetic_energy": "1.25", "lost": "1"}
