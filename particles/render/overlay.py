"""The slider panel (the sample's ParamListGL, key h) and the menu panel (right button).

The panels are small models (which slider is selected, what a click hits)
drawn into RGBA images with Pillow and shown as textured quads in window
pixels, each on an opaque box so that nothing of the scene (the wire box,
particles) shows through the text: the sample drew its sliders with an
inverting blend straight over the scene, where lines crossing them cut the
letters. The menu panel stands in for GLUT's pop-up menu, which glfw lacks.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

FONT_SIZE = 13
SLIDER_ORIGIN = (10, 10)        # top-left corner of the panel, window pixels
SLIDER_ROW_HEIGHT = 30
SLIDER_BAR_WIDTH = 200
SLIDER_BAR_HEIGHT = 8
SLIDER_BAR_OFFSET = 16          # from the top of a row to the top of its bar
SLIDER_TEXT_WIDTH = 140         # beyond the bar: the longest value text
PANEL_PADDING = 5               # the panel's box around its rows
PANEL_BACKGROUND = (30, 30, 40, 255)
MESSAGE_COLOR = (255, 160, 60, 255)
MESSAGE_ROW_HEIGHT = 16
MESSAGE_WIDTH = SLIDER_BAR_WIDTH + SLIDER_TEXT_WIDTH  # pixels: the message wrapped to it
MENU_ROW_HEIGHT = 18
MENU_PADDING = 6

# The sample's right-button menu: (entry, key that it sends).
MENU_ENTRIES = (
    ("Reset block [1]", "1"),
    ("Reset random [2]", "2"),
    ("Add sphere [3]", "3"),
    ("View mode [v]", "v"),
    ("Move cursor mode [m]", "m"),
    ("Toggle point rendering [p]", "p"),
    ("Toggle animation [ ]", " "),
    ("Step animation [ret]", "\r"),
    ("Toggle sliders [h]", "h"),
    ("Quit (esc)", "\x1b"),
)


@dataclass
class Slider:
    """The sample's Param<T>: a named value in [minimum, maximum] moved by ``step``."""
    name: str
    value: float
    minimum: float
    maximum: float
    step: float
    integer: bool = False
    fmt: str = ".4f"   # the value as text (the sample's %.4f; SPH's small steps need .4g)
    unit: str = ""
    default: float = field(init=False)

    def __post_init__(self):
        self.value = self._clamp(self.value)
        self.default = self.value

    def _clamp(self, value: float) -> float:
        value = min(max(value, self.minimum), self.maximum)
        return float(int(round(value))) if self.integer else float(value)

    def set(self, value: float) -> None:
        self.value = self._clamp(value)

    def increment(self) -> None:
        self.set(self.value + self.step)

    def decrement(self) -> None:
        self.set(self.value - self.step)

    @property
    def fraction(self) -> float:
        span = self.maximum - self.minimum
        return (self.value - self.minimum) / span if span > 0 else 0.0

    def set_fraction(self, fraction: float) -> None:
        self.set(self.minimum + min(max(fraction, 0.0), 1.0) * (self.maximum - self.minimum))

    def text(self) -> str:
        if self.integer:
            return f"{self.name}: {int(self.value)}"
        return f"{self.name}: {self.value:{self.fmt}}" + (f" {self.unit}" if self.unit else "")


class SliderPanel:
    """The list of sliders: arrow keys select (up/down) and change (left/right) them."""

    def __init__(self, sliders: list[Slider]):
        self.sliders = list(sliders)
        self.selected = 0
        self.dragging: int | None = None
        self.message = ""  # a line under the sliders: a value refused or clamped
        self.version = 0  # bumped on every change, so the image is redrawn only then

    def __getitem__(self, name: str) -> Slider:
        for slider in self.sliders:
            if slider.name == name:
                return slider
        raise KeyError(name)

    def set_value(self, name: str, value: float) -> None:
        self[name].set(value)
        self.version += 1

    def replace(self, slider: Slider) -> None:
        """Put ``slider`` in the place of the one of its name (a colour scale's new field)."""
        at = [s.name for s in self.sliders].index(slider.name)
        self.sliders[at] = slider
        self.version += 1

    def set_message(self, text: str) -> None:
        if text != self.message:
            self.message = text
            self.version += 1

    def message_lines(self) -> list[str]:
        """The message wrapped at words to the width of the rows."""
        from PIL import Image, ImageDraw
        measure = ImageDraw.Draw(Image.new("RGBA", (1, 1))).textlength
        lines: list[str] = []
        for word in self.message.split():
            if lines and measure(f"{lines[-1]} {word}", font=_font()) <= MESSAGE_WIDTH:
                lines[-1] += f" {word}"
            else:
                lines.append(word)
        return lines

    def special(self, key: str) -> None:
        """'up', 'down', 'left', 'right', 'home' (back to the start value), 'end' (maximum)."""
        if not self.sliders:  # a model with no settings to change
            return
        current = self.sliders[self.selected]
        if key == "down":
            self.selected = (self.selected + 1) % len(self.sliders)
        elif key == "up":
            self.selected = (self.selected - 1) % len(self.sliders)
        elif key == "right":
            current.increment()
        elif key == "left":
            current.decrement()
        elif key == "home":
            current.set(current.default)
        elif key == "end":
            current.set(current.maximum)
        self.version += 1

    def _bar_at(self, x: float, y: float) -> int | None:
        x0, y0 = SLIDER_ORIGIN
        row = int((y - y0) // SLIDER_ROW_HEIGHT)
        if 0 <= row < len(self.sliders) and x0 <= x <= x0 + SLIDER_BAR_WIDTH:
            return row
        return None

    def press(self, x: float, y: float) -> bool:
        """A left press: selects and sets the slider under it; True if one was hit."""
        row = self._bar_at(x, y)
        if row is None:
            return False
        self.selected = self.dragging = row
        self.drag(x)
        return True

    def drag(self, x: float) -> bool:
        if self.dragging is None:
            return False
        self.sliders[self.dragging].set_fraction((x - SLIDER_ORIGIN[0]) / SLIDER_BAR_WIDTH)
        self.version += 1
        return True

    def release(self) -> None:
        self.dragging = None

    def size(self) -> tuple[int, int]:
        """The panel's box: the rows (and message lines) with PANEL_PADDING around them."""
        rows = SLIDER_ROW_HEIGHT * len(self.sliders) + \
            MESSAGE_ROW_HEIGHT * len(self.message_lines())
        return SLIDER_BAR_WIDTH + SLIDER_TEXT_WIDTH + 2 * PANEL_PADDING, rows + 2 * PANEL_PADDING

    def place(self) -> tuple[int, int]:
        """Top-left corner of the box, so that the rows start at SLIDER_ORIGIN."""
        return SLIDER_ORIGIN[0] - PANEL_PADDING, SLIDER_ORIGIN[1] - PANEL_PADDING

    def image(self) -> np.ndarray:
        """RGBA uint8, opaque: the text and bars of each slider, the message under them."""
        from PIL import Image, ImageDraw
        width, height = self.size()
        image = Image.new("RGBA", (width, height), PANEL_BACKGROUND)
        draw = ImageDraw.Draw(image)
        font = _font()
        x0 = y0 = PANEL_PADDING
        for row, slider in enumerate(self.sliders):
            top = y0 + row * SLIDER_ROW_HEIGHT
            color = (255, 255, 0, 255) if row == self.selected else (255, 255, 255, 255)
            draw.text((x0, top), slider.text(), fill=color, font=font)
            bar_top = top + SLIDER_BAR_OFFSET
            draw.rectangle((x0, bar_top, x0 + SLIDER_BAR_WIDTH - 1,
                            bar_top + SLIDER_BAR_HEIGHT), outline=color)
            filled = int(round(slider.fraction * (SLIDER_BAR_WIDTH - 1)))
            if filled > 0:
                draw.rectangle((x0, bar_top, x0 + filled, bar_top + SLIDER_BAR_HEIGHT),
                               fill=color)
        top = y0 + SLIDER_ROW_HEIGHT * len(self.sliders)
        for line in self.message_lines():
            draw.text((x0, top), line, fill=MESSAGE_COLOR, font=font)
            top += MESSAGE_ROW_HEIGHT
        return np.asarray(image)


class MenuPanel:
    """The right-button menu as a panel: shown at the click, an entry clicked sends its key."""

    def __init__(self):
        self.visible = False
        self.origin = (0, 0)
        self.version = 0

    def toggle(self, x: float, y: float) -> None:
        self.visible = not self.visible
        self.origin = (int(x), int(y))
        self.version += 1

    def hide(self) -> None:
        if self.visible:
            self.visible = False
            self.version += 1

    def size(self) -> tuple[int, int]:
        return 230, MENU_PADDING * 2 + MENU_ROW_HEIGHT * len(MENU_ENTRIES)

    def place(self, window_width: int, window_height: int) -> tuple[int, int]:
        """Top-left corner: at the click, moved in so the whole panel is on screen."""
        width, height = self.size()
        x = min(self.origin[0], max(0, window_width - width))
        y = min(self.origin[1], max(0, window_height - height))
        return x, y

    def entry_at(self, x: float, y: float, window_width: int, window_height: int) -> str | None:
        """The key of the entry under (x, y), or None."""
        left, top = self.place(window_width, window_height)
        width, _ = self.size()
        row = int((y - top - MENU_PADDING) // MENU_ROW_HEIGHT)
        if left <= x < left + width and 0 <= row < len(MENU_ENTRIES) and y >= top + MENU_PADDING:
            return MENU_ENTRIES[row][1]
        return None

    def image(self) -> np.ndarray:
        from PIL import Image, ImageDraw
        width, height = self.size()
        image = Image.new("RGBA", (width, height), (30, 30, 40, 255))
        draw = ImageDraw.Draw(image)
        draw.rectangle((0, 0, width - 1, height - 1), outline=(200, 200, 200, 255))
        font = _font()
        for row, (entry, _key) in enumerate(MENU_ENTRIES):
            draw.text((MENU_PADDING + 4, MENU_PADDING + row * MENU_ROW_HEIGHT + 1), entry,
                      fill=(255, 255, 255, 255), font=font)
        return np.asarray(image)


class ColorLegend:
    """The colour scale of a field: its name and unit, a bar from blue to red, low and high."""

    WIDTH, HEIGHT = 230, 50
    BAR = (8, 22, 222, 32)  # left, top, right, bottom inside the panel

    def __init__(self):
        self.field = ""
        self.unit = ""
        self.low = 0.0
        self.high = 1.0
        self.version = 0

    def set(self, field_name: str, unit: str, low: float, high: float) -> None:
        shown = (field_name, unit, f"{low:.4g}", f"{high:.4g}")
        if shown != (self.field, self.unit, f"{self.low:.4g}", f"{self.high:.4g}"):
            self.version += 1
        self.field, self.unit, self.low, self.high = field_name, unit, low, high

    def size(self) -> tuple[int, int]:
        return self.WIDTH, self.HEIGHT

    def image(self) -> np.ndarray:
        """RGBA uint8, opaque: a dark box with the title, the bar and its two ends."""
        from PIL import Image, ImageDraw

        from .looks import scale_colors
        image = Image.new("RGBA", self.size(), (30, 30, 40, 255))
        draw = ImageDraw.Draw(image)
        font = _font()
        title = f"{self.field} ({self.unit})" if self.unit else self.field
        draw.text((8, 3), title, fill=(255, 255, 255, 255), font=font)
        left, top, right, bottom = self.BAR
        ramp = (scale_colors(np.linspace(0.0, 1.0, right - left)) * 255).astype(np.uint8)
        bar = np.repeat(ramp[None, :, :], bottom - top, axis=0)
        image.paste(Image.fromarray(bar, "RGB"), (left, top))
        draw.text((left, bottom + 1), f"{self.low:.4g}", fill=(255, 255, 255, 255), font=font)
        high = f"{self.high:.4g}"
        width = draw.textlength(high, font=font) if hasattr(draw, "textlength") else 6 * len(high)
        draw.text((right - width, bottom + 1), high, fill=(255, 255, 255, 255), font=font)
        return np.asarray(image)


_FONT = None


def _font():
    global _FONT
    if _FONT is None:
        from PIL import ImageFont
        try:
            _FONT = ImageFont.load_default(size=FONT_SIZE)
        except TypeError:  # Pillow < 10.1: the fixed bitmap font
            _FONT = ImageFont.load_default()
    return _FONT


class OverlayRenderer:
    """Draws RGBA images at window-pixel positions; caches one texture per panel."""

    def __init__(self):
        from OpenGL import GL

        from .shaders import OVERLAY_FRAGMENT, OVERLAY_VERTEX, compile_program
        self._gl = GL
        self._program = compile_program(OVERLAY_VERTEX, OVERLAY_FRAGMENT, "overlay")
        self._vao = GL.glGenVertexArrays(1)
        self._vbo = GL.glGenBuffers(1)
        GL.glBindVertexArray(self._vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, 4 * 4 * 4, None, GL.GL_DYNAMIC_DRAW)
        GL.glEnableVertexAttribArray(0)
        GL.glVertexAttribPointer(0, 2, GL.GL_FLOAT, GL.GL_FALSE, 16, ctypes.c_void_p(0))
        GL.glEnableVertexAttribArray(1)
        GL.glVertexAttribPointer(1, 2, GL.GL_FLOAT, GL.GL_FALSE, 16, ctypes.c_void_p(8))
        GL.glBindVertexArray(0)
        self._textures: dict[str, tuple] = {}  # name -> (texture, version, width, height)

    def _texture(self, name: str, version, make_image) -> tuple[int, int, int]:
        GL = self._gl
        texture, cached_version, width, height = self._textures.get(name, (None, None, 0, 0))
        if texture is None:
            texture = GL.glGenTextures(1)
        if cached_version != version:
            image = np.ascontiguousarray(make_image())
            height, width = image.shape[:2]
            GL.glBindTexture(GL.GL_TEXTURE_2D, texture)
            GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
            GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_RGBA8, width, height, 0, GL.GL_RGBA,
                            GL.GL_UNSIGNED_BYTE, image)
            for parameter in (GL.GL_TEXTURE_MIN_FILTER, GL.GL_TEXTURE_MAG_FILTER):
                GL.glTexParameteri(GL.GL_TEXTURE_2D, parameter, GL.GL_NEAREST)
            GL.glBindTexture(GL.GL_TEXTURE_2D, 0)
            self._textures[name] = (texture, version, width, height)
        return texture, width, height

    def draw(self, name: str, version, make_image, x: int, y: int,
             viewport: tuple[int, int]) -> None:
        """Draw the image ``make_image()`` (rebuilt when ``version`` changes) at (x, y)."""
        GL = self._gl
        texture, width, height = self._texture(name, version, make_image)
        quad = np.array([(x, y, 0, 0), (x + width, y, 1, 0),
                         (x, y + height, 0, 1), (x + width, y + height, 1, 1)], dtype=np.float32)
        GL.glDisable(GL.GL_DEPTH_TEST)
        GL.glUseProgram(self._program)
        GL.glUniform2f(GL.glGetUniformLocation(self._program, "viewport"), *viewport)
        GL.glUniform1i(GL.glGetUniformLocation(self._program, "panel"), 0)
        GL.glActiveTexture(GL.GL_TEXTURE0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, texture)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo)
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, quad.nbytes, quad)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
        GL.glBindVertexArray(self._vao)
        GL.glDrawArrays(GL.GL_TRIANGLE_STRIP, 0, 4)
        GL.glBindVertexArray(0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)
        GL.glUseProgram(0)
        GL.glEnable(GL.GL_DEPTH_TEST)
