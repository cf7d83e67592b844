"""Reading one TOML table: typed getters whose errors name the table, the key, the value
and what is allowed (SceneError); the checks and the sections ([time], [output]) that the
DEM and SPH readers share."""
from __future__ import annotations

import math
import numbers

from ..backends import host_memory
from ..grid import BYTES_PER_PARTICLE, MAX_DOMAIN_CELLS, MAX_GRID_CELLS, MAX_PARTICLES


class SceneError(ValueError):
    """A scene file that cannot be run; the message names the key, the value, what is allowed."""


MISSING = object()  # the default of a key the file must give


def _show(value) -> str:
    """A value as a message quotes it: TOML's spelling of booleans, "a table" for a table."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return "a table" if isinstance(value, dict) else repr(value)


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


class Table:
    """One TOML table being read: typed getters that raise SceneError, unknown keys refused."""

    def __init__(self, data, title: str, source: str):
        self.title, self.source = title, source
        if not isinstance(data, dict):
            raise SceneError(f"{source}: {title} must be a table, got {_type_name(data)} "
                             f"{_show(data)}")
        self.data = data
        self.used: set[str] = set()

    def error(self, key: str, problem: str, allowed: str) -> SceneError:
        value = self.data.get(key, MISSING)
        shown = "" if value is MISSING else f" = {_show(value)}"
        return SceneError(f"{self.source}: {self.title} {key}{shown}: {problem}; "
                          f"allowed: {allowed}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key, default, allowed):
        """The key's value as the file gives it (``default`` if absent; MISSING: required),
        marked as read."""
        self.used.add(key)
        if key in self.data:
            return self.data[key]
        if default is MISSING:
            raise self.error(key, "missing", allowed)
        return default

    def number(self, key, default=MISSING, low=None, high=None, low_open=False,
               allowed=None) -> float:
        allowed = allowed or _range_text("a number", low, high, low_open)
        value = self.raw(key, default, allowed)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.error(key, f"must be a number, got {_type_name(value)}", allowed)
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, "must be finite", allowed)
        if low is not None and (value < low or (low_open and value == low)):
            raise self.error(key, "out of range", allowed)
        if high is not None and value > high:
            raise self.error(key, "out of range", allowed)
        return value

    def integer(self, key, default=MISSING, low=None, high=None, allowed=None) -> int:
        allowed = allowed or _range_text("an integer", low, high)
        value = self.raw(key, default, allowed)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise self.error(key, f"must be an integer, got {_type_name(value)}", allowed)
        value = int(value)
        if (low is not None and value < low) or (high is not None and value > high):
            raise self.error(key, "out of range", allowed)
        return value

    def boolean(self, key, default=MISSING) -> bool:
        value = self.raw(key, default, "true or false")
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {_type_name(value)}",
                             "true or false")
        return value

    def string(self, key, default=MISSING, allowed_text="a string") -> str:
        value = self.raw(key, default, allowed_text)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_type_name(value)}", allowed_text)
        return value

    def choice(self, key, choices, default=MISSING, what="name") -> str:
        allowed = ", ".join(repr(c) for c in choices)
        value = self.raw(key, default, allowed)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_type_name(value)}", allowed)
        if value not in choices:
            raise self.error(key, f"unknown {what}", allowed)
        return value

    def vector(self, key, length, default=MISSING, allowed=None) -> tuple[float, ...]:
        allowed = allowed or f"an array of {length} numbers"
        value = self.raw(key, default, allowed)
        if value is None and default is None:
            return None
        if not isinstance(value, (list, tuple)) or len(value) != length or any(
                isinstance(v, bool) or not isinstance(v, numbers.Real) for v in value):
            got = _type_name(value)
            if isinstance(value, (list, tuple)):
                got = f"{len(value)} entries" if len(value) != length else "an entry not a number"
            raise self.error(key, f"must be {length} numbers, got {got}", allowed)
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            raise self.error(key, "must be finite", allowed)
        return out

    def table(self, key, default=MISSING) -> Table:
        value = self.raw(key, default, "a table")
        return Table(value, f"[{key}]", self.source)

    def finish(self) -> None:
        unknown = [k for k in self.data if k not in self.used]
        if unknown and self.title == "file":  # a table of the file's top level
            key = unknown[0]
            known = ", ".join(f"[{k}]" for k in sorted(self.used))
            raise SceneError(f"{self.source}: [{key}]: unknown table for this model; "
                             f"allowed: {known}")
        if unknown:
            key = unknown[0]
            known = ", ".join(sorted(self.used)) or "none"
            raise SceneError(f"{self.source}: {self.title} {key} = {_show(self.data[key])}: "
                             f"unknown key; allowed: {known}")


def _range_text(what, low, high, low_open=False) -> str:
    if low is not None and high is not None:
        return f"{what} in {'(' if low_open else '['}{low:g}, {high:g}]"
    if low is not None:
        return f"{what} {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{what} <= {high:g}"
    return what


# -- checks shared by the readers and Scene.with_overrides ---------------------------------
# host bytes per particle: the reference backend's arrays plus the host copies
# that initial states and outputs are built from
HOST_BYTES_PER_PARTICLE = 2 * BYTES_PER_PARTICLE
# SPH holds about 196 B of state per particle (two states for the predictor-corrector,
# sorted copies, densities, masses, types) and builds its lattice in float64
SPH_HOST_BYTES_PER_PARTICLE = 512


def sph_host_bytes_per_particle(precision: str) -> int:
    """Host bytes per SPH particle: 512, and for a float64 state twice (reference arrays
    and host copies) the extra of its 8-byte reals."""
    if precision != "float64":
        return SPH_HOST_BYTES_PER_PARTICLE
    from ..models.sph.system import sph_bytes_per_particle
    return SPH_HOST_BYTES_PER_PARTICLE + 2 * (sph_bytes_per_particle(8)
                                            - sph_bytes_per_particle(4))


def check_count(count, where: str) -> int:
    """A particle count: an integer in [1, MAX_PARTICLES] (indices are 32-bit)."""
    if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 1:
        raise SceneError(f"{where} = {_show(count)}: must be an integer >= 1; allowed: "
                         f"1 .. {MAX_PARTICLES}")
    if count > MAX_PARTICLES:
        raise SceneError(f"{where} = {count}: too many particles (indices are 32-bit); "
                         f"allowed: 1 .. {MAX_PARTICLES}")
    return int(count)


def check_memory(num_particles: int, where: str,
                 bytes_per_particle: int = HOST_BYTES_PER_PARTICLE) -> None:
    """Refuse a particle count whose arrays cannot fit the host's free memory."""
    need = num_particles * bytes_per_particle
    have = host_memory()
    if need > have:
        raise SceneError(f"{where}: {num_particles} particles need {need / 2**30:.1f} GiB of "
                         f"host memory ({bytes_per_particle} B per particle); only "
                         f"{have / 2**30:.1f} GiB are free; allowed: at most "
                         f"{have // bytes_per_particle} particles on this machine")


def check_grid(value, where: str) -> tuple[int, int, int]:
    """A DEM grid: one side or [x, y, z], each a power of two, at most MAX_DOMAIN_CELLS (one
    process hashes as many: beyond MAX_GRID_CELLS in 32 bits, PARTICLES_WIDE_HASH)."""
    allowed = "a power of two per side (1, 2, 4, ..., 1024), one side or [x, y, z], " \
              f"at most {MAX_DOMAIN_CELLS} cells (beyond {MAX_GRID_CELLS} the hash " \
              "multiplies in 32 bits)"
    sides = [value] * 3 if not isinstance(value, (list, tuple)) else list(value)
    if len(sides) != 3 or any(isinstance(s, bool) or not isinstance(s, numbers.Integral)
                              for s in sides):
        raise SceneError(f"{where} = {_show(value)}: must be an integer or 3 integers; "
                         f"allowed: {allowed}")
    for s in sides:
        if s < 1 or s & (s - 1):
            raise SceneError(f"{where} = {_show(value)}: {s} is not a power of two (the hash "
                             f"wraps with & (side - 1)); allowed: {allowed}")
    if sides[0] * sides[1] * sides[2] > MAX_DOMAIN_CELLS:
        raise SceneError(f"{where} = {_show(value)}: {sides[0] * sides[1] * sides[2]} cells; "
                         f"allowed: {allowed}")
    return tuple(int(s) for s in sides)


# -- the sections both models read ------------------------------------------------------
def parse_output(root: Table) -> tuple[int, int]:
    """[output]: (every, checkpoint_every)."""
    out = root.table("output", {})
    every = out.integer("every", 10, low=1)
    checkpoint_every = out.integer("checkpoint_every", 0, low=0,
                                   allowed="an integer >= 0 (0: only at the end and on Ctrl-C)")
    out.finish()
    return every, checkpoint_every


def parse_time(root: Table, model: str):
    """[time]: (dt, steps, t_end, iterations, the table), the table left open for the
    model's own keys; an SPH dt of 'cfl' (the default) is 0.0."""
    t = root.table("time")
    if model == "dem":
        dt = t.number("dt", low=0.0, high=1.0, low_open=True,
                      allowed="a number in (0, 1] (the sample's 0.5)")
    else:
        dt_value = t.data.get("dt", "cfl")
        if dt_value == "cfl":
            t.used.add("dt")
            dt = 0.0
        else:
            dt = t.number("dt", low=0.0, low_open=True,
                          allowed="'cfl' (variable, the CFL rule) or a fixed step > 0 in s")
    steps = t.integer("steps", 0, low=0, allowed="an integer >= 0 (0: run to end_time)")
    t_end = t.number("end_time", 0.0, low=0.0)
    if steps == 0 and t_end == 0.0:
        raise t.error("steps", "neither steps nor end_time given",
                      "steps >= 1 or end_time > 0 (the default run length)")
    iterations = t.integer("iterations", 1, low=1, high=1000) if model == "dem" else 1
    return dt, steps, t_end, iterations, t
