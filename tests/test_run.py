"""`particles run`: every built-in scene, frames read back, restart, Ctrl-C, frames by time."""
import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from particles.cli import main
from particles.output import read_pvd, read_vtu
from particles.runner import run_scene
from particles.scene import builtin_names, load_scene

ROOT = Path(__file__).resolve().parents[1]
FIELDS = {"dem": ("velocity", "radius", "id"),
          "sph": ("velocity", "density", "pressure", "type", "mass", "smoothing_length", "id")}


def read_series(out: Path, name: str):
    """(time, frame) of each frame of the run's .pvd; a frame has .points, .point_data and
    .field_data."""
    return [(t, SimpleNamespace(**dict(zip(("points", "point_data", "field_data"),
                                           read_vtu(path)))))
            for t, path in read_pvd(out / f"{name}.pvd")]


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
    for t, mesh in series:
        assert mesh.points.shape == (scene.num_particles, 3)
        assert sorted(mesh.point_data) == sorted(FIELDS[scene.model])
        assert mesh.point_data["velocity"].shape == (scene.num_particles, 3)
        np.testing.assert_array_equal(mesh.point_data["id"], np.arange(scene.num_particles))
        assert np.isfinite(mesh.points).all()
        assert mesh.field_data["TimeValue"].tolist() == [t]
        assert mesh.field_data["model"] == [scene.model.upper()]
        assert mesh.field_data["scene"] == [scene.name] and mesh.field_data["units"]
    if scene.model == "dem":
        np.testing.assert_allclose(series[0][1].points, scene.create_model("numpy")
                                   .get_array("position")[:, :3])
        assert (series[0][1].point_data["radius"] == np.float32(1 / 64)).all()
    else:
        data = series[0][1].point_data
        assert series[0][1].field_data["type_labels"] == ["fluid", "wall"]
        assert (data["mass"] > 0).all() and (data["smoothing_length"] > 0).all()
    rows = list(csv.DictReader((tmp_path / "diagnostics.csv").open()))
    assert [int(r["step"]) for r in rows] == [0, 5, 10]
    density = ("density_min", "density_mean", "density_max") if scene.model == "sph" else ()
    assert list(rows[0]) == ["step", "time", "dt", "kinetic_energy", "max_speed", *density,
                             "particles_lost"]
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


@pytest.mark.parametrize("name", ["dambreak", "default"])
def test_frames_by_simulated_time_come_at_the_first_step_reaching_each_multiple(tmp_path,
                                                                              name):
    scene = load_scene(name)
    every_time = 0.002 if scene.model == "sph" else 1.5  # DEM: 0.5 per step
    end = 0.0075 if scene.model == "sph" else 7.0
    result = run_scene(scene, end_time=end, every_time=every_time, out=tmp_path,
                       backend="numpy")
    series = read_series(tmp_path, scene.name)
    rows = list(csv.DictReader((tmp_path / "diagnostics.csv").open()))
    times = [t for t, _ in series]
    assert times[0] == 0.0 and len(times) == len(rows)
    for k, (t, row) in enumerate(zip(times[1:-1], rows[1:-1]), start=1):
        target = k * every_time
        assert t >= target * (1 - 1e-12), (k, t)
        assert t - float(row["dt"]) < target, (k, t)  # the step before had not reached it
        assert float(row["time"]) == pytest.approx(t, rel=1e-8)
    # the end, 3/4 (SPH) or 2/3 (DEM) of an interval after the last multiple, is a frame
    assert len(times) == int(end / every_time) + 2 and times[-1] == result.time


def test_every_time_on_the_command_line(tmp_path, capsys):
    assert main(["run", "default", "--steps", "6", "--every-time", "1.0", "--backend",
                 "numpy", "--out", str(tmp_path)]) == 0
    assert [t for t, _ in read_series(tmp_path, "default")] == [0.0, 1.0, 2.0, 3.0]
    for bad, says in ((["--every-time", "0"], "'0' is not a finite number > 0"),
                      (["--every-time", "abc"], "'abc' is not a finite number > 0"),
                      (["--every-time", "1", "--every", "2"], "not allowed with argument")):
        with pytest.raises(SystemExit) as stop:
            main(["run", "default", "--steps", "2", *bad])
        assert stop.value.code == 2
        assert says in capsys.readouterr().err
    with pytest.raises(ValueError, match="--every or --every-time, not both"):
        run_scene(load_scene("default"), steps=2, every=1, every_time=1.0, out=tmp_path)


@pytest.mark.parametrize("steps, frames", [(10, [0, 5, 10]), (11, [0, 5, 10]),
                                           (12, [0, 5, 10]), (13, [0, 5, 10, 13])])
def test_the_end_gets_a_frame_only_when_it_is_not_a_near_duplicate(tmp_path, steps, frames):
    """A frame at the end of a run only when at least half an interval after the last one."""
    run_scene(load_scene("default"), steps=steps, every=5, out=tmp_path, backend="numpy")
    assert [t / 0.5 for t, _ in read_series(tmp_path, "default")] == frames
    rows = list(csv.DictReader((tmp_path / "diagnostics.csv").open()))
    assert [int(r["step"]) for r in rows] == frames


def test_a_restart_by_time_continues_the_series_of_the_straight_run(tmp_path):
    scene = load_scene("dambreak")
    straight = run_scene(scene, end_time=0.012, every_time=0.004, out=tmp_path / "a",
                         backend="numpy")
    first = run_scene(scene, end_time=0.006, every_time=0.004, out=tmp_path / "b",
                      backend="numpy")
    run_scene(scene, end_time=0.012, every_time=0.004, out=tmp_path / "b", backend="numpy",
              restart=first.checkpoint)
    ta = [t for t, _ in read_series(tmp_path / "a", scene.name)]
    tb = [t for t, _ in read_series(tmp_path / "b", scene.name)]
    assert ta[-1] == straight.time
    # the first run's end (0.006, half an interval past 0.004) is a frame of its own
    assert tb == sorted(ta + [first.time])


def test_the_progress_line_takes_the_time_as_a_number_or_a_function():
    import io

    from particles.runner import Progress
    for given in (lambda: 2.5, 2.5):
        log = io.StringIO()
        p = Progress(log, 100, 10, None, 0, 0.0)
        p.update(5, given, force=True)
        assert "step 5/10  t = 2.5  [" in log.getvalue()


def test_the_frame_encoding_is_chosen_on_the_command_line(tmp_path, capsys):
    for encoding, marker in (("raw", b'<AppendedData encoding="raw">'),
                             ("base64", b'format="binary"')):
        out = tmp_path / encoding
        assert main(["run", "default", "--steps", "1", "--backend", "numpy", "--out", str(out),
                     "--frame-encoding", encoding]) == 0
        frame = (out / "frame_00000.vtu").read_bytes()
        assert marker in frame and b"compressor" not in frame[:400]
        np.testing.assert_array_equal(read_vtu(out / "frame_00000.vtu")[0],
                                      load_scene("default").create_model("numpy")
                                      .get_array("position")[:, :3])
    with pytest.raises(SystemExit):
        main(["run", "default", "--frame-encoding", "gzip"])
    assert "invalid choice: 'gzip'" in capsys.readouterr().err
