"""One frame of a scene, drawn off screen and written as PNG (``particles snapshot``).

The frame is the desktop program's first view: camera at (0, 0, -3), no
rotation, the scene's collider, after ``steps`` updates of the scene's time
step. On the cuda backend the steps run inside the OpenGL buffer (interop)
when the off-screen context is on the NVIDIA GPU, as in the program.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .context import OffscreenContext


@dataclass
class SnapshotInfo:
    """What drew the picture: for logs and tests."""
    gl: str           # platform, renderer and version
    backend: str      # backend note of the ParticleSystem
    positions: str    # "interop" or "copy"
    steps: int


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H), e.g. '640x480'."""
    if not isinstance(text, str):
        raise TypeError(f"size must be a string 'WxH', got {type(text).__name__} {text!r}")
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ValueError(f"size must be 'WxH' with two positive integers, e.g. 640x480; "
                         f"got {text!r}")
    return int(parts[0]), int(parts[1])


def take_snapshot(scene, steps: int = 0, size: tuple[int, int] = (640, 480),
                  mode: str = "spheres", look: str = "sample", backend: str = "auto",
                  platform: str | None = None, interop: str = "auto", color: str = "auto"
                  ) -> tuple[np.ndarray, SnapshotInfo]:
    """Run ``steps`` updates of ``scene`` and draw it: ((H, W, 3) uint8 image, info).

    ``color``: "auto" (the scene's first colouring: the sample's index ramp for
    DEM, speed for SPH), "index", "speed", "density" or "pressure"; a field
    colouring draws its legend in the bottom-left corner.
    """
    from .interop import check_interop
    from .looks import (
        ViewFit,
        check_color_field,
        check_mode,
        check_model_color,
        field_colors,
        get_look,
        value_range,
    )
    if color != "auto":
        check_color_field(color)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ValueError(f"steps must be an integer >= 0, got {steps!r}")
    check_mode(mode)
    get_look(look)
    check_interop(interop)
    width, height = size
    with OffscreenContext(width, height, platform) as context:
        system = scene.create_model(backend)
        if color != "auto":  # before the steps: a field the model lacks is refused at once
            check_model_color(system, color)
        fit = ViewFit(system)
        # the renderer imports OpenGL.GL, so only now that the platform is chosen
        from .camera import Camera
        from .interop import PositionLink
        from .renderer import SceneRenderer
        renderer = SceneRenderer(system.num_particles, fit.length(system.particle_radius), look,
                                 box=fit.box)
        renderer.set_window_size(width, height)
        link = PositionLink(system, renderer.particles, interop, fit)
        try:
            with link.simulation():
                system.advance(int(steps))
            from .looks import color_fields, field_unit, field_values
            field = color_fields(system)[0] if color == "auto" else color
            legend = None
            if field != "index":
                from .overlay import ColorLegend
                values = field_values(system, field)
                low, high = value_range(values)
                renderer.particles.set_colors(field_colors(values, low, high))
                legend = ColorLegend()
                legend.set(field, field_unit(system, field), low, high)
            camera = Camera()
            renderer.draw_with(camera.modelview(), Camera.projection(width, height),
                               system.collider, mode)
            if legend is not None:
                from .overlay import OverlayRenderer
                overlay = OverlayRenderer()
                overlay.draw("legend", legend.version, legend.image, 10,
                             height - legend.HEIGHT - 10, (width, height))
            image = context.read_pixels()
            info = SnapshotInfo(context.describe(), system.backend_note, link.mode, int(steps))
        finally:
            link.close()
            renderer.delete()
    return image, info


def save_png(image: np.ndarray, path) -> Path:
    """Write an (H, W, 3) uint8 image as PNG with Pillow; creates the folder if needed."""
    from PIL import Image
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"output file must end in .png, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image, "RGB").save(path)
    return path


def load_png(path) -> np.ndarray:
    from PIL import Image
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))
