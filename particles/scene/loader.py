"""Loading scenes: the built-in TOML files of particles/scenes/ by name, or a path."""
from __future__ import annotations

import dataclasses
import os
from importlib import resources
from pathlib import Path

import tomllib

from ..grid import MODES as GRID_MODES
from ..models.sph.setup import DEFAULT_SKIN, MAX_SKIN
from .dem import parse_dem
from .scene import MODELS, Scene
from .sph import parse_sph
from .tables import (
    HOST_BYTES_PER_PARTICLE,
    SceneError,
    Table,
    check_memory,
    sph_host_bytes_per_particle,
)


def builtin_names() -> list[str]:
    """The built-in scenes: the names of particles/scenes/*.toml."""
    files = resources.files("particles.scenes")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    """The text of the built-in scene file NAME.toml."""
    return resources.files("particles.scenes").joinpath(f"{name}.toml").read_text()


def list_scenes() -> list[Scene]:
    """The built-in scenes: the sample's default first, then DEM, then SPH, by name."""
    scenes = [load_scene(name) for name in builtin_names()]
    return sorted(scenes, key=lambda s: (s.name != "default", s.model != "dem", s.name))


def load_scene(name_or_path: str | os.PathLike) -> Scene:
    """A built-in scene by name, or a .toml file by path; SceneError when it is not valid."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name in builtin_names():
        return parse_scene(builtin_text(text_name), f"built-in {text_name}.toml")
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text()
        except OSError as exc:
            raise SceneError(f"scene file {text_name}: cannot be read ({exc.strerror}); "
                             f"allowed: a built-in name ({', '.join(builtin_names())}) or a "
                             f"readable .toml file") from None
        return parse_scene(text, text_name)
    raise SceneError(f"scene {text_name!r}: not a built-in scene nor a .toml file; allowed: "
                     f"{', '.join(builtin_names())} or a path to FILE.toml")


def parse_scene(text: str, source: str = "<scene>") -> Scene:
    """A scene from a file's text; ``source`` names the file in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{source}: not valid TOML ({exc}); allowed: a TOML file as in "
                         f"particles/scenes/default.toml") from None
    root = Table(data, "file", source)
    head = root.table("scene")
    name = head.string("name", allowed_text="a short name, e.g. 'default'")
    if not name.strip():
        raise head.error("name", "empty", "a short name, e.g. 'default'")
    description = head.string("description", "")
    model = head.choice("model", MODELS, what="model")
    seed = head.integer("seed", 1973, low=0, high=2**32 - 1,
                        allowed="an integer in [0, 2^32 - 1]: srand() before the blocks "
                                "(the sample's 1973)")
    head.finish()
    grid = root.table("grid", {})
    grid_mode = grid.choice("mode", GRID_MODES, "exact", what="grid mode")
    stencil = grid.integer("stencil", 1, low=1, high=2,
                           allowed="1 (cells of the kernel support, 27 visited) or, with mode "
                                   "= \"fast\" in an SPH scene, 2 (cells of half the "
                                   "support, 125 visited)")
    if stencil != 1 and (grid_mode != "fast" or model != "sph"):
        raise grid.error("stencil", "needs mode = \"fast\" in an SPH scene",
                         "1, or 2 with [grid] mode = \"fast\" and model = \"sph\"")
    listed = grid.boolean("neighbour_list", False)
    list_allowed = "true only with [grid] mode = \"fast\", stencil = 1 in an SPH scene"
    if listed and (grid_mode != "fast" or model != "sph" or stencil != 1):
        raise grid.error("neighbour_list", "needs mode = \"fast\" and stencil 1 in an SPH "
                         "scene", list_allowed)
    if grid.has("skin") and not listed:
        raise grid.error("skin", "needs neighbour_list = true", "a skin with neighbour_list "
                         "= true (" + list_allowed + ")")
    skin = grid.number("skin", DEFAULT_SKIN, low=0.0, high=MAX_SKIN, low_open=True,
                       allowed=f"a fraction of the kernel support 2h in (0, {MAX_SKIN}] "
                               f"(default {DEFAULT_SKIN})") if listed else None
    grid.finish()
    parse = parse_dem if model == "dem" else parse_sph
    scene = parse(root, name, description, source, text)
    root.finish()
    scene = dataclasses.replace(scene, seed=seed, grid_mode=grid_mode, grid_stencil=stencil,
                                grid_skin=skin)
    check_memory(scene.num_particles, f"{source}: the scene's particles",
                 HOST_BYTES_PER_PARTICLE if model == "dem" else
                 sph_host_bytes_per_particle(scene.sph.precision))
    return scene
