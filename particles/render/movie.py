"""A run's frames drawn off screen into a video (``particles movie``).

Each frame of the run's ``.pvd`` series is drawn as ``particles snapshot`` draws a scene
(camera at (0, 0, -3), the sample's box, the same looks), from the frame file alone: the
model, the particle size, the collider and, for SPH, the walls come from its field data
and point arrays. A field colouring keeps one range over the whole movie, so colours compare
between frames. GIFs are written with Pillow, MP4 with imageio and its ffmpeg plugin.
"""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..output import read_pvd, read_vtu
from .context import OffscreenContext

FORMATS = (".gif", ".mp4")
COLORS = ("auto", "index", "speed", "density", "pressure")


class FrameView:
    """What the drawing code asks a model, answered by a run's frame files."""

    supports_interop = False
    backend_name = "numpy"
    collider = None

    def __init__(self, first_points: np.ndarray, first_data: dict, field_data: dict,
                 source: Path):
        self.kind = (field_data.get("model") or ["DEM"])[0].lower()
        self.num_particles = len(first_points)
        if self.kind == "dem":
            radius = first_data.get("radius")
            self.particle_radius = float(radius[0]) if radius is not None and len(radius) \
                else 1.0 / 64.0
            self._extent = (-np.ones(3), np.ones(3))
        else:  # as SPHSystem.extent: the first frame's bounds, widened by a tenth
            spacing = field_data.get("particle_spacing")
            if spacing is None:
                raise ValueError(f"{source}: an SPH frame without particle_spacing in its "
                                 f"field data (written by an older version?)")
            self.particle_radius = 0.5 * float(spacing[0])
            pos = first_points.astype(np.float64)
            lo, hi = pos.min(axis=0), pos.max(axis=0)
            centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) / 0.9
            self._extent = (centre - half, centre + half)
        self._box = self._extent
        if "box_min" in field_data and "box_max" in field_data:  # the tank, as SPHSystem.box
            self._box = (np.asarray(field_data["box_min"], np.float64),
                         np.asarray(field_data["box_max"], np.float64))
        self.color_fields = ("index", "speed") if self.kind == "dem" else \
            ("speed", "density", "pressure")
        self.field_units = {} if self.kind == "dem" else \
            {"speed": "m/s", "density": "kg/m^3", "pressure": "Pa"}
        self.show(first_points, first_data, field_data)

    def extent(self):
        return self._extent

    def box(self):
        return self._box

    def show(self, points: np.ndarray, data: dict, field_data: dict | None = None) -> None:
        if len(points) != self.num_particles:
            raise ValueError(f"a frame holds {len(points)} particles, the first "
                             f"{self.num_particles}: one movie draws one run")
        self.points, self.data = points, data
        field_data = field_data or {}
        self.collider = None
        if "collider_position" in field_data and "collider_radius" in field_data:
            self.collider = SimpleNamespace(
                position=np.asarray(field_data["collider_position"], np.float32),
                radius=float(field_data["collider_radius"][0]))

    def positions(self) -> np.ndarray:
        out = np.ones((self.num_particles, 4), dtype=np.float32)
        out[:, :3] = self.points
        return out

    def field_values(self, name: str) -> np.ndarray:
        if name == "speed":
            v = np.asarray(self.data["velocity"], dtype=np.float64)
            values = np.sqrt((v * v).sum(axis=1))
        else:
            values = np.asarray(self.data[name], dtype=np.float64)
        if "type" in self.data:  # walls have no value to show: grey
            values = np.where(np.asarray(self.data["type"]) == 0, values, np.nan)
        return values


def check_movie_path(out) -> Path:
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ValueError(f"--out must name a .gif or .mp4 file, got {str(out)!r}")
    return out


def run_series(run_dir) -> Path:
    """The one .pvd collection in ``run_dir`` (or ``run_dir`` itself, a .pvd file)."""
    run_dir = Path(run_dir)
    if run_dir.suffix == ".pvd" and run_dir.is_file():
        return run_dir
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such run folder (the --out of `particles run`)")
    series = sorted(run_dir.glob("*.pvd"))
    if len(series) != 1:
        found = ", ".join(p.name for p in series) or "none"
        raise ValueError(f"{run_dir}: a run folder holds one .pvd series, found {found}; "
                         f"name the .pvd file instead")
    return series[0]


def _time_label(seconds: float, kind: str) -> str:
    return f"t = {seconds:.3f} s" if kind == "sph" else f"t = {seconds:.4g}"


def _stamp(image: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    from .overlay import _font
    picture = Image.fromarray(image, "RGB")
    ImageDraw.Draw(picture).text((10, 8), text, fill=(255, 255, 255), font=_font())
    return np.asarray(picture)


def _write(images: list[np.ndarray], out: Path, fps: float) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        from PIL import Image
        # one palette for the whole movie (of the middle frame): no flicker between frames
        palette = Image.fromarray(images[len(images) // 2]).quantize(colors=255)
        frames = [Image.fromarray(im).quantize(palette=palette, dither=Image.Dither.NONE)
                  for im in images]
        frames[0].save(out, save_all=True, append_images=frames[1:], loop=0,
                       duration=max(20, int(round(1000.0 / fps))), optimize=True)
        return
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (imageio's mp4 writer)
    except ImportError as exc:
        raise RuntimeError(f"an .mp4 needs imageio and imageio-ffmpeg ({exc.name} is "
                           f"missing): python3 -m pip install imageio imageio-ffmpeg; "
                           f"a .gif needs only Pillow") from None
    with imageio.get_writer(out, fps=fps, codec="libx264", quality=7,
                            macro_block_size=8, ffmpeg_log_level="error") as writer:
        for im in images:
            writer.append_data(im)


def make_movie(run_dir, out, size: tuple[int, int] = (480, 360), fps: float = 10.0,
               mode: str = "spheres", look: str = "sample", color: str = "auto",
               stride: int = 1, platform: str | None = None) -> dict:
    """Draw every ``stride``-th frame of the run in ``run_dir`` into ``out`` (.gif or .mp4).

    Returns what was made: the file, its frame count, the simulated time span."""
    out = check_movie_path(out)
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= 100):
        raise ValueError(f"fps must be a number in (0, 100], got {fps!r}")
    images, info = draw_frames(run_dir, size, mode, look, color, stride, platform)
    _write(images, out, fps)
    return {"path": out, **info}


def draw_frames(run_dir, size: tuple[int, int] = (480, 360), mode: str = "spheres",
                look: str = "sample", color: str = "auto", stride: int = 1,
                platform: str | None = None) -> tuple[list[np.ndarray], dict]:
    """The pictures of every ``stride``-th frame, (H, W, 3) uint8 each, and what they show."""
    from .looks import check_mode, field_colors, get_look, value_range
    if color not in COLORS:
        raise ValueError(f"colour field must be one of {COLORS}; got {color!r}")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    check_mode(mode)
    get_look(look)
    pvd = run_series(run_dir)
    frames = read_pvd(pvd)[::stride]
    if not frames:
        raise ValueError(f"{pvd}: the series holds no frames")
    points, data, field = read_vtu(frames[0][1])
    view = FrameView(points, data, field, frames[0][1])
    name = view.color_fields[0] if color == "auto" else color
    if name not in view.color_fields:
        raise ValueError(f"colour field {name!r}: a {view.kind.upper()} run's frames have "
                         f"{view.color_fields}")
    low = high = None
    if name != "index":  # one range over the whole movie
        finite = []
        for _, path in frames:
            view.show(*read_vtu(path)[:2])
            v = view.field_values(name)
            finite.append(v[np.isfinite(v)])
        low, high = value_range(np.concatenate(finite))
    width, height = size
    images = []
    with OffscreenContext(width, height, platform) as context:
        from .camera import Camera
        from .interop import PositionLink
        from .looks import ViewFit
        from .overlay import ColorLegend, OverlayRenderer
        from .renderer import SceneRenderer
        fit = ViewFit(view)
        renderer = SceneRenderer(view.num_particles, fit.length(view.particle_radius), look,
                                 box=fit.box)
        renderer.set_window_size(width, height)
        overlay = OverlayRenderer() if low is not None else None
        legend = ColorLegend()
        if low is not None:
            legend.set(name, view.field_units.get(name, ""), low, high)
        camera = Camera()
        link = PositionLink(view, renderer.particles, "off", fit)
        try:
            for t, path in frames:
                view.show(*read_vtu(path))
                with link.simulation():
                    pass  # uploads this frame's positions
                if low is not None:
                    renderer.particles.set_colors(field_colors(view.field_values(name),
                                                               low, high))
                renderer.draw_with(camera.modelview(), Camera.projection(width, height),
                                   view.collider, mode)
                if overlay is not None:
                    overlay.draw("legend", legend.version, legend.image, 10,
                                 height - legend.HEIGHT - 10, (width, height))
                images.append(_stamp(context.read_pixels(), _time_label(t, view.kind)))
        finally:
            link.close()
            renderer.delete()
    return images, {"frames": len(images), "first_time": frames[0][0],
                    "last_time": frames[-1][0], "kind": view.kind, "color": name}
