"""`particles run`: every built-in scene, frames read back with meshio, restart, Ctrl-C."""
import csv
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from particles.cli import main
from particles.runner import run_scene
from particles.scene import builtin_names, load_scene

meshio = pytest.importorskip("meshio")
ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("velocity", "density", "pressure")


def read_series(out: Path, name: str):
    sets = ET.parse(out / f"{name}.pvd").getroot().findall("./Collection/DataSet")
    return [(float(s.get("timestep")), meshio.read(out / s.get("file"))) for s in sets]


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scene_runs_10_steps_and_its_frames_read_back(tmp_path, name, capsys):
    scene = load_scene(name)
    assert main(["run", name, "--steps", "10", "--every", "5", "--backend", "numpy",
                 "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "step 10/10" in err and "particles/s" in err and "left" in err
    series = read_series(tmp_path, scene.name)
    assert len(series) == 3
    times = [t for t, _ in series]
    assert times[0] == 0.0 and times == sorted(times)
    for _t, mesh in series:
        assert mesh.points.shape == (scene.num_particles, 3)
        assert len(mesh.cells[0].data) == scene.num_particles
        for f in FIELDS:
            assert f in mesh.point_data
        assert mesh.point_data["velocity"].shape == (scene.num_particles, 3)
        assert mesh.point_data["density"].size == scene.num_particles
        assert np.isfinite(mesh.points).all()
    if scene.model == "dem":  # DEM has no density or pressure: zero arrays
        assert not series[-1][1].point_data["density"].any()
        np.testing.assert_allclose(series[0][1].points, scene.create_model("numpy")
                                   .get_array("position")[:, :3])
    rows = list(csv.DictReader((tmp_path / "diagnostics.csv").open()))
    assert [int(r["step"]) for r in rows] == [0, 5, 10]
    for key in ("time", "dt", "kinetic_energy", "max_speed", "density_min", "density_mean",
                "density_max", "particles_lost"):
        assert key in rows[0]
    assert int(rows[-1]["particles_lost"]) == 0
    assert (tmp_path / "checkpoint_00000010.npz").exists()


def _state(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("name", ["sphere-drop", "dambreak"])
def test_restart_continues_bit_for_bit(tmp_path, name):
    scene = load_scene(name)
    straight = run_scene(scene, steps=20, out=tmp_path / "a", backend="numpy", every=5)
    first = run_scene(scene, steps=10, out=tmp_path / "b", backend="numpy", every=5)
    second = run_scene(scene, steps=20, out=tmp_path / "b", backend="numpy", every=5,
                       restart=first.checkpoint)
    a, b = _state(straight.checkpoint), _state(second.checkpoint)
    keys = ("position", "velocity", "rng_state", "params") + \
        (("density",) if scene.model == "sph" else ())
    for key in keys:
        np.testing.assert_array_equal(a[key].view(np.uint8), b[key].view(np.uint8), err_msg=key)
    assert int(a["steps"]) == int(b["steps"]) == 20 and float(a["time"]) == float(b["time"])
    # the restarted folder holds one series 0..20, as the straight run's
    ta = [t for t, _ in read_series(tmp_path / "a", scene.name)]
    tb = [t for t, m in read_series(tmp_path / "b", scene.name)]
    assert ta == tb
    rows = lambda d: [r["step"] for r in csv.DictReader((d / "diagnostics.csv").open())]  # noqa
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    last_a = read_series(tmp_path / "a", scene.name)[-1][1]
    last_b = read_series(tmp_path / "b", scene.name)[-1][1]
    np.testing.assert_array_equal(last_a.points, last_b.points)


def test_a_checkpoint_from_before_sph_period_z_restarts(tmp_path):
    """Checkpoints hold SimParams' bytes; those written before sphPeriodZ (the periods'
    bytes missing) restart as if written now, with the periods 0; other sizes are refused."""
    from particles.params import SimParams
    before = SimParams.sphPeriodZ.offset
    scene = load_scene("dambreak")
    first = run_scene(scene, steps=5, out=tmp_path / "now", backend="numpy", every=5)
    with np.load(first.checkpoint) as z:
        data = {k: z[k] for k in z.files}
    assert not data["params"][before:].view(np.float32).any()  # not periodic
    old = tmp_path / "old.npz"
    np.savez(old, **{**data, "params": data["params"][:before]})
    again = run_scene(scene, steps=10, out=tmp_path / "a", backend="numpy", every=5,
                      restart=first.checkpoint)
    from_old = run_scene(scene, steps=10, out=tmp_path / "b", backend="numpy", every=5,
                         restart=old)
    a, b = _state(again.checkpoint), _state(from_old.checkpoint)
    for key in ("position", "velocity", "density", "params"):
        np.testing.assert_array_equal(a[key].view(np.uint8), b[key].view(np.uint8), err_msg=key)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{**data, "params": data["params"][:before - 4]})
    with pytest.raises(Exception, match=f"SimParams has {before - 4} bytes"):
        run_scene(scene, steps=10, out=tmp_path / "c", backend="numpy", restart=bad)


def test_a_checkpoint_of_another_scene_is_refused(tmp_path, capsys):
    first = run_scene(load_scene("random"), steps=1, out=tmp_path, backend="numpy")
    assert main(["run", "default", "--restart", str(first.checkpoint), "--backend", "numpy",
                 "--out", str(tmp_path / "x")]) == 2
    assert "written by scene 'random'" in capsys.readouterr().err


def test_time_sets_the_end_of_a_dem_run(tmp_path):
    result = run_scene(load_scene("default"), end_time=2.0, out=tmp_path, backend="numpy")
    assert result.steps == 4 and result.time == 2.0


def test_ctrl_c_stops_cleanly_and_keeps_readable_files(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "particles", "run", "default", "--steps",
                             "100000", "--every", "3", "--backend", "numpy", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.time() + 60
    while time.time() < deadline and len(list(out.glob("frame_*.vtu"))) < 3:
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "stopped by Ctrl-C" in err and "Traceback" not in err
    series = read_series(out, "default")
    assert len(series) >= 3
    rows = list(csv.DictReader((out / "diagnostics.csv").open()))
    assert len(rows) == len(series)
    checkpoints = sorted(out.glob("checkpoint_*.npz"))
    assert len(checkpoints) == 1 and not list(out.glob("*.tmp*"))
    stopped = int(_state(checkpoints[0])["steps"])
    assert stopped == int(rows[-1]["step"]) and stopped < 100000
    assert series[-1][0] == float(rows[-1]["time"])
    # and it continues from there
    more = run_scene(load_scene("default"), steps=stopped + 2, out=out, backend="numpy",
                     restart=checkpoints[0])
    assert more.steps == stopped + 2
