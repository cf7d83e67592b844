"""The drawing code's pieces that need no OpenGL: camera, colours, sliders, choices."""
from __future__ import annotations

import math

import numpy as np
import pytest

from particles import ParticleSystem
from particles.app import sample_sliders
from particles.render import camera
from particles.render.context import choose_offscreen_platform, select_platform
from particles.render.looks import color_ramp, get_look, particle_colors
from particles.render.overlay import MENU_ENTRIES, MenuPanel


def test_camera_moves_ten_percent_of_the_way_each_frame():
    view = camera.Camera()
    view.rotation[1] = 10.0
    view.translation[2] = -4.0
    view.follow()
    assert view.rotation_lag[1] == pytest.approx(1.0)
    assert view.translation_lag[2] == pytest.approx(-3.1)
    for _ in range(200):
        view.follow()
    assert view.rotation_lag[1] == pytest.approx(10.0, abs=1e-4)


def test_modelview_translates_then_rotates_about_x_then_y():
    view = camera.Camera(translation=(0.5, 0.0, -3.0), rotation=(0.0, 90.0, 0.0))
    # glTranslatef then glRotatef(90, y): world +x turns to eye -z, then moves by t
    p = view.modelview() @ np.array([1.0, 0.0, 0.0, 1.0], dtype=np.float32)
    assert p[:3] == pytest.approx([0.5, 0.0, -4.0], abs=1e-6)
    view = camera.Camera(rotation=(90.0, 90.0, 0.0))
    # Rx(90) Ry(90): +x -> (Ry) -z -> (Rx) +y
    p = view.modelview() @ np.array([1.0, 0.0, 0.0, 1.0], dtype=np.float32)
    assert p[:3] == pytest.approx([0.0, 1.0, -3.0], abs=1e-6)


def test_perspective_is_glu_perspective():
    m = camera.perspective(60.0, 4 / 3, 0.1, 100.0)
    f = 1 / math.tan(math.radians(30))
    assert m[0, 0] == pytest.approx(f * 3 / 4) and m[1, 1] == pytest.approx(f)
    for z in (-0.1, -100.0):  # near and far planes land on depth -1 and +1
        clip = m @ np.array([0, 0, z, 1.0])
        assert clip[2] / clip[3] == pytest.approx(-1.0 if z == -0.1 else 1.0, abs=1e-5)


def test_eye_to_world_inverts_the_modelview():
    view = camera.Camera(translation=(0.2, -0.1, -3.0), rotation=(30.0, -45.0, 0.0))
    m = view.modelview()
    world = camera.eye_to_world_point((0.0, 0.0, -2.5), m)
    eye = m @ np.append(world, 1.0)
    assert eye[:3] == pytest.approx([0.0, 0.0, -2.5], abs=1e-5)
    direction = camera.eye_to_world_vector((0.0, 0.0, -0.05), m)
    assert (m[:3, :3] @ direction) == pytest.approx([0.0, 0.0, -0.05], abs=1e-6)


def test_point_scale_is_height_over_tan_half_fov():
    assert camera.point_scale(480) == pytest.approx(480 / math.tan(math.radians(30)))


def test_colour_ramp_runs_through_the_seven_colours():
    t = np.array([0, 1, 2, 3, 4, 5], dtype=np.float32) / 6 + 1e-7
    expected = [(1, 0, 0), (1, 0.5, 0), (1, 1, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)]
    assert color_ramp(t) == pytest.approx(np.array(expected, dtype=np.float32), abs=1e-5)
    assert color_ramp(np.float32(1 / 12)) == pytest.approx([1.0, 0.25, 0.0], abs=1e-5)
    colors = particle_colors(7, get_look("sample"))
    assert colors[:, 3] == pytest.approx(1.0)
    assert colors[6, :3] == pytest.approx(color_ramp(np.float32(6 / 7)))  # last: blue-magenta


def test_thesis_look_makes_every_particle_blue():
    colors = particle_colors(100, get_look("thesis"))
    assert np.all(colors == np.array([0, 0, 1, 1], dtype=np.float32))
    assert get_look("thesis").clear_color == (1.0, 1.0, 0.8)
    with pytest.raises(ValueError, match=r"look must be one of \('sample', 'thesis'\); got 'x'"):
        get_look("x")


def test_sliders_have_the_sample_ranges_and_steps():
    panel = sample_sliders(0.5)
    table = [(s.name, s.value, s.minimum, s.maximum, s.step) for s in panel.sliders]
    assert table == [
        ("time step", 0.5, 0.0, 1.0, 0.01), ("damping", 1.0, 0.0, 1.0, 0.001),
        ("gravity", 0.0003, 0.0, 0.001, 0.0001), ("ball radius", 10, 1, 20, 1),
        ("collide spring", 0.5, 0.0, 1.0, 0.001), ("collide damping", 0.02, 0.0, 0.1, 0.001),
        ("collide shear", 0.1, 0.0, 0.1, 0.001), ("collide attract", 0.0, 0.0, 0.1, 0.001)]


def test_arrow_keys_select_and_change_sliders_within_their_range():
    panel = sample_sliders(0.5)
    panel.special("up")  # wraps to the last slider
    assert panel.sliders[panel.selected].name == "collide attract"
    panel.special("left")
    assert panel["collide attract"].value == 0.0  # clamped at the minimum
    for _ in range(4):
        panel.special("down")
    assert panel.sliders[panel.selected].name == "ball radius"
    for _ in range(15):
        panel.special("right")
    assert panel["ball radius"].value == 20  # clamped at 20, an integer
    panel.special("home")
    assert panel["ball radius"].value == 10


def test_slider_click_sets_the_value_from_the_bar():
    panel = sample_sliders(0.5)
    from particles.render.overlay import SLIDER_BAR_WIDTH, SLIDER_ORIGIN, SLIDER_ROW_HEIGHT
    x0, y0 = SLIDER_ORIGIN
    assert panel.press(x0 + SLIDER_BAR_WIDTH / 4, y0 + 2 * SLIDER_ROW_HEIGHT + 20)
    assert panel.sliders[panel.selected].name == "gravity"
    assert panel["gravity"].value == pytest.approx(0.00025)
    assert not panel.press(x0 + SLIDER_BAR_WIDTH + 50, y0 + 5)  # beside the bars


def test_menu_panel_lists_the_sample_entries_and_finds_them():
    assert [entry for entry, _ in MENU_ENTRIES] == [
        "Reset block [1]", "Reset random [2]", "Add sphere [3]", "View mode [v]",
        "Move cursor mode [m]", "Toggle point rendering [p]", "Toggle animation [ ]",
        "Step animation [ret]", "Toggle sliders [h]", "Quit (esc)"]
    menu = MenuPanel()
    menu.toggle(600, 470)  # near the corner: the panel moves in to stay on screen
    left, top = menu.place(640, 480)
    width, height = menu.size()
    assert left + width <= 640 and top + height <= 480
    assert menu.entry_at(left + 20, top + 6 + 9 * 18 + 5, 640, 480) == "\x1b"
    assert menu.entry_at(left - 5, top + 20, 640, 480) is None


def test_offscreen_platform_choice(monkeypatch):
    monkeypatch.setenv("PARTICLES_GL", "osmesa")
    assert choose_offscreen_platform() == "osmesa"
    assert choose_offscreen_platform("egl") == "egl"
    monkeypatch.setenv("PARTICLES_GL", "vulkan")
    with pytest.raises(ValueError, match=r"PARTICLES_GL must be one of \('auto', 'osmesa', "
                                         r"'egl'\); got 'vulkan'"):
        choose_offscreen_platform()


def test_a_second_platform_in_one_process_is_refused():
    select_platform(choose_offscreen_platform())  # as the render tests do (a no-op after them)
    import OpenGL.GL  # noqa: F401  (binds this process to that platform)

    from particles.render.context import active_platform
    bound = active_platform()
    other = "glx" if bound != "glx" else "osmesa"
    with pytest.raises(RuntimeError, match=f"already bound to the '{bound}' platform"):
        select_platform(other)


def test_bind_position_buffer_without_copy_adopts_the_buffer_as_it_is():
    system = ParticleSystem(8, 4, backend="numpy")
    system.reset("grid")
    start = system.get_array("position")
    shared = np.zeros((8, 4), dtype=np.float32)
    system.bind_position_buffer(shared)
    assert np.array_equal(shared, start)  # positions moved in
    again = shared.copy()  # "the same storage at a new address"
    again[0, 0] = 0.5
    system.bind_position_buffer(again, copy=False)
    assert system.get_array("position")[0, 0] == 0.5
    system.update(0.5)
    assert system.position_buffer is again
    with pytest.raises(ValueError, match=r"float32 of shape \(8, 4\)"):
        system.bind_position_buffer(np.zeros((8, 3), dtype=np.float32))


class _PretendCudaSystem(ParticleSystem):
    backend_name = "cuda"  # a NumPy system that PositionLink takes for a GPU one


class _FakeMappedBuffer:
    """Stands in for CudaGLBuffer: 'maps' to host arrays, at a new address on the third map."""

    def __init__(self, gl_buffer, shape, dtype):
        self.storage = np.zeros(shape, dtype)
        self.views = [self.storage, self.storage, self.storage.view()]
        self.maps = self.unmaps = self.closed = 0
        FAKES.append(self)

    def map(self):
        self.maps += 1
        return self.views[min(self.maps, 3) - 1]

    def unmap(self):
        self.unmaps += 1

    def close(self):
        self.closed += 1


FAKES: list = []


def test_position_link_steps_inside_the_mapped_buffer(monkeypatch):
    from particles.render import interop
    monkeypatch.setattr(interop, "gl_is_nvidia", lambda: True)
    monkeypatch.setattr(interop, "CudaGLBuffer", _FakeMappedBuffer)
    system = _PretendCudaSystem(64, 8, backend="numpy")
    system.reset("grid")
    start = system.get_array("position")

    class NoUploads:  # interop must never copy positions to the renderer
        position_vbo = 7

        def upload_positions(self, positions):
            raise AssertionError("interop uploaded positions")

    link = interop.PositionLink(system, NoUploads(), "auto")
    assert link.mode == "interop"
    buffer = FAKES[-1]
    with link.simulation():
        assert system.position_buffer is buffer.storage
        assert np.array_equal(buffer.storage, start)  # the first map moves the positions in
        system.update(0.5)
    assert (buffer.maps, buffer.unmaps) == (1, 1)
    stepped = buffer.storage.copy()
    assert not np.array_equal(stepped, start)
    with link.simulation():  # same address: nothing rebinds or copies
        assert system.position_buffer is buffer.storage
    with pytest.raises(KeyError):
        with link.simulation():  # a new address: adopted as it is; unmapped even on errors
            assert system.position_buffer is buffer.views[2]
            assert np.array_equal(system.get_array("position"), stepped)
            raise KeyError("boom")
    assert (buffer.maps, buffer.unmaps) == (3, 3)
    link.close()
    assert buffer.closed == 1


def test_position_link_refuses_interop_on_numpy():
    from particles.render import interop
    system = ParticleSystem(8, 4, backend="numpy")
    with pytest.raises(RuntimeError, match="interop 'on' is not possible here: the backend is "
                                           "numpy"):
        interop.PositionLink(system, None, "on")
    with pytest.raises(ValueError, match=r"interop must be one of \('auto', 'on', 'off'\)"):
        interop.PositionLink(system, None, "yes")


def test_field_colours_run_from_blue_to_red_and_ranges_are_never_empty():
    from particles.render.looks import field_colors, scale_colors, value_range
    np.testing.assert_allclose(scale_colors([0.0])[0], (0, 0, 1))
    np.testing.assert_allclose(scale_colors([1.0])[0], (1, 0, 0))
    colors = field_colors(np.array([1.0, 2.0, np.nan]), 1.0, 2.0)
    assert colors.shape == (3, 4) and colors.dtype == np.float32 and (colors[:, 3] == 1).all()
    lo, hi = value_range(np.full(5, 1000.0))
    assert lo < 1000.0 < hi
    assert value_range(np.array([np.nan])) == (0.0, 1.0)


def test_an_sph_scene_gets_its_own_panel_in_its_units():
    from particles.app import color_sliders, model_sliders
    from particles.scene import load_scene
    model = load_scene("dambreak").create_model("numpy")
    panel = model_sliders(model)
    texts = [s.text() for s in panel.sliders]
    assert texts == ["CFL number: 0.2", "fixed dt: 0 s", "viscosity alpha: 0.1",
                     "delta-SPH: 0.1", "gravity: 9.8 m/s^2", "sound-speed coef: 14.14"]
    assert panel["gravity"].value == 9.8  # not clamped to the DEM slider's 0.001
    low, high = color_sliders(model, "density")
    assert (low.name, high.name, low.unit) == ("colour min", "colour max", "kg/m^3")
    assert low.minimum < 1000.0 < low.maximum
    assert color_sliders(ParticleSystem(8, 4, backend="numpy"), "speed") == []  # DEM: none
    assert [s.text() for s in sample_sliders(0.5).sliders][:3] == [
        "time step: 0.5000", "damping: 1.0000", "gravity: 0.0003"]  # the sample's %.4f


def test_the_slider_panel_is_an_opaque_box_with_its_message_under_the_rows():
    from particles.render.overlay import (
        PANEL_BACKGROUND,
        PANEL_PADDING,
        SLIDER_ORIGIN,
        SLIDER_ROW_HEIGHT,
    )
    panel = sample_sliders(0.5)
    image = panel.image()
    assert (image[:, :, 3] == 255).all()  # nothing of the scene shows through
    assert tuple(image[1, -2]) == PANEL_BACKGROUND
    assert panel.place() == (SLIDER_ORIGIN[0] - PANEL_PADDING, SLIDER_ORIGIN[1] - PANEL_PADDING)
    height = image.shape[0]
    version = panel.version
    panel.set_message("fixed dt 0.01 s is above the stable limit 0.001 s: clamped to 0.001 s "
                      "and this sentence is long enough to wrap")
    assert panel.version == version + 1 and len(panel.message_lines()) >= 2
    taller = panel.image()
    assert taller.shape[0] > height
    rows = taller[2 * PANEL_PADDING + 8 * SLIDER_ROW_HEIGHT - PANEL_PADDING:]
    assert np.any(np.all(rows[:, :, :3] == (255, 160, 60), axis=2))  # the message's colour


def test_the_box_drawn_is_the_scenes_domain_or_tank():
    from particles.render.looks import ViewFit
    from particles.render.renderer import wire_box_lines, wire_cube_lines
    from particles.scene import load_scene
    dem = ViewFit(load_scene("default").create_model("numpy"))
    assert dem.box == ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))  # the sample's cube
    np.testing.assert_array_equal(wire_box_lines(*dem.box), wire_cube_lines(2.0))
    model = load_scene("dambreak").create_model("numpy")
    lo, hi = model.box()
    np.testing.assert_allclose(lo, 0.0)
    np.testing.assert_allclose(hi, (0.584, 0.365, 0.0), atol=1e-9)  # the tank's inside
    walls = model.positions()[model.particles.ptype == 1, :3]
    inside = np.all((walls[:, :2] > lo[:2]) & (walls[:, :2] < hi[:2]), axis=1)
    assert not inside.any()  # every wall particle lies outside the box
    view = ViewFit(model).box
    assert max(abs(c) for corner in view for c in corner) < 1.0  # inside the view
    slab = load_scene("dambreak-slab").create_model("numpy")
    assert slab.box()[1][2] == pytest.approx(slab.scene.period_z)
