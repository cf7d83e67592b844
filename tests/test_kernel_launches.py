"""Every kernel launch in the cuda backend passes what the kernel takes: as many arguments,
each of the kind its parameter is (a device array for a pointer, np.uint32 for an unsigned
int, the module's real for a real), under every flag set the NVRTC tests build.

cupy packs a launch's arguments by their Python types and the kernel reads them by its
own: one missing, an extra one or a float where a double is read gives no error, only a
kernel that reads garbage, and only on a GPU. This reads the launches from the source
(particles/backends/cuda/launches.py and sorters.py) and the parameters from the PTX that
NVRTC builds, so a mismatch fails here, on any machine with libnvrtc.
"""
from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from helpers.nvrtc import entry_parameters, flag_sets, module_ptx, needs_nvrtc

from particles.backends.flags import real_dtype, resolve

pytestmark = needs_nvrtc

CUDA_BACKEND = Path(__file__).resolve().parents[1] / "particles" / "backends" / "cuda"
SOURCES = ("launches.py", "sorters.py")
SCALARS = {"uint32": ".u32", "int32": ".s32", "float32": ".f32", "float64": ".f64"}
REAL = "real"  # the module's real: .f32, or .f64 with PARTICLES_SPH_FLOAT64=1


class Launch(NamedTuple):
    where: str  # file:line (Class.method)
    name: str  # the kernel's name as a regex (an f-string's {..} any word)
    kinds: list[str]  # each argument's PTX type, or REAL


def _kernel_name(node, env) -> str | None:
    """The kernel a call's function names: self.kernel("X"), self._f["X"],
    self.module.get_function("X"), a name bound to one, or self.attr set by an f-string."""
    if isinstance(node, ast.Name):
        return env["kernels"].get(node.id)
    if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute) \
            and node.value.attr == "_f":
        return _string(node.slice, env)
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
            and node.func.attr in ("kernel", "get_function") and len(node.args) == 1:
        return _string(node.args[0], env)
    return None


def _string(node, env) -> str | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return re.escape(node.value)
    if isinstance(node, ast.Attribute) and node.attr in env["attrs"]:
        return env["attrs"][node.attr]
    return None


def _pattern(node) -> str | None:
    """An f-string as a regex (each {..} any run of characters), a string as itself."""
    if isinstance(node, ast.JoinedStr):
        return "".join(re.escape(v.value) if isinstance(v, ast.Constant) else r"\w+"
                       for v in node.values)
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return re.escape(node.value)
    return None


def _kind(node, env) -> str:
    """An argument's kind: a numpy scalar's PTX type, REAL, or ".u64" (a device array)."""
    if isinstance(node, ast.Name) and node.id in env["scalars"]:
        return env["scalars"][node.id]
    if isinstance(node, ast.Call):
        return _constructor(node.func, env) or ".u64"
    return ".u64"


def _constructor(func, env) -> str | None:
    """The kind a scalar constructor makes: np.uint32, np.float64, self.real, or a name
    bound to one (f = np.float64, r = self.real)."""
    if isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name) \
            and func.value.id == "np" and func.attr in SCALARS:
        return SCALARS[func.attr]
    if isinstance(func, ast.Attribute) and func.attr == "real":
        return REAL
    if isinstance(func, ast.Name):
        return env["constructors"].get(func.id)
    return None


def _arguments(node, env) -> list | None:
    """A launch's argument tuple, (a, b) + tail with tail a local tuple included."""
    if isinstance(node, ast.Tuple):
        return list(node.elts)
    if isinstance(node, ast.Name) and node.id in env["tuples"]:
        return env["tuples"][node.id]
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        left, right = _arguments(node.left, env), _arguments(node.right, env)
        return None if left is None or right is None else left + right
    return None


def _bind(target, value, env) -> None:
    """Record what an assignment binds: kernels, scalars, scalar constructors, tuples."""
    if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) \
            and len(target.elts) == len(value.elts):
        for t, v in zip(target.elts, value.elts):
            _bind(t, v, env)
        return
    if isinstance(target, ast.Attribute) and isinstance(target.value, ast.Name) \
            and target.value.id == "self":
        pattern = _pattern(value)
        if pattern is not None:
            env["attrs"][target.attr] = pattern
        return
    if not isinstance(target, ast.Name):
        return
    name = target.id
    for table in ("kernels", "scalars", "constructors", "tuples"):
        env[table].pop(name, None)
    kernel = _kernel_name(value, env)
    if kernel is not None:
        env["kernels"][name] = kernel
    elif isinstance(value, ast.Call) and _constructor(value.func, env):
        env["scalars"][name] = _constructor(value.func, env)
    elif _constructor(value, env):
        env["constructors"][name] = _constructor(value, env)
    elif isinstance(value, ast.Tuple):
        env["tuples"][name] = list(value.elts)


def _launches_in(path: Path) -> list[Launch]:
    tree = ast.parse(path.read_text())
    found = []
    for cls in [n for n in tree.body if isinstance(n, ast.ClassDef)]:
        attrs: dict[str, str] = {}
        methods = [n for n in cls.body if isinstance(n, ast.FunctionDef)]
        def new_env():
            return {"attrs": attrs, "kernels": {}, "scalars": {}, "constructors": {},
                    "tuples": {}}

        for fn in methods:  # the attributes naming kernels (self.pass_kernel = f"...")
            for node in ast.walk(fn):
                if isinstance(node, ast.Assign):
                    for target in node.targets:
                        _bind(target, node.value, new_env())
        for fn in methods:
            env = new_env()
            nodes = sorted((n for n in ast.walk(fn) if isinstance(n, (ast.Assign, ast.Call))),
                           key=lambda n: (n.lineno, n.col_offset))
            for node in nodes:
                if isinstance(node, ast.Assign):
                    for target in node.targets:
                        _bind(target, node.value, env)
                    continue
                where = f"{path.name}:{node.lineno} ({cls.name}.{fn.name})"
                if isinstance(node.func, ast.Attribute) and node.func.attr == "_launch":
                    name, args = _string(node.args[0], env), _arguments(node.args[2], env)
                else:
                    name = _kernel_name(node.func, env)
                    if name is None or len(node.args) != 3:
                        continue
                    args = _arguments(node.args[2], env)
                assert name is not None and args is not None, f"{where}: a launch this test " \
                    f"cannot read; write its kernel and arguments as the others are"
                found.append(Launch(where, name, [_kind(a, env) for a in args]))
    return found


@cache
def _launches() -> tuple[Launch, ...]:
    return tuple(launch for source in SOURCES for launch in _launches_in(CUDA_BACKEND / source))


def test_the_launches_are_read_from_the_source():
    launches = _launches()
    names = {launch.name for launch in launches}
    # the sample's four, a sort, the counting sort, the SPH step and its checks
    for kernel in ("integrateD", "collideD", "radixSortScatterD", "scatterCellsD",
                   "collideSPHD", "sphCheckD", "sphTimeStepD"):
        assert re.escape(kernel) in names, kernel
    assert any(launch.name.startswith("onesweepPass") for launch in launches)
    assert len(launches) >= 40


@pytest.mark.parametrize("defines", flag_sets(), ids=lambda d: "none" if not d else
                         ",".join(f"{k[10:]}={v}" for k, v in sorted(d.items())))
def test_every_launch_matches_its_kernel_s_parameters(defines):
    params = entry_parameters(module_ptx(defines))
    real = ".f64" if real_dtype(resolve(defines or {})) is np.float64 else ".f32"
    checked = 0
    for launch in _launches():
        kernels = [k for k in params if re.fullmatch(launch.name, k)]
        for kernel in kernels:  # none where this flag set leaves the kernel out
            wanted = params[kernel]
            given = [real if kind == REAL else kind for kind in launch.kinds]
            assert given == wanted, (f"{launch.where} launches {kernel} with {given}; "
                                     f"its parameters are {wanted}")
            checked += 1
    assert checked >= 20


def test_a_launch_is_read_with_its_kinds(tmp_path):
    """The reader itself on a launch of each shape: a tuple with a tail, a kernel bound to a
    name, an f-string's kernel, scalars made before the launch."""
    source = '''
class S:
    def __init__(self):
        self.pass_kernel = f"passes{self.items}D"
    def sort(self, a, b, n):
        f, r = np.float64, self.real
        m, items = np.uint32(n), np.uint32(4)
        tail = (m, a[1:], f(2.0))
        step = self.kernel(self.pass_kernel)
        step((1,), (2,), (a, b) + tail)
        self.kernel("histD")((1,), (2,), (a, items, r(1.0), np.int32(3)))
        self._launch("oneD", n, (b, np.float32(1.0)), 64)
        self._f["twoD"]((1,), (2,), (a,), shared_mem=8)
'''
    path = tmp_path / "s.py"
    path.write_text(source)
    launches = {launch.name: launch.kinds for launch in _launches_in(path)}
    assert launches == {r"passes\w+D": [".u64", ".u64", ".u32", ".u64", ".f64"],
                        "histD": [".u64", ".u32", REAL, ".s32"], "oneD": [".u64", ".f32"],
                        "twoD": [".u64"]}
