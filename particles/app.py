"""The desktop program (``particles gui``), mirroring the sample's particles.cpp.

Keys: space pause; Enter one step; Esc or q quit; v view mode; m move-collider
mode; p points/spheres; c colour by index/speed (SPH: speed, density,
pressure) with a colour legend; d largest cell; u dump particles; r draw particles
on/off; 1 reset block; 2 reset random; 3 add sphere; 4 shoot sphere;
w wireframe collider; h sliders (arrow keys: up/down select, left/right
change; the model's settings: the sample's for DEM, the time step, viscosity,
delta-SPH, gravity and sound speed for SPH, and an SPH scene's colour range,
auto until moved). Mouse in view mode: left rotates, middle (or shift) pans,
left+middle (or ctrl) zooms; in move mode the left button moves the collider
in the view plane and the middle button along the view axis. The right button
shows the menu panel. After 2000 frames without input the demo mode turns the
view and drops spheres. A run that goes wrong (an SPH state out of range)
pauses, its reason under the sliders, instead of closing the window.

Each frame: events, demo, ``update(timestep)`` unless paused, all inside the
position buffer's mapping (interop) or followed by an upload (copy); then the
frame is drawn, as the sample's display().
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import rng
from .models.base import ModelDivergence
from .render.camera import Camera, eye_to_world_point, eye_to_world_vector
from .render.context import WindowContext
from .render.looks import (
    DISPLAY_MODES,
    ViewFit,
    check_color_field,
    check_mode,
    check_model_color,
    color_fields,
    field_colors,
    field_unit,
    field_values,
    get_look,
    value_range,
)
from .render.overlay import MENU_ENTRIES, ColorLegend, MenuPanel, Slider, SliderPanel

IDLE_DELAY = 2000          # frames without input before the demo mode
DEMO_SPHERE_EVERY = 1000   # demo frames between spheres
DEMO_TURN_DEGREES = 0.1    # per demo frame, about y
MOVE_SPEED = 0.003         # collider motion per pixel in move mode
SHOOT_SPEED = 0.05         # key 4: eye-space velocity (0, 0, -0.05)
SHOOT_DISTANCE = 2.5       # key 4: eye-space start (0, 0, -2.5)
WINDOW_TITLE = "CUDA Particles"

# GLUT's button numbers, which the sample's buttonState bits use
GLUT_LEFT, GLUT_MIDDLE, GLUT_RIGHT = 0, 1, 2
VIEW, MOVE = "view", "move"


BALL_RADIUS = "ball radius"  # keys 3 and 4: the sample's ball radius slider, in diameters
COLOR_MIN, COLOR_MAX = "colour min", "colour max"  # a fixed colour scale (auto until moved)


def sample_sliders(timestep: float, params=None) -> SliderPanel:
    """The sample's initParams(): eight sliders with their ranges and steps, at the
    sample's values (``params``: a DEM model's, whose values they start at instead)."""
    if params is None:
        from .models.dem import ParticleSystem
        params = ParticleSystem(1, 1, backend="numpy")
    return model_sliders(params, timestep)


def model_sliders(model, timestep: float | None = None) -> SliderPanel:
    """The model's settings (``model.parameters()``) as sliders, each clamped to its
    range; a model that takes balls gets the sample's ball radius after the gravity."""
    sliders = []
    for name, (value, low, high, step, _setter) in model.parameters().items():
        if name == "time step" and timestep is not None:
            value = timestep
        sliders.append(Slider(name, value, low, high, step, fmt=model.parameter_format,
                              unit=model.parameter_units.get(name, "")))
        if name == "gravity" and model.takes_spheres:
            sliders.append(Slider(BALL_RADIUS, 10, 1, 20, 1, integer=True))
    return SliderPanel(sliders)


def color_sliders(model, field: str) -> list[Slider]:
    """The colour range sliders of ``field`` in its unit, over the model's span for it
    (none where the model offers none: DEM)."""
    span = model.field_range(field) if field != "index" else None
    if span is None:
        return []
    low, high = span
    unit = model.field_units.get(field, "")
    return [Slider(name, value, low, high, (high - low) / 100, fmt=".4g", unit=unit)
            for name, value in ((COLOR_MIN, low), (COLOR_MAX, high))]


class ParticlesApp:
    """The sample's program state and callbacks around one ParticleSystem and a glfw window."""

    def __init__(self, scene, backend: str = "auto", size: tuple[int, int] = (640, 480),
                 look: str = "sample", interop: str = "auto", report_file=None,
                 max_frames: int | None = None, max_fps: float = 0.0, out=sys.stdout):
        get_look(look)
        if max_frames is not None and (isinstance(max_frames, bool) or max_frames < 1):
            raise ValueError(f"max_frames must be an integer >= 1, got {max_frames!r}")
        if max_fps < 0:
            raise ValueError(f"max_fps must be >= 0 (0: unlimited), got {max_fps!r}")
        self.scene = scene
        self.out = out
        self.report_path = Path(report_file) if report_file else None
        self.max_frames = max_frames
        self.min_frame_seconds = 1.0 / max_fps if max_fps else 0.0

        # the sample's globals
        self.camera = Camera()
        self.modelview = self.camera.modelview()
        self.display_mode = "spheres"
        self.color_field = "index"   # key c cycles through color_fields(system)
        self.legend = ColorLegend()
        self.color_range = None  # (low, high) once a colour slider moved; None: each frame's
        self.mode = VIEW
        self.display_enabled = True
        self.paused = False
        self.display_sliders = False
        self.wireframe = False
        self.demo_mode = False
        self.idle_counter = 0
        self.demo_counter = 0
        self.button_state = 0
        self.ox = self.oy = 0.0
        self.sliders = SliderPanel([])  # the model's settings once it exists
        self._applied: dict[str, float] = {}
        self.menu = MenuPanel()
        self.frame = 0
        self.steps = 0
        self.last_key = None
        self.quit_requested = False

        self.window = WindowContext(*size, title=WINDOW_TITLE)
        try:
            self.system = scene.create_model(backend)
            self.fit = ViewFit(self.system)
            print(self.system.backend_note, file=self.out)
            self.sliders = model_sliders(self.system)
            self.color_field = color_fields(self.system)[0]
            self.sliders.sliders += color_sliders(self.system, self.color_field)
            self._applied = {sl.name: sl.value for sl in self.sliders.sliders}
            # these import OpenGL.GL: only after the window has chosen the platform
            from .render.interop import PositionLink
            from .render.overlay import OverlayRenderer
            from .render.renderer import SceneRenderer
            self.renderer = SceneRenderer(self.system.num_particles,
                                          self.fit.length(self.system.particle_radius), look,
                                          box=self.fit.box)
            self.overlay = OverlayRenderer()
            self.link = PositionLink(self.system, self.renderer.particles, interop, self.fit)
            print(f"positions: {self.link.mode}", file=self.out)
        except BaseException:
            self.window.close()
            raise
        self.width, self.height = self.window.framebuffer_size()
        self.reshape(self.width, self.height)
        import glfw
        self.cursor = self._to_pixels(*glfw.get_cursor_pos(self.window.window))
        self._install_callbacks()
        self._fps_frames, self._fps_start = 0, time.perf_counter()
        self.fps = 0.0

    # -- glfw plumbing ---------------------------------------------------------
    def _install_callbacks(self) -> None:
        import glfw
        window = self.window.window
        glfw.set_char_callback(window, lambda _w, codepoint: self.key(chr(codepoint)))
        glfw.set_key_callback(window, self._on_key)
        glfw.set_mouse_button_callback(window, self._on_mouse_button)
        glfw.set_cursor_pos_callback(window, self._on_cursor)
        glfw.set_framebuffer_size_callback(window, lambda _w, w, h: self.reshape(w, h))
        glfw.set_window_close_callback(window, lambda _w: self.request_quit())

    def _to_pixels(self, x: float, y: float) -> tuple[float, float]:
        """Cursor (window coordinates) to framebuffer pixels, which differ on HiDPI screens."""
        import glfw
        win_w, win_h = glfw.get_window_size(self.window.window)
        return x * self.width / max(win_w, 1), y * self.height / max(win_h, 1)

    def _on_key(self, _window, key, _scancode, action, _mods) -> None:
        import glfw
        if action not in (glfw.PRESS, glfw.REPEAT):
            return
        if key in (glfw.KEY_ENTER, glfw.KEY_KP_ENTER):
            self.key("\r")
        elif key == glfw.KEY_ESCAPE:
            self.key("\x1b")
        else:
            special = {glfw.KEY_UP: "up", glfw.KEY_DOWN: "down", glfw.KEY_LEFT: "left",
                       glfw.KEY_RIGHT: "right", glfw.KEY_HOME: "home", glfw.KEY_END: "end"}
            if key in special:
                self.special(special[key])

    def _on_cursor(self, _window, x: float, y: float) -> None:
        self.cursor = self._to_pixels(x, y)
        self.motion(*self.cursor)

    def _on_mouse_button(self, _window, button, action, mods) -> None:
        import glfw
        glut_button = {glfw.MOUSE_BUTTON_LEFT: GLUT_LEFT, glfw.MOUSE_BUTTON_MIDDLE: GLUT_MIDDLE,
                       glfw.MOUSE_BUTTON_RIGHT: GLUT_RIGHT}.get(button)
        if glut_button is None:
            return
        # the position of the last motion event, not glfw.get_cursor_pos(): that asks the
        # X server for the pointer now, which may be past events still in the queue
        x, y = self.cursor
        self.mouse(glut_button, action == glfw.PRESS, x, y,
                   shift=bool(mods & glfw.MOD_SHIFT), ctrl=bool(mods & glfw.MOD_CONTROL))

    def request_quit(self) -> None:
        self.quit_requested = True

    # -- the sample's callbacks ----------------------------------------------------
    def reshape(self, width: int, height: int) -> None:
        self.width, self.height = max(int(width), 1), max(int(height), 1)
        self.renderer.set_window_size(self.width, self.height)

    def _user_input(self) -> None:
        self.demo_mode = False
        self.idle_counter = 0

    def key(self, key: str) -> None:
        """One key as the sample's key(): see the module docstring."""
        self.last_key = key
        s = self.system
        if key == " ":
            self.paused = not self.paused
        elif key == "\r":
            self.apply_parameters()
            self.step_model()
        elif key in ("\x1b", "q"):
            self.request_quit()
        elif key == "v":
            self.mode = VIEW
        elif key == "m":
            self.mode = MOVE
        elif key == "p":
            self.display_mode = DISPLAY_MODES[(DISPLAY_MODES.index(self.display_mode) + 1)
                                              % len(DISPLAY_MODES)]
        elif key == "d":
            print(f"maximum particles per cell = {s.dump_grid()}", file=self.out)
        elif key == "u":
            s.dump_particles(0, s.num_particles - 1, file=self.out)  # the sample's count
        elif key == "r":
            self.display_enabled = not self.display_enabled
        elif key == "1":
            s.reset("grid")
        elif key == "2":
            s.reset("random")
        elif key == "3":
            self.add_sphere()
        elif key == "4":
            self.shoot_sphere()
        elif key == "w":
            self.wireframe = not self.wireframe
        elif key == "h":
            self.display_sliders = not self.display_sliders
        elif key == "c":
            fields = color_fields(s)
            at = fields.index(self.color_field) if self.color_field in fields else -1
            self.set_color_field(fields[(at + 1) % len(fields)])
        self._user_input()

    def set_color_field(self, name: str) -> None:
        """Colour the particles by ``name`` ("index": the sample's ramp) and show its legend."""
        self.color_field = check_model_color(self.system, name)
        self.color_range = None  # a new field's scale starts automatic
        for slider in color_sliders(self.system, name):
            self.sliders.replace(slider)
            self._applied[slider.name] = slider.value
        if name == "index":
            self.renderer.set_look(self.renderer.look.name)
        else:
            self.update_colors()

    def update_colors(self) -> None:
        if self.color_field == "index":
            return
        values = field_values(self.system, self.color_field)
        if self.color_range is None:
            low, high = value_range(values)
            self._follow_color_sliders(low, high)
        else:
            low, high = self.color_range
        self.renderer.particles.set_colors(field_colors(values, low, high))
        self.legend.set(self.color_field, field_unit(self.system, self.color_field), low, high)

    def _follow_color_sliders(self, low: float, high: float) -> None:
        """An automatic scale shows its ends on the colour sliders (redrawn only when their
        text changes)."""
        names = [sl.name for sl in self.sliders.sliders]
        for name, value in ((COLOR_MIN, low), (COLOR_MAX, high)):
            if name in names:
                slider = self.sliders[name]
                text = slider.text()
                slider.set(value)
                self._applied[name] = slider.value
                if slider.text() != text:
                    self.sliders.version += 1

    def special(self, key: str) -> None:
        """Arrow, Home and End keys: the sliders, when they are shown."""
        if self.display_sliders:
            self.sliders.special(key)
        self._user_input()

    def mouse(self, button: int, pressed: bool, x: float, y: float,
              shift: bool = False, ctrl: bool = False) -> None:
        if button == GLUT_RIGHT:  # GLUT's menu button: here the menu panel
            if pressed:
                self.menu.toggle(x, y)
            self._user_input()
            return
        if pressed and self.menu.visible:
            entry_key = self.menu.entry_at(x, y, self.width, self.height) \
                if button == GLUT_LEFT else None
            self.menu.hide()
            if entry_key is not None:
                self.key(entry_key)
            return
        if not pressed:
            self.button_state = 0  # (GLUT has no motion without a button; our cursor has)
        elif shift:
            self.button_state = 2  # shift + button pans, as the middle button
        elif ctrl:
            self.button_state = 3  # ctrl + button zooms, as left + middle
        else:
            self.button_state |= 1 << button
        self.ox, self.oy = x, y
        self._user_input()
        if self.display_sliders and button == GLUT_LEFT:
            if pressed and self.sliders.press(x, y):
                return
            if not pressed:
                self.sliders.release()

    def motion(self, x: float, y: float) -> None:
        """Cursor motion; as GLUT's motion callback it acts only while a button is held."""
        if self.button_state == 0 and self.sliders.dragging is None:
            return
        dx, dy = x - self.ox, y - self.oy
        if self.display_sliders and self.sliders.drag(x):
            self.ox, self.oy = x, y
            return
        if self.mode == VIEW:
            if self.button_state == 3:  # left + middle: zoom
                self.camera.translation[2] += (dy / 100.0) * 0.5 * abs(self.camera.translation[2])
            elif self.button_state & 2:  # middle: pan
                self.camera.translation[0] += dx / 100.0
                self.camera.translation[1] -= dy / 100.0
            elif self.button_state & 1:  # left: rotate
                self.camera.rotation[0] += dy / 5.0
                self.camera.rotation[1] += dx / 5.0
        else:
            if self.button_state == 1:
                move = (dx * MOVE_SPEED, -dy * MOVE_SPEED, 0.0)
            elif self.button_state == 2:
                move = (0.0, 0.0, dy * MOVE_SPEED)
            else:
                move = None
            collider = self.system.collider
            if move is not None and collider is not None:
                collider.position = collider.position + eye_to_world_vector(move, self.modelview)
        self.ox, self.oy = x, y
        self._user_input()

    def add_sphere(self) -> None:
        """Key 3: a ball of radius ``ball radius`` at a random place under the lid."""
        f = np.float32
        pr = f(self.system.particle_radius)
        ballr = int(self._ball_radius())
        tr = pr + (pr * f(2.0)) * f(ballr)
        x = f(-1.0) + tr + rng.frand() * (f(2.0) - tr * f(2.0))
        z = f(-1.0) + tr + rng.frand() * (f(2.0) - tr * f(2.0))
        self.system.add_sphere(0, (x, f(1.0) - tr, z, 0.0), (0.0, 0.0, 0.0, 0.0), ballr,
                               float(pr * f(2.0)))

    def shoot_sphere(self) -> None:
        """Key 4: a ball thrown from the eye into the view."""
        pr = self.system.particle_radius
        velocity = eye_to_world_vector((0.0, 0.0, -SHOOT_SPEED), self.modelview)
        position = eye_to_world_point((0.0, 0.0, -SHOOT_DISTANCE), self.modelview)
        self.system.add_sphere(0, (*position, 0.0), (*velocity, 0.0),
                               int(self._ball_radius()), pr * 2.0)

    def _ball_radius(self) -> int:
        names = [sl.name for sl in self.sliders.sliders]
        return int(self.sliders[BALL_RADIUS].value) if BALL_RADIUS in names else 10

    def idle(self) -> None:
        """The sample's idle(): the demo mode after IDLE_DELAY frames without input."""
        self.idle_counter += 1
        if self.idle_counter > IDLE_DELAY and not self.demo_mode:
            self.demo_mode = True
            print("Entering demo mode", file=self.out)
        if self.demo_mode:
            self.camera.rotation[1] += DEMO_TURN_DEGREES
            self.demo_counter += 1
            if self.demo_counter > DEMO_SPHERE_EVERY:
                if BALL_RADIUS in [sl.name for sl in self.sliders.sliders]:
                    self.sliders.set_value(BALL_RADIUS, 10 + rng.rand() % 10)
                self.add_sphere()
                self.demo_counter = 0

    # -- parameters ------------------------------------------------------------
    def apply_parameters(self) -> None:
        """The sliders into the model, as the sample's display() before each update.

        Only a slider that moved is applied, so a scene's own values (a gravity
        with x or z parts, a damping outside a slider's range) stay until the
        user changes them. A value the model refused or changed (a fixed step
        clamped to its stable limit) puts the model's values back on the sliders
        and its reason under them; the colour sliders fix the colour scale.
        """
        notes, applied = [], False
        for name, (_value, _low, _high, _step, setter) in self.system.parameters().items():
            value = self.sliders[name].value
            if self._applied.get(name) != value:
                try:
                    note = setter(value)
                except ValueError as exc:
                    note = str(exc)
                self._applied[name] = value
                applied = True
                if note:
                    notes.append(note)
        if notes:
            for name, (value, *_rest) in self.system.parameters().items():
                if value != self.sliders[name].value:
                    self.sliders.set_value(name, value)
                    self._applied[name] = self.sliders[name].value
        applied |= self._apply_color_range(notes)
        if notes:
            for note in notes:
                print(note, file=self.out)
            self.sliders.set_message("; ".join(notes))
        elif applied:
            self.sliders.set_message("")

    def _apply_color_range(self, notes: list[str]) -> bool:
        """A moved colour slider fixes the scale at the two sliders' values; True if one
        moved."""
        names = [sl.name for sl in self.sliders.sliders]
        if COLOR_MIN not in names or all(
                self._applied.get(n) == self.sliders[n].value for n in (COLOR_MIN, COLOR_MAX)):
            return False
        low, high = self.sliders[COLOR_MIN], self.sliders[COLOR_MAX]
        if low.value >= high.value:
            moved = low if self._applied.get(COLOR_MIN) != low.value else high
            other = high if moved is low else low
            notes.append(f"{moved.name} must stay {'below' if moved is low else 'above'} "
                         f"{other.name} {other.value:.4g}")
            moved.set(other.value - low.step if moved is low else other.value + low.step)
            self.sliders.version += 1
        if low.value < high.value:
            self.color_range = (low.value, high.value)
        for slider in (low, high):
            self._applied[slider.name] = slider.value
        return True

    def step_model(self) -> None:
        """One step; a run that went wrong (settings pushed too far) pauses with the reason
        under the sliders rather than closing the window."""
        try:
            self.system.step()
        except ModelDivergence as exc:
            self.paused = self.display_sliders = True
            message = f"{exc}: paused (change the settings, 1 resets the scene)"
            print(message, file=self.out)
            self.sliders.set_message(message)
        self.steps += 1

    # -- one frame ---------------------------------------------------------------
    def step_frame(self) -> None:
        import glfw
        with self.link.simulation():  # positions belong to the system in here
            glfw.poll_events()
            self.idle()
            self.apply_parameters()  # every frame, as the sample's display(): paused too
            if not self.paused:
                self.step_model()
            if self.report_path is not None:
                self.write_report()
        self.update_colors()
        self.display()
        glfw.swap_buffers(self.window.window)
        self.frame += 1
        self._count_fps()

    def display(self) -> None:
        self.camera.follow()
        self.modelview = self.camera.modelview()
        projection = Camera.projection(self.width, self.height)
        self.renderer.draw_with(self.modelview, projection, self.system.collider,
                                self.display_mode, show_particles=self.display_enabled,
                                wireframe=self.wireframe)
        viewport = (self.width, self.height)
        if self.display_sliders:
            self.overlay.draw("sliders", self.sliders.version, self.sliders.image,
                              *self.sliders.place(), viewport)
        if self.color_field != "index":
            self.overlay.draw("legend", self.legend.version, self.legend.image,
                              10, self.height - self.legend.HEIGHT - 10, viewport)
        if self.menu.visible:
            self.overlay.draw("menu", 0, self.menu.image,
                              *self.menu.place(self.width, self.height), viewport)

    def _count_fps(self) -> None:
        import glfw
        self._fps_frames += 1
        elapsed = time.perf_counter() - self._fps_start
        if elapsed >= 1.0:
            self.fps = self._fps_frames / elapsed
            glfw.set_window_title(self.window.window, f"{WINDOW_TITLE} "
                                  f"({self.system.num_particles} particles): {self.fps:3.1f} fps")
            self._fps_frames, self._fps_start = 0, time.perf_counter()

    def state(self) -> dict:
        """What the program shows, for --report-file (reads the positions: call while mapped)."""
        positions = self.system.positions()
        collider = self.system.collider
        return {
            "frame": self.frame, "steps": self.steps, "paused": self.paused,
            "display_mode": self.display_mode, "mode": self.mode,
            "color_field": self.color_field,
            "legend": [self.legend.field, self.legend.low, self.legend.high],
            "particles_drawn": self.display_enabled, "wireframe": self.wireframe,
            "sliders_visible": self.display_sliders, "menu_visible": self.menu.visible,
            "demo_mode": self.demo_mode, "last_key": self.last_key,
            "slider_selected": (self.sliders.sliders[self.sliders.selected].name
                                if self.sliders.sliders else None),
            "slider_values": {sl.name: sl.value for sl in self.sliders.sliders},
            "model_parameters": {name: entry[0]
                                 for name, entry in self.system.parameters().items()},
            "slider_message": self.sliders.message,
            "color_range": list(self.color_range) if self.color_range else None,
            "num_particles": self.system.num_particles,
            "position_sum": float(positions[:, :3].astype(np.float64).sum()),
            "collider": [float(c) for c in collider.position] if collider else [],
            "camera_translation": [float(c) for c in self.camera.translation],
            "camera_rotation": [float(c) for c in self.camera.rotation],
            # what the last frame drew (the view follows its target with inertia)
            "camera_drawn": [float(c) for c in (*self.camera.translation_lag,
                                                 *self.camera.rotation_lag)],
            "window": [self.width, self.height],
            "point_scale": self.renderer.particles.point_scale,
            "positions": self.link.mode, "fps": self.fps,
        }

    def write_report(self) -> None:
        """Replace the report file atomically, so a reader never sees half of it."""
        temporary = self.report_path.with_name(self.report_path.name + ".tmp")
        temporary.write_text(json.dumps(self.state()))
        os.replace(temporary, self.report_path)

    def run(self) -> int:
        """The main loop; returns the exit status (0 when quit by key, menu or window)."""
        import glfw
        try:
            while not self.quit_requested and not glfw.window_should_close(self.window.window):
                started = time.perf_counter()
                self.step_frame()
                if self.max_frames is not None and self.frame >= self.max_frames:
                    break
                spare = self.min_frame_seconds - (time.perf_counter() - started)
                if spare > 0:
                    time.sleep(spare)
        finally:
            self.close()
        return 0

    def close(self) -> None:
        if self.window.window is None:
            return
        self.link.close()
        self.renderer.delete()
        self.window.close()


def run_gui(scene, backend: str = "auto", size=(640, 480), look: str = "sample",
            interop: str = "auto", mode: str = "spheres", report_file=None,
            max_frames: int | None = None, max_fps: float = 0.0, color: str = "auto") -> int:
    check_mode(mode)
    if color != "auto":
        check_color_field(color)
    app = ParticlesApp(scene, backend=backend, size=size, look=look, interop=interop,
                       report_file=report_file, max_frames=max_frames, max_fps=max_fps)
    app.display_mode = mode
    if color != "auto":
        try:
            app.set_color_field(color)
        except ValueError:
            app.close()
            raise
    return app.run()


__all__ = ["ParticlesApp", "run_gui", "sample_sliders", "MENU_ENTRIES"]
