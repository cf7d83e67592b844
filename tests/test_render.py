"""Off-screen drawing checked by its pixels (OSMesa here, EGL on a GPU machine).

Known states are drawn with the sample's camera (eye at distance 3, 60 degree
field of view) and checked against numbers computed in the test from the
sample's formulas, not from the renderer's own code.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers.gl import offscreen_missing

if offscreen_missing():  # one line: the library and the package that brings it
    pytest.skip(offscreen_missing(), allow_module_level=True)

from helpers.imagediff import compare  # noqa: E402

from particles import cli  # noqa: E402
from particles.render.context import OffscreenContext  # noqa: E402
from particles.render.snapshot import load_png, take_snapshot  # noqa: E402
from particles.scene import load_scene  # noqa: E402

GOLDEN = Path(__file__).parent / "golden" / "default_step0.png"
SAMPLE_BACKGROUND = (64, 64, 64)       # clear colour 0.25 as 8-bit unorm: round(63.75)
THESIS_BACKGROUND = (255, 255, 204)    # (1.0, 1.0, 0.8)
EYE_DISTANCE = 3.0
FOV = 60.0


def project(point, width, height):
    """Window pixel (column, row from the top) of a world point under the start camera."""
    x, y, z = point
    z_eye = z - EYE_DISTANCE
    f = 1.0 / math.tan(math.radians(FOV) / 2)
    ndc_x = f / (width / height) * x / -z_eye
    ndc_y = f * y / -z_eye
    return (ndc_x + 1) / 2 * width, (1 - ndc_y) / 2 * height


@pytest.fixture(scope="module")
def gl():
    """One off-screen context for the module's direct renderer tests."""
    with OffscreenContext(400, 300) as context:
        yield context


def draw(context, positions, radius=0.2, mode="spheres", look="sample", cube=False,
         collider=False, collider_pos=(-1.2, -0.8, 0.8), collider_radius=0.2):
    from particles.render.camera import Camera
    from particles.render.renderer import SceneRenderer
    positions = np.asarray(positions, dtype=np.float32)
    renderer = SceneRenderer(len(positions), radius, look)
    try:
        renderer.set_window_size(context.width, context.height)
        renderer.particles.upload_positions(positions)
        camera = Camera()
        renderer.draw(camera.modelview(), Camera.projection(context.width, context.height),
                      collider_pos, collider_radius, mode, show_cube=cube, show_collider=collider)
        return context.read_pixels()
    finally:
        renderer.delete()


def lit_pixels(image, background=SAMPLE_BACKGROUND):
    return np.any(image != np.array(background, dtype=np.uint8), axis=2)


ORIGIN = [(0.0, 0.0, 0.0, 1.0)]


def test_one_particle_lands_on_its_projected_centre(gl):
    image = draw(gl, ORIGIN)
    rows, cols = np.nonzero(lit_pixels(image))
    # pixel (c, r) covers [c, c + 1): the centre of the projected origin is at 200, 150
    centre_x, centre_y = project((0, 0, 0), gl.width, gl.height)
    assert abs(cols.mean() + 0.5 - centre_x) <= 2.0
    assert abs(rows.mean() + 0.5 - centre_y) <= 2.0


def test_sprite_radius_follows_the_point_size_formula(gl):
    radius = 0.2
    image = draw(gl, ORIGIN, radius=radius)
    # gl_PointSize = pointRadius * pointScale / dist, pointScale = height / tan(fov / 2)
    diameter = radius * (gl.height / math.tan(math.radians(FOV / 2))) / EYE_DISTANCE
    area = lit_pixels(image).sum()
    assert abs(math.sqrt(area / math.pi) - diameter / 2) <= 1.0
    rows, cols = np.nonzero(lit_pixels(image))
    assert abs((cols.max() - cols.min() + 1) - diameter) <= 2.0


def test_sphere_is_brighter_toward_the_light(gl):
    image = draw(gl, ORIGIN, radius=0.2)
    red = image[:, :, 0].astype(int)
    cx, cy = project((0, 0, 0), gl.width, gl.height)
    r = 0.2 * (gl.height / math.tan(math.radians(FOV / 2))) / EYE_DISTANCE / 2
    at = lambda dx, dy: red[int(cy - dy * r), int(cx + dx * r)]  # noqa: E731 (dy up)
    # light (0.577, 0.577, 0.577): upper right lit, lower left dark
    assert at(0.5, 0.5) > at(0, 0) > at(-0.5, -0.5)
    assert at(-0.6, -0.6) == 0  # facing away: black (drawn, not discarded)
    brightest_row, brightest_col = np.unravel_index(np.argmax(red), red.shape)
    # N = L at N.xy = (0.577, 0.577): the highlight is there, at full colour
    assert abs(brightest_col + 0.5 - (cx + 0.577 * r)) <= 1.5
    assert abs(brightest_row + 0.5 - (cy - 0.577 * r)) <= 1.5
    assert red.max() >= 250
    # particle 0 of the colour ramp is red
    assert (image[brightest_row, brightest_col, 1] == 0
            and image[brightest_row, brightest_col, 2] == 0)


def test_background_is_exactly_the_clear_colour(gl):
    image = draw(gl, ORIGIN)
    assert tuple(image[0, 0]) == SAMPLE_BACKGROUND
    assert (~lit_pixels(image)).sum() > 0.95 * image.shape[0] * image.shape[1]


def test_collider_is_red(gl):
    centre = (-0.5, 0.3, 0.0)
    image = draw(gl, ORIGIN, collider=True, collider_pos=centre, collider_radius=0.2)
    col, row = project(centre, gl.width, gl.height)
    assert tuple(image[int(row), int(col)]) == (255, 0, 0)


def test_cube_edges_are_white(gl):
    image = draw(gl, [(5.0, 5.0, 5.0, 1.0)], cube=True)  # the particle is off screen
    for midpoint in [(0.0, 1.0, 1.0), (0.0, -1.0, 1.0), (1.0, 0.0, 1.0), (-1.0, 0.0, -1.0)]:
        col, row = project(midpoint, gl.width, gl.height)
        patch = image[int(row) - 1:int(row) + 2, int(col) - 1:int(col) + 2].reshape(-1, 3)
        assert any(tuple(p) == (255, 255, 255) for p in patch), midpoint
    pixels = image.reshape(-1, 3)
    # no colour
    assert np.all(pixels[:, 0] == pixels[:, 1]) and np.all(pixels[:, 1] == pixels[:, 2])


def test_points_mode_draws_one_pixel_and_differs_from_spheres(gl):
    points = draw(gl, ORIGIN, mode="points")
    spheres = draw(gl, ORIGIN, mode="spheres")
    lit = lit_pixels(points)
    assert lit.sum() == 1
    row, col = np.argwhere(lit)[0]
    assert tuple(points[row, col]) == (255, 0, 0)  # the ramp's first colour, unshaded
    assert lit_pixels(spheres).sum() > 100
    assert not np.array_equal(points, spheres)


def test_thesis_look_cream_background_blue_particles(gl):
    image = draw(gl, ORIGIN, look="thesis")
    assert tuple(image[0, 0]) == THESIS_BACKGROUND
    particle = image[lit_pixels(image, THESIS_BACKGROUND)]
    assert len(particle) > 100
    assert np.all(particle[:, 0] == 0) and np.all(particle[:, 1] == 0)
    assert particle[:, 2].max() >= 250


def test_default_scene_step_0_matches_the_golden_image():
    """Regenerate (after a deliberate change) with:
    particles snapshot default --steps 0 --backend numpy --gl osmesa \
--out tests/golden/default_step0.png
    """
    image, info = take_snapshot(load_scene("default"), steps=0, backend="numpy")
    golden = load_png(GOLDEN)
    difference = compare(image, golden)
    assert difference.within_tolerance, f"{info.gl}: {difference}"


def test_snapshot_steps_let_the_particles_fall():
    from particles import rng
    scene = load_scene("random").with_overrides(num_particles=512, grid_size=32)
    rng.srand(7)  # the same random start for both pictures
    before, _ = take_snapshot(scene, steps=0, size=(160, 120), backend="numpy")
    rng.srand(7)
    after, info = take_snapshot(scene, steps=200, size=(160, 120), backend="numpy")
    assert info.steps == 200 and info.positions == "copy"
    coloured = lambda im: lit_pixels(im) & (im[:, :, 0] != im[:, :, 1])  # noqa: E731 (not the cube)
    rows_before, rows_after = np.nonzero(coloured(before))[0], np.nonzero(coloured(after))[0]
    # the random cloud (mean row about 76 of 120) settles toward the floor (about 95)
    assert rows_after.mean() > rows_before.mean() + 10


def test_snapshot_command_writes_a_png(tmp_path, capsys):
    out = tmp_path / "shot.png"
    status = cli.main(["snapshot", "default", "-n", "300", "--grid", "16", "--out", str(out),
                       "--size", "200x100", "--mode", "points", "--look", "thesis",
                       "--backend", "numpy", "--steps", "2"])
    assert status == 0
    image = load_png(out)
    assert image.shape == (100, 200, 3)
    assert tuple(image[0, 0]) == THESIS_BACKGROUND
    assert "positions by copy" in capsys.readouterr().out


def test_snapshot_without_out_writes_the_scene_name_png_here(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["snapshot", "sphere-drop", "--size",
                     "80x60", "--backend", "numpy"]) == 0
    assert load_png(tmp_path / "sphere-drop.png").shape == (60, 80, 3)
    assert capsys.readouterr().out.startswith("sphere-drop.png: 80x60")


@pytest.mark.parametrize("argv, message", [
    (["snapshot", "nope", "--out", "x.png"], "not a built-in scene nor a .toml file"),
    (["snapshot", "--out", "x.jpg"], "must name a .png file"),
    (["snapshot", "--out", "x.png", "--size", "640"], "size must be 'WxH'"),
    (["snapshot", "--out", "x.png", "--size", "0x10"], "image width must be in [1, 16384], got 0"),
    (["snapshot", "--out", "x.png", "--mode", "lines"], "invalid choice: 'lines'"),
    (["snapshot", "--out", "x.png", "--steps", "-1"], "--steps: '-1' is not a whole number >= 0"),
    (["snapshot", "--out", "x.png", "--backend", "numpy", "--interop", "on"],
     "interop 'on' is not possible here: the backend is numpy"),
])
def test_snapshot_command_rejects_bad_input_with_one_line(argv, message, tmp_path, capsys,
                                                          monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        status = cli.main(argv)
        raise SystemExit(status)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


@pytest.mark.parametrize("color", ["density", "pressure"])
def test_an_sph_scene_draws_coloured_by_a_field_with_a_legend(color):
    scene = load_scene("dambreak")
    image, info = take_snapshot(scene, steps=2, size=(320, 240), backend="numpy", color=color)
    assert info.positions == "copy"
    legend = image[240 - 60:240 - 10, 10:240]
    assert (np.abs(legend.astype(int) - SAMPLE_BACKGROUND).sum(axis=2) > 0).mean() > 0.9
    red = (image[:, :, 0] > 150) & (image[:, :, 2] < 80)
    blue = (image[:, :, 2] > 150) & (image[:, :, 0] < 80)
    assert red[:170].any() and blue[:170].any()  # the field's range, above the legend
    grey = (image[:, :, 0] == image[:, :, 1]) & (image[:, :, 1] == image[:, :, 2]) & \
        (image[:, :, 0] > 70) & (image[:, :, 0] < 200)
    assert grey[:170].sum() > 50  # the walls
