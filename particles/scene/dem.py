"""The DEM sections of a scene file: domain, time, blocks, [dem], [walls], [collider]."""
from __future__ import annotations

import numpy as np

from ..models.dem import AXES, CONFIGS, dem_periods, sphere_offsets
from ..params import SimParams
from .scene import Block, DEMPhysics, Scene, box_lattice
from .tables import (
    MISSING,
    Table,
    check_count,
    check_grid,
    check_memory,
    parse_output,
    parse_time,
)

# the model's reset configurations, a box of lattice points and the sample's addSphere ball
BLOCK_TYPES = (*CONFIGS, "box", "sphere")
INTEGRATORS = ("euler",)        # the sample's explicit Euler with wall clamping
PRECISIONS = ("float32",)


def parse_dem(root: Table, name, description, source, text) -> Scene:
    """A DEM scene from the file's tables (``root``), [scene] already read."""
    dom = root.table("domain")
    dom.choice("units", ("dimensionless",), "dimensionless", what="units for a DEM scene")
    grid = check_grid(dom.raw("grid_size", 64, ""), f"{source}: [domain] grid_size")
    radius = dom.number("particle_radius", 1.0 / 64.0, low=0.0, high=1.0, low_open=True)
    # the key SPH's cases use: the axes on which the box is periodic instead of walled
    periodic = dom.raw("periodic", [], "a list of axis names, e.g. ['x', 'z']")
    if not isinstance(periodic, list) or any(a not in AXES for a in periodic) or \
            len(set(periodic)) != len(periodic):
        raise dom.error("periodic", "must list distinct axes", f"a list of {list(AXES)}")
    try:
        dem_periods(periodic, grid, SimParams.defaults(1, grid, radius).cellSize.as_array())
    except ValueError as exc:
        raise dom.error("periodic", str(exc).split("; allowed")[0],
                        "a periodic axis of grid_size N needs particle_radius = 1 / N "
                        "(the grid spans the box), N >= 4") from None
    dom.finish()
    dt, steps, t_end, iterations, t = parse_time(root, "dem")
    t.finish()

    d = root.table("dem", {})
    dem_kw = {
        "spring": d.number("spring", 0.5, low=0.0),
        "damping": d.number("damping", 0.02, low=0.0),
        "shear": d.number("shear", 0.1, low=0.0),
        "attraction": d.number("attraction", 0.0, low=0.0),
        "global_damping": d.number("global_damping", 1.0, low=0.0, high=1.0),
        "gravity": d.vector("gravity", 3, (0.0, -0.0003, 0.0)),
        "integrator": d.choice("integrator", INTEGRATORS, "euler", what="integrator"),
        "precision": d.choice("precision", PRECISIONS, "float32", what="precision"),
        "periodic": tuple(periodic),
    }
    d.finish()
    w = root.table("walls", {})
    dem_kw["boundary_damping"] = w.number("boundary_damping", -0.5, low=-1.0, high=0.0)
    w.choice("type", ("box",), "box", what="wall type for a DEM scene")
    w.finish()
    c = root.table("collider", {})
    dem_kw["collider"] = c.boolean("enabled", True)
    dem_kw["collider_pos"] = c.vector("position", 3, (-1.2, -0.8, 0.8))
    dem_kw["collider_radius"] = c.number("radius", 0.2, low=0.0, low_open=True)
    c.finish()
    every, checkpoint_every = parse_output(root)

    blocks = _parse_blocks(root, source, radius)
    n = max(b.start + b.count for b in blocks)
    return Scene(name=name, description=description, model="dem", source=source, text=text,
                 num_particles=n, timestep=dt, steps=steps, t_end=t_end,
                 output_every=every, checkpoint_every=checkpoint_every, grid_size=grid,
                 particle_radius=radius, iterations=iterations, blocks=tuple(blocks),
                 dem=DEMPhysics(**dem_kw))


def _inside_box(tbl: Table, key: str, points, radius: float) -> None:
    """Every point a radius inside the DEM box [-1, 1]^3."""
    lo, hi = -1.0 + radius, 1.0 - radius
    for p in points:
        if any(not (lo - 1e-9 <= v <= hi + 1e-9) for v in p):
            where = "the box [-1, 1]^3" if radius == 0 else \
                "the box [-1, 1]^3 less a particle radius"
            raise tbl.error(key, "the block lies (partly) outside the domain",
                            f"{'corners' if radius == 0 else 'particle centres'} within "
                            f"[{lo:g}, {hi:g}] on each axis ({where})")


def _parse_blocks(root: Table, source: str, radius: float) -> list[Block]:
    raw = root.raw("block", MISSING, "one or more [[block]] tables")
    if not isinstance(raw, list) or not raw:
        raise root.error("block", "must be one or more [[block]] tables", "[[block]] tables")
    blocks, next_start = [], 0
    for k, entry in enumerate(raw):
        b = Table(entry, f"[[block]] {k + 1}", source)
        kind = b.choice("type", BLOCK_TYPES, what="block type")
        start = b.integer("start", next_start, low=0, high=next_start,
                          allowed=f"an integer in [0, {next_start}] (a block may overwrite "
                                  f"earlier slots, as the sample's addSphere, but leave no gap)")
        velocity = b.vector("velocity", 3, (0.0, 0.0, 0.0))
        if kind in ("grid", "random"):
            count = check_count(b.raw("count", MISSING, "an integer >= 1"),
                                 f"{source}: [[block]] {k + 1} count")
            blk = Block(kind, start, count, velocity)
        elif kind == "box":
            lo = b.vector("min", 3)
            hi = b.vector("max", 3)
            for a, c in zip(lo, hi):
                if c - a < 2.0 * radius:
                    raise b.error("max", "must exceed min by a particle diameter on each axis",
                                  f"max - min >= {2 * radius:g} per axis")
            _inside_box(b, "min", [lo], 0.0)
            _inside_box(b, "max", [hi], 0.0)
            jitter = b.number("jitter", 0.01, low=0.0, high=0.5,
                              allowed="a fraction of the radius in [0, 0.5] (the sample's 0.01)")
            if b.has("spacing") and b.has("count"):
                raise b.error("count", "both spacing and count given", "spacing or count")
            if b.has("count"):
                count = check_count(b.data["count"], f"{source}: [[block]] {k + 1} count")
                b.used.add("count")
                vol = np.prod([c - a for a, c in zip(lo, hi)])
                spacing = float((vol / count) ** (1.0 / 3.0))
                while len(box_lattice(lo, hi, spacing, radius)) < count and spacing > 1e-6:
                    spacing *= 0.99
            else:
                spacing = b.number("spacing", 2.0 * radius, low=0.0, low_open=True,
                                   allowed="a number > 0 (default: one particle diameter)")
            pts = box_lattice(lo, hi, spacing, radius)
            count = int(b.data["count"]) if b.has("count") else len(pts)
            if count < 1:
                raise b.error("spacing", "no particle fits", "a spacing smaller than the box")
            blk = Block(kind, start, count, velocity, lo=lo, hi=hi, spacing=spacing,
                        jitter=jitter)
        else:  # sphere: the sample's addSphere
            centre = b.vector("centre", 3)
            r = b.integer("r", 10, low=1, high=64,
                          allowed="an integer in [1, 64]: the ball's radius in particle "
                                  "diameters (the sample's ball radius slider, 10)")
            spacing = b.number("spacing", 2.0 * radius, low=0.0, low_open=True,
                               allowed="a number > 0 (default: one particle diameter)")
            offsets = sphere_offsets(r, spacing, radius)
            extent = float(np.abs(offsets).max(initial=0.0))
            corners = [tuple(c + s * extent for c, s in zip(centre, signs))
                       for signs in ((-1, -1, -1), (1, 1, 1))]
            _inside_box(b, "centre", corners, radius)
            blk = Block(kind, start, len(offsets), velocity, centre=centre, r=r, spacing=spacing)
        b.finish()
        blocks.append(blk)
        next_start = max(next_start, blk.start + blk.count)
        check_count(next_start, f"{source}: [[block]] {k + 1} (total particles)")
        check_memory(next_start, f"{source}: [[block]] {k + 1} count = {blk.count}"
                                 + (f" (total {next_start})" if next_start != blk.count else ""))
    return blocks
