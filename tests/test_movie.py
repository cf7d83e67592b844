"""`particles movie`: a run's frames drawn off screen into a GIF or an MP4."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("OpenGL")
PIL = pytest.importorskip("PIL")

from PIL import Image  # noqa: E402

from particles.cli import main  # noqa: E402
from particles.output import read_pvd, read_vtu  # noqa: E402
from particles.render.movie import FrameView, draw_frames, make_movie  # noqa: E402
from particles.render.snapshot import take_snapshot  # noqa: E402
from particles.runner import run_scene  # noqa: E402
from particles.scene import load_scene  # noqa: E402

SIZE = (160, 120)
LABEL_ROWS = 26  # the time stamped at the top left


@pytest.fixture(scope="module")
def dem_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("dem")
    run_scene(load_scene("default"), steps=30, every=10, out=out, backend="numpy")
    return out


@pytest.fixture(scope="module")
def sph_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sph")
    run_scene(load_scene("dambreak"), steps=12, every=4, out=out, backend="numpy")
    return out


def gif_frames(path):
    with Image.open(path) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
    return frames


def test_the_first_frame_is_the_snapshot_of_the_scene(dem_run):
    """Drawn from the frame file alone, it is what `particles snapshot` draws of the scene."""
    images, info = draw_frames(dem_run, size=SIZE)
    assert info["frames"] == 4 and info["kind"] == "dem" and info["color"] == "index"
    shot, _ = take_snapshot(load_scene("default"), steps=0, size=SIZE, backend="numpy")
    np.testing.assert_array_equal(images[0][LABEL_ROWS:], shot[LABEL_ROWS:])
    assert (images[0][:LABEL_ROWS] != shot[:LABEL_ROWS]).any()  # the stamped time
    later, _ = take_snapshot(load_scene("default"), steps=30, size=SIZE, backend="numpy")
    np.testing.assert_array_equal(images[-1][LABEL_ROWS:], later[LABEL_ROWS:])


def test_a_gif_of_a_dem_run_has_every_frame(dem_run, tmp_path, capsys):
    out = tmp_path / "run.gif"
    assert main(["movie", str(dem_run), "--out", str(out), "--size", "160x120"]) == 0
    assert "4 frames" in capsys.readouterr().out
    frames = gif_frames(out)
    assert len(frames) == 4 and frames[0].shape == (120, 160, 3)
    assert not np.array_equal(frames[0], frames[-1])  # the block has fallen
    half = gif_frames(make_movie(dem_run, tmp_path / "half.gif", size=SIZE, stride=2)["path"])
    assert len(half) == 2


def test_a_movie_without_out_is_the_run_folder_name_gif_here(dem_run, tmp_path, monkeypatch,
                                                              capsys):
    monkeypatch.chdir(tmp_path)
    pvd = next(dem_run.glob("*.pvd"))
    for run in (dem_run, pvd):  # the folder, or its .pvd file
        assert main(["movie", str(run), "--size", "80x60", "--stride", "3"]) == 0
        assert capsys.readouterr().out.startswith(f"{dem_run.name}.gif: 2 frames")
    assert len(gif_frames(tmp_path / f"{dem_run.name}.gif")) == 2


def test_an_sph_movie_colours_by_speed_over_one_range_walls_grey(sph_run):
    images, info = draw_frames(sph_run, size=SIZE)
    assert info["color"] == "speed" and info["frames"] == len(read_pvd(
        next(sph_run.glob("*.pvd"))))
    points, data, field = read_vtu(sorted(sph_run.glob("frame_*.vtu"))[-1])
    view = FrameView(points, data, field, sph_run)
    speed = view.field_values("speed")
    assert np.isnan(speed[data["type"] == 1]).all()  # walls: drawn grey
    assert np.isfinite(speed[data["type"] == 0]).all() and np.nanmax(speed) > 0
    assert view.particle_radius == 0.5 * load_scene("dambreak").sph.dx
    assert not np.array_equal(images[0], images[-1])
    np.testing.assert_array_equal(view.box(), load_scene("dambreak").create_model("numpy").box())


def test_an_sph_movie_frame_is_the_snapshot_of_the_scene(sph_run):
    """The tank's box, the fit and the colours as `particles snapshot --color speed` draws."""
    images, _ = draw_frames(sph_run, size=SIZE)
    shot, _ = take_snapshot(load_scene("dambreak"), steps=0, size=SIZE, backend="numpy")
    # the snapshot's colour range is its own frame's, the movie's the whole run's: compare
    # where neither draws a particle or the legend, the background and the box
    legend_top = SIZE[1] - 60
    movie, snap = images[0][LABEL_ROWS:legend_top], shot[LABEL_ROWS:legend_top]
    box = (snap == 255).all(axis=2)  # the white wire box of the tank
    assert box.sum() > 50
    assert (movie[box] == 255).all(axis=1).mean() > 0.95
    assert (movie == snap).all(axis=2).mean() > 0.9
    density, info = draw_frames(sph_run, size=SIZE, color="density")
    assert info["color"] == "density" and not np.array_equal(density[-1], images[-1])


def test_an_mp4_with_imageio(sph_run, tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    made = make_movie(sph_run, tmp_path / "run.mp4", size=SIZE, fps=5)
    with imageio.get_reader(made["path"]) as reader:
        frames = [f for f in reader]
    assert len(frames) == made["frames"] == 4 and frames[0].shape == (120, 160, 3)


def test_bad_movie_requests_get_one_line(dem_run, tmp_path, capsys):
    for args, says in (([str(dem_run), "--out", str(tmp_path / "x.avi")],
                        "--out must name a .gif or .mp4 file"),
                       ([str(tmp_path / "none"), "--out", str(tmp_path / "x.gif")],
                        "no such run folder"),
                       ([str(dem_run), "--out", str(tmp_path / "x.gif"), "--color", "density"],
                        "colour field 'density': a DEM run's frames have ('index', 'speed')")):
        assert main(["movie", *args]) == 2
        err = capsys.readouterr().err
        assert says in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    empty = tmp_path / "two"
    empty.mkdir()
    (empty / "a.pvd").write_text("x")
    (empty / "b.pvd").write_text("x")
    assert main(["movie", str(empty), "--out", str(tmp_path / "x.gif")]) == 2
    assert "found a.pvd, b.pvd" in capsys.readouterr().err
