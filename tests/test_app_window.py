"""The desktop program in a real window: Xvfb, real key and button events from xdotool.

Each test starts ``particles gui`` (1000 particles, NumPy backend) on a
private Xvfb display and checks what it shows: the screen read from Xvfb's
frame buffer file, and the state the program writes with --report-file.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers.gl import window_missing
from helpers.xvfb import Xvfb, stop_process, tools_missing

if window_missing():  # one line: the library or package and what brings it
    pytest.skip(window_missing(), allow_module_level=True)

from helpers.imagediff import compare  # noqa: E402

if tools_missing():
    pytest.skip(f"needs {' and '.join(tools_missing())} (apt-get install xvfb xdotool)",
                allow_module_level=True)

WINDOW = (640, 480)
TIMEOUT = 20.0


@pytest.fixture(scope="module")
def xserver():
    with Xvfb() as server:
        yield server


class RunningProgram:
    """``particles gui`` under test: its process, its report, its window."""

    def __init__(self, xserver, tmp_path, extra=(), scene=("-n", "1000", "--grid", "32")):
        self.x = xserver
        self.report_path = tmp_path / "report.json"
        self.log_path = tmp_path / "gui.log"
        self.log = open(self.log_path, "w")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "particles", "gui", *scene,
             "--backend", "numpy", "--report-file", str(self.report_path), "--max-fps", "60",
             *extra],
            env=xserver.env, stdout=self.log, stderr=subprocess.STDOUT)
        self.wait_for(lambda r: r["frame"] >= 5, "the first frames")
        self.window = self.x.xdotool("search", "--sync", "--name", "CUDA Particles").split()[0]
        # no window manager: give the window the focus and put the pointer on it
        self.x.xdotool("windowfocus", "--sync", self.window)
        self.x.xdotool("mousemove", "--window", self.window, "80", "60")

    def report(self) -> dict:
        return json.loads(self.report_path.read_text())

    def wait_for(self, condition, what: str, timeout: float = TIMEOUT) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise AssertionError(f"the program exited ({self.process.returncode}) waiting "
                                     f"for {what}:\n{self.log_path.read_text()}")
            try:
                report = self.report()
            except (FileNotFoundError, json.JSONDecodeError):
                report = None
            if report is not None and condition(report):
                return report
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}; last report: {report}")

    def frames_later(self, count: int = 5) -> dict:
        """The report at least ``count`` frames after now (so a key has been drawn)."""
        start = self.report()["frame"]
        return self.wait_for(lambda r: r["frame"] >= start + count, f"{count} more frames")

    def key(self, name: str, expect_last_key: str) -> dict:
        self.x.xdotool("key", name)
        self.wait_for(lambda r: r["last_key"] == expect_last_key, f"key {name!r}")
        return self.frames_later()

    def screen(self) -> np.ndarray:
        return self.x.screenshot()[:WINDOW[1], :WINDOW[0]]  # the window sits at (0, 0)

    def drag(self, button: str, start: tuple[int, int], end: tuple[int, int]) -> None:
        """Press ``button`` at ``start`` (window pixels), move to ``end``, release."""
        self.x.xdotool("mousemove", "--window", self.window, str(start[0]), str(start[1]))
        self.frames_later(2)
        self.x.xdotool("mousedown", button)
        self.x.xdotool("mousemove", "--window", self.window, str(end[0]), str(end[1]))
        self.x.xdotool("mouseup", button)

    def stop(self) -> None:
        stop_process(self.process, 10)
        self.log.close()


@pytest.fixture
def program(xserver, tmp_path):
    running = RunningProgram(xserver, tmp_path)
    yield running
    running.stop()


def test_key_2_moves_the_particles(program):
    before = program.key("space", " ")  # paused, so only the key can move them
    after = program.key("2", "2")
    assert after["paused"] and after["steps"] == before["steps"]
    assert after["position_sum"] != pytest.approx(before["position_sum"], abs=1.0)


def test_space_freezes_the_particles_across_frames(program):
    first = program.key("space", " ")
    assert first["paused"]
    later = program.frames_later(20)
    assert later["frame"] >= first["frame"] + 20
    assert later["steps"] == first["steps"]
    assert later["position_sum"] == first["position_sum"]
    screen_a = program.screen()
    program.frames_later(5)
    assert np.array_equal(screen_a, program.screen())
    running = program.key("space", " ")
    assert not running["paused"]
    assert program.frames_later(5)["steps"] > running["steps"]


def test_enter_steps_exactly_once(program):
    paused = program.key("space", " ")
    stepped = program.key("Return", "\r")
    assert stepped["steps"] == paused["steps"] + 1
    assert stepped["position_sum"] != paused["position_sum"]
    assert program.frames_later(10)["steps"] == stepped["steps"]


def test_p_changes_the_image(program):
    program.key("space", " ")
    spheres = program.screen()
    report = program.key("p", "p")
    assert report["display_mode"] == "points"
    points = program.screen()
    changed = np.any(spheres != points, axis=2)
    assert changed.sum() > 500
    # points are single pixels: far fewer particle pixels than the sphere sprites
    def particle_pixels(im):
        coloured = (im[:, :, 0] != im[:, :, 1]) | (im[:, :, 1] != im[:, :, 2])
        collider = np.all(im == (255, 0, 0), axis=2)
        return (coloured & ~collider).sum()
    assert 0 < particle_pixels(points) <= 1000 < particle_pixels(spheres)
    assert program.key("p", "p")["display_mode"] == "spheres"


def test_c_colours_by_speed_with_a_legend(program):
    before_report = program.key("space", " ")
    assert before_report["color_field"] == "index"  # DEM starts with the sample's ramp
    before = program.screen()
    report = program.key("c", "c")
    assert report["color_field"] == "speed" and report["legend"][0] == "speed"
    assert report["legend"][1] < report["legend"][2]
    after = program.screen()
    legend = np.any(before[-60:-5, 5:245] != after[-60:-5, 5:245], axis=2)
    assert legend.sum() > 2000  # the legend box in the bottom-left corner
    assert program.key("c", "c")["color_field"] == "index"


def test_an_sph_scene_cycles_speed_density_pressure(xserver, tmp_path):
    running = RunningProgram(xserver, tmp_path, scene=("thesis-tank",))
    try:
        first = running.key("space", " ")
        assert first["color_field"] == "speed" and first["num_particles"] == 1000
        fields = [running.key("c", "c")["color_field"] for _ in range(3)]
        assert fields == ["density", "pressure", "speed"]
        report = running.key("c", "c")
        assert report["legend"][0] == "density" and 990 < report["legend"][1] < 1010
    finally:
        running.stop()


def test_color_option_starts_with_that_field_and_its_legend(xserver, tmp_path):
    running = RunningProgram(xserver, tmp_path, extra=("--color", "speed"))
    try:
        report = running.frames_later()
        assert report["color_field"] == "speed" and report["legend"][0] == "speed"
        assert running.key("c", "c")["color_field"] == "index"  # c goes on from there
    finally:
        running.stop()


def test_h_shows_the_sliders(program):
    program.key("space", " ")
    without = program.screen()
    report = program.key("h", "h")
    assert report["sliders_visible"]
    assert report["slider_values"] == {
        "time step": 0.5, "damping": 1.0, "gravity": 0.0003, "ball radius": 10.0,
        "collide spring": 0.5, "collide damping": 0.02, "collide shear": 0.1,
        "collide attract": 0.0}
    with_sliders = program.screen()
    panel = np.any(without[10:250, 10:210] != with_sliders[10:250, 10:210], axis=2)
    assert panel.sum() > 1000  # text and eight bars
    assert not np.any(without[300:, 400:] != with_sliders[300:, 400:])  # nothing else changed
    # arrow keys: down selects "damping", left lowers it by its step 0.001
    program.x.xdotool("key", "Down", "Left")
    report = program.wait_for(lambda r: r["slider_values"]["damping"] < 1.0, "damping lowered")
    assert report["slider_selected"] == "damping"
    assert report["slider_values"]["damping"] == pytest.approx(0.999)


def test_right_button_shows_the_menu_panel(program):
    program.key("space", " ")
    program.x.xdotool("mousemove", "--window", program.window, "100", "100")
    without = program.screen()
    program.x.xdotool("click", "3")
    report = program.wait_for(lambda r: r["menu_visible"], "the menu panel")
    program.frames_later()
    with_menu = program.screen()
    box = with_menu[105:290, 105:320]
    assert np.mean(np.all(box == (30, 30, 40), axis=2)) > 0.5  # the panel's background
    assert np.any(box != without[105:290, 105:320])
    # clicking "Toggle animation [ ]" (seventh entry) sends space: running again
    program.x.xdotool("mousemove", "--window", program.window, "150", str(100 + 6 + 6 * 18 + 9),
                      "click", "1")
    report = program.wait_for(lambda r: not r["menu_visible"], "the menu to close")
    assert not report["paused"] and report["last_key"] == " "


def test_q_quits_with_status_0(program):
    program.x.xdotool("key", "q")
    assert program.process.wait(TIMEOUT) == 0


def test_left_drag_rotates_the_view_with_the_sample_gains(program):
    program.key("space", " ")
    program.drag("1", (300, 200), (350, 220))
    report = program.wait_for(lambda r: r["camera_rotation"][1] != 0.0, "a rotation")
    report = program.frames_later(3)
    # rot.x += dy / 5, rot.y += dx / 5 (the motion may arrive in several events)
    assert report["camera_rotation"][0] == pytest.approx(20 / 5.0)
    assert report["camera_rotation"][1] == pytest.approx(50 / 5.0)


def test_resizing_keeps_projection_and_point_scale(program):
    program.x.xdotool("windowsize", "--sync", program.window, "500", "300")
    report = program.wait_for(lambda r: r["window"] == [500, 300], "the new size")
    assert report["point_scale"] == pytest.approx(300 / np.tan(np.radians(30.0)))
    program.frames_later(3)
    screen = program.x.screenshot()
    window = screen[:300, :500]
    # the cube (side 2 at distance 3) spans the same fraction of the height as before:
    # its front face (z = 1, distance 2) is 1 / tan(30 deg) / 2 of the height tall
    white_rows = np.nonzero(np.all(window == 255, axis=2).sum(axis=1) > 100)[0]
    expected_half = 300 / 2 / np.tan(np.radians(30.0)) / 2  # pixels from centre to the face edge
    assert white_rows.min() == pytest.approx(150 - expected_half, abs=2)
    assert white_rows.max() == pytest.approx(150 + expected_half, abs=2)


def test_demo_mode_after_2000_idle_frames(xserver, tmp_path):
    # a small, fast program: 2000 frames take seconds, not minutes
    running = RunningProgram(xserver, tmp_path,
                             extra=("--max-fps", "0", "-n", "64", "--size", "160x120"))
    try:
        # 2000 frames: at the 80 frames per second of a slow CPU machine's software GL, 25 s
        report = running.wait_for(lambda r: r["demo_mode"], "the demo mode", timeout=90.0)
        assert report["frame"] >= 2000
        turned = running.frames_later(10)["camera_rotation"][1]
        assert turned > 0.0  # 0.1 degree per frame about y
        running.x.xdotool("key", "v")
        assert not running.wait_for(lambda r: r["last_key"] == "v", "key v")["demo_mode"]
    finally:
        running.stop()
    assert "Entering demo mode" in running.log_path.read_text()


def test_the_other_keys_of_the_sample(program):
    start = program.key("space", " ")
    added = program.key("3", "3")  # a ball of radius 10 under the lid: particles 0.. move
    assert added["position_sum"] != start["position_sum"]
    shot = program.key("4", "4")  # a ball thrown from the eye
    assert shot["position_sum"] != added["position_sum"]
    block = program.key("1", "1")
    assert block["position_sum"] != shot["position_sum"]
    assert not program.key("r", "r")["particles_drawn"]
    assert program.key("w", "w")["wireframe"]
    program.key("d", "d")
    assert program.key("m", "m")["mode"] == "move"
    # move mode: a left drag moves the collider 0.003 per pixel in the view plane
    program.x.xdotool("mousemove", "--window", program.window, "300", "200")
    program.frames_later(2)
    program.x.xdotool("mousedown", "1")
    program.x.xdotool("mousemove", "--window", program.window, "400", "200")
    program.x.xdotool("mouseup", "1")
    moved = program.wait_for(lambda r: r["collider"][0] != start["collider"][0], "the collider")
    assert moved["collider"][0] == pytest.approx(start["collider"][0] + 100 * 0.003, abs=1e-5)
    assert moved["collider"][1:] == pytest.approx(start["collider"][1:], abs=1e-6)
    assert moved["camera_rotation"] == [0.0, 0.0, 0.0]  # the view stayed
    assert program.key("v", "v")["mode"] == "view"
    program.x.xdotool("key", "Escape")
    assert program.process.wait(TIMEOUT) == 0
    assert "maximum particles per cell = " in program.log_path.read_text()


def test_title_shows_particle_count_and_fps(program):
    program.wait_for(lambda r: r["fps"] > 0, "a first fps measurement")
    program.frames_later(2)
    title = program.x.xdotool("getwindowname", program.window).strip()
    assert re.fullmatch(r"CUDA Particles \(1000 particles\): \d+\.\d fps", title), title


def test_without_a_display_the_program_says_so_in_one_line():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run([sys.executable, "-m", "particles", "gui", "--backend", "numpy"],
                            env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "glfw could not initialise" in result.stderr


def test_middle_drag_pans_and_ctrl_drag_zooms(program):
    program.key("space", " ")
    program.drag("2", (300, 200), (350, 230))
    panned = program.wait_for(lambda r: r["camera_translation"][0] != 0.0, "a pan")
    assert panned["camera_translation"][:2] == pytest.approx([50 / 100.0, -30 / 100.0])
    program.x.xdotool("keydown", "ctrl", "mousedown", "1")
    program.x.xdotool("mousemove", "--window", program.window, "350", "250")
    program.x.xdotool("mouseup", "1", "keyup", "ctrl")
    zoomed = program.wait_for(lambda r: r["camera_translation"][2] != -3.0, "a zoom")
    # t.z += dy / 100 * 0.5 * |t.z|
    assert zoomed["camera_translation"][2] == pytest.approx(-3.0 + 20 / 100.0 * 0.5 * 3.0)
    assert zoomed["camera_rotation"] == [0.0, 0.0, 0.0]


# -- the scene behind the panels, the scene's box, the mouse: screens compared -----------
def expected_frame(scene_args, drawn, collider, size=WINDOW) -> np.ndarray:
    """The frame the program should show with its particles hidden (key r): the scene's
    box and collider drawn off screen with the camera of ``drawn`` (the report's
    camera_drawn: translation, then rotation)."""
    from particles.render.camera import Camera
    from particles.render.context import OffscreenContext
    from particles.render.looks import ViewFit
    from particles.scene import load_scene
    scene = load_scene(scene_args[0] if scene_args and not scene_args[0].startswith("-")
                       else "default")
    model = scene.create_model("numpy")
    fit = ViewFit(model)
    try:
        context = OffscreenContext(*size)
    except Exception as exc:  # noqa: BLE001 - any missing GL library: nothing to compare with
        pytest.skip(f"needs off-screen drawing to compare the window with: {exc}")
    with context:
        from particles.render.renderer import SceneRenderer
        renderer = SceneRenderer(1, 0.01, box=fit.box)
        try:
            renderer.set_window_size(*size)
            camera = Camera(drawn[:3], drawn[3:])
            radius = model.collider.radius if model.collider else 0.0
            renderer.draw(camera.modelview(), Camera.projection(*size),
                          np.asarray(collider or (0, 0, 0), np.float32), radius,
                          show_particles=False, show_collider=model.collider is not None)
            return context.read_pixels()
        finally:
            renderer.delete()


def settled(program, what: str, moved=lambda r: True) -> dict:
    """The report once the view has ``moved`` and what is drawn has caught up with it
    (the sample's inertia: 10 % of the way each frame)."""
    def caught_up(r):
        # what is left moves the frame by a tenth of a pixel at most
        gaps = np.abs(np.subtract(r["camera_translation"] + r["camera_rotation"][:2],
                                  r["camera_drawn"][:5]))
        return moved(r) and bool(np.all(gaps < (0.001, 0.001, 0.002, 0.02, 0.02)))
    program.wait_for(caught_up, what, timeout=60.0)
    return program.frames_later(3)


def assert_shows(program, report, scene=("default",)) -> np.ndarray:
    screen = program.screen()
    expected = expected_frame(scene, report["camera_drawn"], report["collider"])
    if report["color_field"] != "index":  # the legend's corner (test_c_colours_...)
        expected[-70:, :250] = screen[-70:, :250]
    difference = compare(screen, expected)
    assert difference.within_tolerance, str(difference)
    return screen


def test_mouse_rotate_pan_zoom_and_collider_drag_show_the_expected_frames(program):
    program.key("space", " ")
    program.key("r", "r")  # particles hidden: the frame is the box and the collider
    start = settled(program, "the first view")
    before = assert_shows(program, start)
    program.drag("1", (300, 200), (360, 230))  # rotate
    rotated = settled(program, "the rotation", lambda r: r["camera_rotation"][1] > 11.0)
    assert rotated["camera_rotation"][:2] == pytest.approx([30 / 5.0, 60 / 5.0])
    screen = assert_shows(program, rotated)
    assert compare(screen, before).different_fraction > 0.002  # it did move
    program.drag("2", (300, 200), (260, 240))  # pan
    panned = settled(program, "the pan", lambda r: r["camera_translation"][1] < -0.3)
    assert panned["camera_translation"][:2] == pytest.approx([-40 / 100.0, -40 / 100.0])
    screen = assert_shows(program, panned)
    program.x.xdotool("keydown", "ctrl", "mousedown", "1")  # zoom
    program.x.xdotool("mousemove", "--window", program.window, "260", "200")
    program.x.xdotool("mouseup", "1", "keyup", "ctrl")
    zoomed = settled(program, "the zoom", lambda r: r["camera_translation"][2] < -3.5)
    assert zoomed["camera_translation"][2] == pytest.approx(-3.0 - 40 / 100.0 * 0.5 * 3.0)
    screen = assert_shows(program, zoomed)
    program.key("m", "m")  # move mode: the left button drags the collider in the view plane
    program.drag("1", (300, 200), (380, 200))
    moved = program.wait_for(lambda r: r["collider"] != zoomed["collider"], "the collider")
    moved = program.frames_later(3)
    assert moved["camera_translation"] == zoomed["camera_translation"]  # the view stayed
    assert moved["camera_rotation"] == zoomed["camera_rotation"]
    shift = np.subtract(moved["collider"], zoomed["collider"])
    assert np.linalg.norm(shift) == pytest.approx(80 * 0.003, rel=1e-4)
    after = assert_shows(program, moved)
    assert compare(after, screen).different_fraction > 0.002


def test_the_slider_panel_hides_the_scene_behind_it(program):
    from particles.app import sample_sliders
    program.key("space", " ")
    program.key("h", "h")
    panel = sample_sliders(0.5)
    x, y = panel.place()
    height, width = panel.image().shape[:2]
    first = program.screen()
    program.drag("1", (400, 300), (520, 380))  # the box's lines move behind the panel
    settled(program, "the rotation", lambda r: r["camera_rotation"][1] > 23.0)
    second = program.screen()
    outside = np.any(first[300:, 360:] != second[300:, 360:], axis=2).sum()
    assert outside > 200  # the scene turned
    inside = (slice(y, y + height), slice(x, x + width))
    assert np.array_equal(first[inside], second[inside])
    difference = compare(second[inside], panel.image()[:, :, :3])
    assert difference.within_tolerance, str(difference)  # the panel's own picture


def test_the_box_drawn_is_the_sph_scenes_tank(xserver, tmp_path):
    running = RunningProgram(xserver, tmp_path, scene=("dambreak",))
    try:
        running.key("space", " ")
        report = running.key("r", "r")
        screen = assert_shows(running, report, scene=("dambreak",))
        # white lines only on the tank, none of the unit cube around it (the legend aside)
        white = np.all(screen == 255, axis=2)
        white[-70:, :250] = False
        rows, cols = np.nonzero(white)
        from particles.render.looks import ViewFit
        from particles.scene import load_scene
        box = ViewFit(load_scene("dambreak").create_model("numpy")).box
        f = 1.0 / np.tan(np.radians(30.0))
        to_col = lambda v: (f / (WINDOW[0] / WINDOW[1]) * v / 3.0 + 1) / 2 * WINDOW[0]  # noqa
        to_row = lambda v: (1 - f * v / 3.0) / 2 * WINDOW[1]  # noqa: E731
        assert rows.size > 500
        assert cols.min() >= to_col(box[0][0]) - 2 and cols.max() <= to_col(box[1][0]) + 2
        assert rows.min() >= to_row(box[1][1]) - 2 and rows.max() <= to_row(box[0][1]) + 2
    finally:
        running.stop()


def test_the_sph_panel_drives_the_running_scene(xserver, tmp_path):
    from particles.app import color_sliders, model_sliders
    from particles.models.sph import SPHSystem
    from particles.scene import load_scene
    scene = load_scene("dambreak")
    running = RunningProgram(xserver, tmp_path, scene=("dambreak",))
    try:
        running.key("space", " ")
        report = running.key("h", "h")
        values = report["slider_values"]
        names = ["CFL number", "fixed dt", "viscosity alpha", "delta-SPH", "gravity",
                 "sound-speed coef", "colour min", "colour max"]
        assert list(values) == names
        assert [values[n] for n in names[:6]] == pytest.approx([0.2, 0.0, 0.1, 0.1, 9.8,
                                                                10 * 2 ** 0.5])
        # the panel on screen is the panel's own picture (the colour sliders show the
        # automatic scale's ends)
        model = SPHSystem(scene.sph, backend="numpy")
        panel = model_sliders(model)
        panel.sliders += color_sliders(model, "speed")
        for slider in panel.sliders:
            slider.set(values[slider.name])

        def shows(panel):
            x, y = panel.place()
            image = panel.image()[:, :, :3]
            height, width = image.shape[:2]
            difference = compare(running.screen()[y:y + height, x:x + width], image)
            assert difference.within_tolerance, str(difference)
        shows(panel)
        # a click on the gravity bar (row 4) at three quarters: the paused model changes
        running.x.xdotool("mousemove", "--window", running.window, "160", str(10 + 4 * 30 + 20),
                          "click", "1")
        low, high = panel["gravity"].minimum, panel["gravity"].maximum
        gravity = low + 0.75 * (high - low)
        report = running.wait_for(lambda r: r["model_parameters"]["gravity"] != 9.8, "gravity")
        assert report["model_parameters"]["gravity"] == pytest.approx(gravity)
        assert report["slider_values"]["gravity"] == pytest.approx(gravity)
        # keys: up to "fixed dt", End: above the stable limit, clamped with a message
        running.x.xdotool("key", "Up", "Up", "Up", "End")
        report = running.wait_for(lambda r: r["slider_message"], "the message")
        limit = scene.sph.replace(gravity=gravity).stable_dt()
        assert "above the stable limit" in report["slider_message"]
        assert report["model_parameters"]["fixed dt"] == pytest.approx(limit)
        assert report["slider_values"]["fixed dt"] == pytest.approx(limit)
        report = running.frames_later(3)
        panel["gravity"].set(gravity)
        panel["fixed dt"].set(limit)
        panel.selected = 1
        panel.set_message(report["slider_message"])
        shows(panel)
        assert "stable limit" in running.log_path.read_text()
        # the colour scale: colour max lowered fixes it, and the legend follows
        running.x.xdotool("key", *["Down"] * 6, "Left")
        running.wait_for(lambda r: r["color_range"] is not None, "a fixed scale")
        report = running.frames_later(2)
        assert report["legend"][2] == pytest.approx(report["color_range"][1])
        assert report["slider_message"] == ""
        # running again: the steps take the fixed dt
        steps = running.key("space", " ")["steps"]
        assert running.frames_later(3)["steps"] > steps
    finally:
        running.stop()


def test_a_run_that_goes_wrong_pauses_with_its_reason(xserver, tmp_path):
    from particles.scene import builtin_text
    # a sound speed of 1 m/s: the column's hydrostatic densities start above 1.5 rho_0
    text = builtin_text("dambreak").replace('sound_speed = "auto"', "sound_speed = 1.0")
    path = tmp_path / "too-soft.toml"
    path.write_text(text)
    running = RunningProgram(xserver, tmp_path, scene=(str(path),))
    try:
        report = running.wait_for(lambda r: r["paused"], "the pause")
        assert "SPH run diverged at step" in report["slider_message"]
        assert report["sliders_visible"]
        steps = report["steps"]
        assert running.frames_later(5)["steps"] == steps  # the window stays, paused
        assert "diverged" in running.log_path.read_text()
    finally:
        running.stop()
