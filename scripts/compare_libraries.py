"""What we wrote by hand against the maintained libraries that do the same: the progress
line (tqdm, rich), the VTK writer (meshio, pyevtk), the scene-file validation (pydantic,
msgspec). Speed, messages and code size, measured here; writes docs/LIBRARIES.md.

    python3 scripts/compare_libraries.py --out docs/LIBRARIES.md

The sizes of frames and their write times are docs/FRAMES.md's (scripts/bench_frames.py).
A library that is not installed is reported as such.
"""

import argparse
import datetime
import inspect
import io
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Annotated, Literal

import tomllib

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from particles import output, runner
from particles.scene import dem as dem_reader
from particles.scene import loader, tables
from particles.scene.loader import builtin_text, parse_scene

ROOT = Path(__file__).resolve().parents[1]


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(module: str) -> str | None:
    try:
        from importlib.metadata import version
        __import__(module)
        return version({"vtkmodules": "vtk"}.get(module, module))
    except Exception:
        return None


def _lines(obj) -> int:
    """Lines of code of a function, class or module, without blank lines and comments."""
    src = inspect.getsource(obj)
    return sum(1 for ln in src.splitlines() if ln.strip() and not ln.strip().startswith("#"))


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


# -- the progress line -----------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self):
        return True


STEPS, PARTICLES = 2000, 16384


def _pace(stream):
    """In the run whose log is shown, a step takes a millisecond (2 s in all), so that
    each bar redraws as it would in a run; the timed runs do not wait."""
    if getattr(stream, "paced", False):
        time.sleep(1e-3)


def ours_progress(stream):
    p = runner.Progress(stream, PARTICLES, STEPS, None, 0, 0.0)
    for step in range(1, STEPS + 1):
        _pace(stream)
        p.update(step, 0.5 * step)
    p.update(STEPS, 0.5 * STEPS, force=True)
    p.close()


def tqdm_progress(stream):
    """The nearest tqdm gives: steps, rate, time left; particles/s and t in the postfix."""
    from tqdm import tqdm
    with tqdm(total=STEPS, file=stream, unit="step", mininterval=0.1, ncols=100) as bar:
        for step in range(1, STEPS + 1):
            _pace(stream)
            bar.update(1)
            if step % 100 == 0:
                bar.set_postfix_str(f"t = {0.5 * step:.6g}", refresh=False)


def rich_progress(stream):
    from rich.console import Console
    from rich.progress import Progress
    console = Console(file=stream, width=100, force_terminal=isinstance(stream, _Tty))
    with Progress(console=console) as bar:
        task = bar.add_task("run", total=STEPS)
        for _ in range(STEPS):
            _pace(stream)
            bar.update(task, advance=1)


def progress_rows(repeat: int):
    rows = []
    for label, fn, module in (("ours (runner.Progress)", ours_progress, None),
                              ("tqdm", tqdm_progress, "tqdm"), ("rich", rich_progress, "rich")):
        if module and not _version(module):
            rows.append((label, None))
            continue
        log = io.StringIO()
        log.paced = True
        fn(log)
        text = log.getvalue()
        per_call_us = _median_ms(lambda: fn(io.StringIO()), repeat) * 1e3 / STEPS
        tty_us = _median_ms(lambda: fn(_Tty()), repeat) * 1e3 / STEPS
        last = [s for s in text.replace("\r", "\n").splitlines() if s.strip()]
        rows.append((label, {"us": per_call_us, "tty_us": tty_us, "newlines": text.count("\n"),
                             "redraws": text.count("\r"), "bytes": len(text),
                             "last": last[-1].strip() if last else "(nothing)"}))
    return rows


# -- the scene-file validation -------------------------------------------------------------
BAD_SCENES = [  # (what, change to the default scene's TOML data)
    ("dt out of range", lambda d: d["time"].update(dt=0.0)),
    ("steps of the wrong type", lambda d: d["time"].update(steps="abc")),
    ("a misspelt key", lambda d: d["dem"].update(sprng=0.5)),
    ("an unknown choice", lambda d: d["dem"].update(integrator="rk4")),
    ("a vector of 2", lambda d: d["collider"].update(position=[1.0, 2.0])),
    ("a negative radius", lambda d: d["domain"].update(particle_radius=-1.0)),
    ("a required key missing", lambda d: d["time"].pop("dt")),
]


def _pydantic_schema():
    from pydantic import BaseModel, ConfigDict, Field

    class Strict(BaseModel):
        model_config = ConfigDict(extra="forbid", strict=True)

    class SceneHead(Strict):
        name: str
        description: str = ""
        model: Literal["dem", "sph"]
        seed: int = Field(1973, ge=0, le=2**32 - 1)

    class Domain(Strict):
        units: Literal["dimensionless"] = "dimensionless"
        grid_size: int | list[int] = 64
        particle_radius: float = Field(1 / 64, gt=0, le=1)

    class Time(Strict):
        dt: float = Field(gt=0, le=1)
        steps: int = Field(0, ge=0)
        end_time: float = Field(0.0, ge=0)
        iterations: int = Field(1, ge=1, le=1000)

    class BlockT(Strict):
        type: Literal["grid", "random", "box", "sphere"]
        count: int = Field(ge=1)

    class Dem(Strict):
        spring: float = Field(0.5, ge=0)
        damping: float = Field(0.02, ge=0)
        shear: float = Field(0.1, ge=0)
        attraction: float = Field(0.0, ge=0)
        global_damping: float = Field(1.0, ge=0, le=1)
        gravity: Annotated[list[float], Field(min_length=3, max_length=3)] = [0, -3e-4, 0]
        integrator: Literal["euler"] = "euler"
        precision: Literal["float32"] = "float32"

    class Walls(Strict):
        type: Literal["box"] = "box"
        boundary_damping: float = Field(-0.5, ge=-1, le=0)

    class Collider(Strict):
        enabled: bool = True
        position: Annotated[list[float], Field(min_length=3, max_length=3)] = [-1.2, -0.8, 0.8]
        radius: float = Field(0.2, gt=0)

    class Output(Strict):
        every: int = Field(10, ge=1)
        checkpoint_every: int = Field(0, ge=0)

    class DemScene(Strict):
        scene: SceneHead
        domain: Domain
        time: Time
        block: list[BlockT]
        dem: Dem = Dem()
        walls: Walls = Walls()
        collider: Collider = Collider()
        output: Output = Output()

    return DemScene, [SceneHead, Domain, Time, BlockT, Dem, Walls, Collider, Output, DemScene]


def _msgspec_schema():
    import msgspec
    from msgspec import Meta

    class S(msgspec.Struct, forbid_unknown_fields=True):
        pass

    class SceneHead(S):
        name: str
        model: Literal["dem", "sph"]
        description: str = ""
        seed: Annotated[int, Meta(ge=0, le=2**32 - 1)] = 1973

    class Domain(S):
        units: Literal["dimensionless"] = "dimensionless"
        grid_size: int | list[int] = 64
        particle_radius: Annotated[float, Meta(gt=0, le=1)] = 1 / 64

    class Time(S):
        dt: Annotated[float, Meta(gt=0, le=1)]
        steps: Annotated[int, Meta(ge=0)] = 0
        end_time: Annotated[float, Meta(ge=0)] = 0.0
        iterations: Annotated[int, Meta(ge=1, le=1000)] = 1

    class BlockT(S):
        type: Literal["grid", "random", "box", "sphere"]
        count: Annotated[int, Meta(ge=1)]

    Vec3 = Annotated[list[float], Meta(min_length=3, max_length=3)]

    class Dem(S):
        spring: Annotated[float, Meta(ge=0)] = 0.5
        damping: Annotated[float, Meta(ge=0)] = 0.02
        shear: Annotated[float, Meta(ge=0)] = 0.1
        attraction: Annotated[float, Meta(ge=0)] = 0.0
        global_damping: Annotated[float, Meta(ge=0, le=1)] = 1.0
        gravity: Vec3 = msgspec.field(default_factory=lambda: [0.0, -3e-4, 0.0])
        integrator: Literal["euler"] = "euler"
        precision: Literal["float32"] = "float32"

    class Walls(S):
        type: Literal["box"] = "box"
        boundary_damping: Annotated[float, Meta(ge=-1, le=0)] = -0.5

    class Collider(S):
        enabled: bool = True
        position: Vec3 = msgspec.field(default_factory=lambda: [-1.2, -0.8, 0.8])
        radius: Annotated[float, Meta(gt=0)] = 0.2

    class Output(S):
        every: Annotated[int, Meta(ge=1)] = 10
        checkpoint_every: Annotated[int, Meta(ge=0)] = 0

    class DemScene(S):
        scene: SceneHead
        domain: Domain
        time: Time
        block: list[BlockT]
        dem: Dem = msgspec.field(default_factory=Dem)
        walls: Walls = msgspec.field(default_factory=Walls)
        collider: Collider = msgspec.field(default_factory=Collider)
        output: Output = msgspec.field(default_factory=Output)

    return DemScene, [SceneHead, Domain, Time, BlockT, Dem, Walls, Collider, Output, DemScene]


def _to_toml(data: dict) -> str:
    """The few TOML shapes of a scene file (tables, one array of tables, scalars, arrays)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)
    out = []
    for name, table in data.items():
        for entry in table if isinstance(table, list) else [table]:
            out.append(f"[[{name}]]" if isinstance(table, list) else f"[{name}]")
            out += [f"{k} = {value(v)}" for k, v in entry.items()]
    return "\n".join(out) + "\n"


def validation_rows(repeat: int):
    import copy
    text = builtin_text("default")
    base = tomllib.loads(text)
    schemas = {}
    if _version("pydantic"):
        schemas["pydantic"] = _pydantic_schema()
    if _version("msgspec"):
        schemas["msgspec"] = _msgspec_schema()

    def validate(lib, data):
        model = schemas[lib][0]
        if lib == "pydantic":
            return model.model_validate(data)
        import msgspec
        return msgspec.convert(data, type=model)

    messages = []
    for what, change in BAD_SCENES:
        data = copy.deepcopy(base)
        change(data)
        row = {"what": what}
        try:
            parse_scene(_to_toml(data), "scene.toml")
            row["ours"] = "(accepted)"
        except tables.SceneError as exc:
            row["ours"] = str(exc)
        for lib in schemas:
            try:
                validate(lib, data)
                row[lib] = "(accepted)"
            except Exception as exc:  # each library's own error type
                row[lib] = " ".join(str(exc).split())
        messages.append(row)
    speed = {"ours": _median_ms(lambda: parse_scene(text, "default.toml"), repeat)}
    for lib in schemas:
        speed[lib] = _median_ms(lambda lib=lib: validate(lib, tomllib.loads(text)), repeat)
    size = {"ours": _lines(tables) + _lines(dem_reader.parse_dem)
            + _lines(dem_reader._parse_blocks) + _lines(dem_reader._inside_box)
            + _lines(loader.parse_scene)}
    for lib, (_, classes) in schemas.items():
        size[lib] = sum(_lines(c) for c in classes)
    return messages, speed, size, list(schemas)


# -- the VTK writer ------------------------------------------------------------------------
def writer_rows():
    rows = []
    bad_points, bad_array = np.zeros((3, 2)), {"density": np.zeros(2)}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.vtu"
        cases = {"ours": (lambda p, d: output.write_vtu(path, p, d))}
        if _version("meshio"):
            import meshio
            cases["meshio"] = lambda p, d: meshio.write(
                str(path), meshio.Mesh(p, [("vertex", np.arange(len(p)).reshape(-1, 1))],
                                       point_data=d), file_format="vtu")
        if _version("pyevtk"):
            from pyevtk.hl import pointsToVTK
            cases["pyevtk"] = lambda p, d: pointsToVTK(
                str(path.with_suffix("")), *(np.ascontiguousarray(p[:, k], dtype=np.float64)
                                             for k in range(p.shape[1])), data=d or None)
        for lib, write in cases.items():
            said = []
            for p, d in ((bad_points, {}), (np.zeros((3, 3)), bad_array)):
                try:
                    write(p, d)
                    said.append("(written without complaint)")
                except Exception as exc:
                    said.append(f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:160])
            rows.append((lib, said))
    ours_lines = (_lines(output.write_vtu) + _lines(output._Document) + _lines(output._as_vtk)
                  + _lines(output._payload) + _lines(output._compress)
                  + _lines(output.write_pvd))
    return rows, ours_lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions (5)")
    ap.add_argument("--out", metavar="FILE.md", help="write the page (default: print it)")
    args = ap.parse_args(argv)
    versions = {m: _version(m) for m in ("tqdm", "rich", "meshio", "pyevtk", "pydantic",
                                         "msgspec", "vtkmodules")}
    lines = ["# Hand-written parts against maintained libraries", "",
             f"Measured {datetime.date.today().isoformat()} on {_cpu()} "
             f"({platform.system()}, Python {platform.python_version()}) by", "",
             f"    python3 scripts/compare_libraries.py{' '.join([''] + (argv or sys.argv[1:]))}",
             "", "Libraries: " + ", ".join(f"{m} {v or 'not installed'}"
                                           for m, v in versions.items()) + ".", "",
             "Code size counts lines that are neither blank nor comments.", ""]

    lines += ["## The progress line (particles/runner.py `Progress`)", "",
              f"{STEPS} updates of a {PARTICLES}-particle run, one per step; the cost of one "
              f"update() in a log (not a terminal) and on a terminal, what a log receives "
              f"from a run of 1 ms steps, and its last line.", "",
              "| | µs per update, log | µs per update, terminal | lines in a log | "
              "redraws (\\r) in a log | bytes in a log | last line |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for label, r in progress_rows(args.repeat):
        if r is None:
            lines.append(f"| {label} | not installed | | | | | |")
            continue
        lines.append(f"| {label} | {r['us']:.2f} | {r['tty_us']:.2f} | {r['newlines']} | "
                     f"{r['redraws']} | {r['bytes']} | `{r['last']}` |")
    lines += ["", f"Code size: ours {_lines(runner.Progress)} lines (the class); a tqdm "
              f"equivalent here {_lines(tqdm_progress)} lines, rich {_lines(rich_progress)}.",
              "", PROGRESS_VERDICT, ""]

    rows, ours_lines = writer_rows()
    lines += ["## The VTK writer (particles/output.py)", "",
              "Sizes and write times of each writer and encoding: docs/FRAMES.md. What each "
              "says to two bad inputs: points of shape (3, 2), and a point array of 2 values "
              "for 3 points:", "",
              "| | points (3, 2) | 2 values for 3 points |", "| --- | --- | --- |"]
    for lib, said in rows:
        lines.append(f"| {lib} | {said[0]} | {said[1]} |")
    lines += ["", f"Code size: ours {ours_lines} lines (write_vtu, write_pvd and their "
              "helpers); meshio and pyevtk are one call each, but write less (docs/FRAMES.md).",
              "", WRITER_VERDICT, ""]

    messages, speed, size, libs = validation_rows(args.repeat)
    lines += ["## The scene-file validation (particles/scene/tables.py and the readers)", "",
              "A schema of the DEM scene's tables in each library, as close to ours as it "
              "allows (strict types, unknown keys refused, the same ranges and choices); the "
              "cross-key checks (a block inside the box, grid sides powers of two, the memory "
              "a scene needs) are ours alone and not in these schemas. The default scene with "
              "one fault each:", "",
              "| fault | ours | " + " | ".join(libs) + " |",
              "| --- | --- | " + " | ".join("---" for _ in libs) + " |"]
    for row in messages:
        lines.append(f"| {row['what']} | {row['ours']} | "
                     + " | ".join(row[lib] for lib in libs) + " |")
    lines += ["", "Time to read and check the default scene (TOML parsed each time), ms: "
              + ", ".join(f"{k} {v:.3f}" for k, v in speed.items()) + ".", "",
              "Code size: " + ", ".join(f"{k} {v} lines" for k, v in size.items())
              + " (ours: tables.py, the DEM reader and parse_scene, with the cross-key checks "
                "the schemas lack).", "", VALIDATION_VERDICT, ""]
    page = "\n".join(lines) + "\n"
    if args.out:
        Path(args.out).write_text(page)
        print(f"wrote {args.out}")
    else:
        print(page)
    return 0


PROGRESS_VERDICT = """\
**Kept ours.** Per update all three cost microseconds, nothing beside a step. But the
runner asks the progress line how many steps it may queue before the next redraw
(`steps_until_due`), so that a GPU run reads the clock only when a line is due; neither
library has that. In a log, ours writes one line per tenth of the run; tqdm writes its
redraws as carriage returns into one long line of the log, and rich, off a terminal, writes
only at the end. Ours shows particles per second and the simulated time against the end
time (a run to `--time`, whose steps are not known in advance); tqdm can show the time only
as a postfix."""

WRITER_VERDICT = """\
**Kept ours.** meshio writes inline base64 only (a third larger than ours with the same
zlib) and reads no String arrays; pyevtk writes no compression and splits vectors into
three scalars; neither writes the field data ParaView
uses (`TimeValue`, labels, units). Ours writes VTK's appended raw binary with zlib, the
smallest files that VTK reads without a plugin at the write time of the inline base64 we
had (docs/FRAMES.md), in about a hundred lines, and its messages name the array at fault."""

VALIDATION_VERDICT = """\
**Kept ours.** Speed decides nothing: reading and checking a scene takes about a
millisecond with each (mostly the TOML parse), once per run. Their messages name the key
path and the constraint but neither the file, nor the value in TOML's spelling with what
is allowed in words, nor (for a misspelt key) the keys that are allowed; msgspec stops at the first
fault as we do, pydantic lists them all. A schema is shorter, but the checks that need
several keys (a block inside the domain, the particles' memory, grid sides) would still be
code of ours beside it, and the scene-error tests assert our wording (file, table, key,
value, what is allowed)."""


if __name__ == "__main__":
    sys.exit(main())
