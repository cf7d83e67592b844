"""Checkpoints that cannot lie: `particles run --restart` refuses, in one line and with exit
status 2, every file it cannot continue from bit for bit, before it writes anything."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from particles.cli import main
from particles.runner import run_scene
from particles.scene import load_scene
from particles.simulation import CHECKPOINT_FORMAT, CheckpointError, Simulation


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A real checkpoint of the scene 'default' at step 3, and its arrays."""
    out = tmp_path_factory.mktemp("first")
    result = run_scene(load_scene("default"), steps=3, out=out, backend="numpy",
                       log=open("/dev/null", "w"))
    with np.load(result.checkpoint) as z:
        return result.checkpoint, {k: z[k] for k in z.files}


def refused(capsys, tmp_path, path, *extra) -> str:
    """Run `particles run default --restart path`; the one line it refuses with."""
    out = tmp_path / "run"
    status = main(["run", "default", "--restart", str(path), "--backend", "numpy",
                   "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("particles run: error: ")
    assert not out.exists()  # refused before anything is written
    return lines[0]


def edited(tmp_path, data, **changes) -> str:
    path = tmp_path / "edited.npz"
    arrays = {k: v for k, v in {**data, **changes}.items() if v is not None}
    np.savez(path, **arrays)
    return str(path)


def test_the_good_checkpoint_continues(good, tmp_path, capsys):
    path, _ = good
    assert main(["run", "default", "--restart", str(path), "--steps", "4", "--backend",
                 "numpy", "--out", str(tmp_path / "run")]) == 0
    assert "step 4/4" in capsys.readouterr().err


def test_a_truncated_checkpoint(good, tmp_path, capsys):
    path, _ = good
    cut = tmp_path / "cut.npz"
    raw = path.read_bytes()
    for size in (100, len(raw) // 2, len(raw) - 10):
        cut.write_bytes(raw[:size])
        line = refused(capsys, tmp_path, cut)
        assert "truncated" in line and "BadZipFile" not in line


@pytest.mark.parametrize("content", [b"hello\n", bytes(range(256)) * 20, b"\x93NUMPY\x01\x00"],
                         ids=["text", "bytes", "npy"])
def test_a_file_that_is_no_archive(tmp_path, capsys, content):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(content)
    line = refused(capsys, tmp_path, garbage)
    assert "not a checkpoint" in line and "pickle" not in line


def test_a_damaged_member(good, tmp_path, capsys):
    path, _ = good
    raw = bytearray(path.read_bytes())
    at = raw.index(b"\x93NUMPY", raw.index(b"position.npy")) + 400  # inside the positions
    raw[at] ^= 0xFF
    damaged = tmp_path / "damaged.npz"
    damaged.write_bytes(bytes(raw))
    assert "damaged" in refused(capsys, tmp_path, damaged)


def test_a_missing_file(tmp_path, capsys):
    assert "cannot be read" in refused(capsys, tmp_path, tmp_path / "nowhere.npz")


def test_a_checkpoint_of_another_scene(good, tmp_path, capsys):
    path, _ = good
    status = main(["run", "random", "--restart", str(path), "--backend", "numpy", "--out",
                   str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert status == 2 and "written by scene 'default'" in err and len(err.splitlines()) == 1


def test_positions_of_another_particle_count(good, tmp_path, capsys):
    _, data = good
    line = refused(capsys, tmp_path, edited(tmp_path, data, position=data["position"][:100]))
    assert "position has shape (100, 4)" in line and "(16384, 4)" in line
    line = refused(capsys, tmp_path, edited(tmp_path, data, num_particles=np.array(100)))
    assert "holds 100 particles, this scene has 16384" in line


@pytest.mark.parametrize("key", ["velocity", "rng_state", "steps", "params", "time"])
def test_a_missing_array(good, tmp_path, capsys, key):
    _, data = good
    line = refused(capsys, tmp_path, edited(tmp_path, data, **{key: None}))
    assert f"has no '{key}' array" in line


@pytest.mark.parametrize("fmt", [CHECKPOINT_FORMAT - 1, CHECKPOINT_FORMAT + 1])
def test_another_format_version(good, tmp_path, capsys, fmt):
    _, data = good
    line = refused(capsys, tmp_path, edited(tmp_path, data, format=np.array(fmt)))
    assert f"format {fmt}, this program reads format {CHECKPOINT_FORMAT}" in line
    assert "has no format number" in refused(capsys, tmp_path,
                                             edited(tmp_path, data, format=None))


def test_a_refused_checkpoint_restores_nothing(good, tmp_path):
    _, data = good
    sim = Simulation(load_scene("default"), "numpy")
    before = sim.model.get_array("position").copy()
    with pytest.raises(CheckpointError):
        sim.load_checkpoint(edited(tmp_path, data, velocity=None))
    np.testing.assert_array_equal(sim.model.get_array("position"), before)
    assert sim.steps == 0


@pytest.mark.parametrize("end", [["--steps", "3"], ["--steps", "2"], ["--time", "1.25"],
                                 ["--time", "1.5"]])
def test_an_end_not_beyond_the_checkpoint(good, tmp_path, capsys, end):
    """--steps and --time are the run's end (absolute): one at or before the checkpoint's
    step 3 (t = 1.5 at the sample's dt 0.5) is refused, not run as 'step 3/2 100%'."""
    path, _ = good
    line = refused(capsys, tmp_path, path, *end)
    assert f"{' '.join(end)} is not beyond the checkpoint" in line
    assert "step 3" in line and "not steps to add" in line


def test_the_scenes_end_not_beyond_the_checkpoint(tmp_path):
    scene = dataclasses.replace(load_scene("default").with_overrides(num_particles=512),
                                steps=4)
    first = run_scene(scene, steps=6, out=tmp_path / "a", backend="numpy",
                      log=open("/dev/null", "w"))
    with pytest.raises(ValueError, match=r"the scene's end \(step 4\) is not beyond .*step 6"):
        run_scene(scene, out=tmp_path / "b", backend="numpy", restart=first.checkpoint)
    assert not (tmp_path / "b").exists()
