"""The DEM system at the edges of its inputs, on both backends (``backend``); the GPU's
own cases (against the reference, 2^24 particles, the memory refusal) are in
tests/gpu/test_extremes_gpu.py."""
import numpy as np
import pytest

from particles import ParticleSystem

F = np.float32


def run(ps, steps=5, dt=0.5):
    for _ in range(steps):
        ps.update(dt)
    pos, vel = ps.get_array("position"), ps.get_array("velocity")
    assert np.isfinite(pos).all() and np.isfinite(vel).all()
    r = ps.get_particle_radius()
    assert (np.abs(pos[:, :3]) <= F(1.0) - F(r)).all()  # the walls hold every particle
    return pos, vel


@pytest.mark.parametrize("n", [1, 2, 17])
def test_tiny_counts_and_a_count_that_is_not_a_cube(backend, n):
    ps = ParticleSystem(n, 64, backend=backend)
    ps.reset("grid")
    pos, _ = run(ps)
    assert pos.shape == (n, 4)


def test_zero_particles_is_refused_with_the_allowed_range():
    with pytest.raises(ValueError, match=r"num_particles must be in \[1, "):
        ParticleSystem(0, 64, backend="numpy")


def test_every_particle_in_one_cell_and_on_one_point(backend):
    ps = ParticleSystem(300, 64, backend=backend)
    ps.set_array("position", np.tile([0.01, 0.01, 0.01, 1.0], (300, 1)).astype(F))
    ps.update(0.0)
    assert ps.dump_grid() == 300
    run(ps, steps=3)  # coincident centres give no force: no NaN


def test_particles_exactly_on_cell_faces_and_on_the_walls(backend):
    r = 1.0 / 64.0
    faces = np.arange(-1 + 2 * r, 1, 8 * r)  # every fourth cell face, exactly representable
    walls = [-1 + r, 1 - r]
    pts = [(x, y, z, 1.0) for x in faces[::3] for y in walls for z in faces[::5]]
    ps = ParticleSystem(len(pts), 64, backend=backend)
    ps.set_array("position", np.array(pts, dtype=F))
    run(ps, steps=3)


def test_positions_outside_the_world_are_clamped_not_lost(backend):
    ps = ParticleSystem(4, 64, backend=backend)
    far = np.array([[5, 0, 0, 1], [-7, 3, 0, 1], [0, 0, 1e30, 1], [-1e30, -1e30, 2, 1]], dtype=F)
    ps.set_array("position", far)
    pos, _ = run(ps, steps=1)
    assert (np.abs(pos[:, :3]) <= 1).all()


def test_large_speeds_stay_finite_and_inside(backend):
    ps = ParticleSystem(512, 64, backend=backend)
    ps.reset("random")
    ps.set_array("velocity", np.tile([1e3, -1e3, 1e3, 0], (512, 1)).astype(F))
    run(ps, steps=3)


@pytest.mark.parametrize("side", [3, 48, 100])
def test_grid_sides_that_are_not_powers_of_two_are_refused(side):
    with pytest.raises(ValueError, match="power of two"):
        ParticleSystem(8, side, backend="numpy")


# -- refusals: the type, and a message naming the argument, the value and what is allowed --
def _refusals():
    from particles.backends import make_backend
    from particles.models import sph
    from particles.scene import cases
    ps = lambda **kw: ParticleSystem(**{"num_particles": 8, "grid_size": 64,  # noqa: E731
                                        "backend": "numpy", **kw})
    small = ParticleSystem(8, 64, backend="numpy")
    return {
        "zero particles": (lambda: ps(num_particles=0), ValueError,
                           ["num_particles", "0", "[1, "]),
        "particles as text": (lambda: ps(num_particles="8"), TypeError,
                              ["num_particles", "'8'", "integer"]),
        "grid not a power of two": (lambda: ps(grid_size=48), ValueError,
                                    ["grid_size.x", "48", "power of two"]),
        "radius zero": (lambda: ps(particle_radius=0.0), ValueError,
                        ["particle_radius", "0.0", "> 0"]),
        "unknown backend": (lambda: make_backend("gpu"), ValueError,
                            ["backend", "'gpu'", "'auto', 'cuda', 'numpy'"]),
        "backend not text": (lambda: make_backend(3), TypeError, ["backend", "int", "string"]),
        "set_array NaN": (lambda: small.set_array("position", np.full((1, 4), np.nan)),
                          ValueError, ["set_array('position')", "nan", "finite"]),
        "set_array Inf": (lambda: small.set_array("velocity", np.array([[0, np.inf, 0, 0]])),
                          ValueError, ["set_array('velocity')", "inf", "finite"]),
        "set_array shape": (lambda: small.set_array("position", np.zeros((2, 3), F)),
                            ValueError, ["set_array('position')", "(2, 3)", "(k, 4)"]),
        "set_array dtype": (lambda: small.set_array("position", np.zeros((1, 4), np.complex64)),
                            TypeError, ["set_array('position')", "complex64", "real numbers"]),
        "set_array name": (lambda: small.set_array("colour", np.zeros((1, 4), F)), ValueError,
                           ["array name", "'colour'", "'position', 'velocity'"]),
        "resolution": (lambda: cases.hydrostatic(3), ValueError, ["resolution", "3", "[4, 2000]"]),
        "resolution type": (lambda: cases.dambreak(20.0), TypeError,
                            ["resolution", "20.0", "integer"]),
        "SPH kernel": (lambda: sph.check_scene(cases.hydrostatic(6).replace(kernel="gauss")),
                       ValueError, ["kernel", "'gauss'", "'lucy', 'cubic', 'wendland'"]),
        "SPH precision": (lambda: sph.check_scene(cases.hydrostatic(6).replace(
            precision="float16")), ValueError, ["precision", "'float16'",
                                                "'float32', 'mixed', 'float64'"]),
        "quality": (lambda: sph.apply_quality(cases.hydrostatic(6), "best"), ValueError,
                    ["quality", "'best'", "'fast', 'balanced', 'accurate'"]),
        "cfl": (lambda: sph.check_scene(cases.hydrostatic(6).replace(cfl=0.9)), ValueError,
                ["cfl", "0.9", "(0, 0.5]"]),
        "model flag": (lambda: make_backend("numpy", {"PARTICLES_SPH_ACCUM64": 2}), ValueError,
                       ["PARTICLES_SPH_ACCUM64", "2", "(0, 1)"]),
    }


REFUSALS = sorted(_refusals())


@pytest.mark.parametrize("case", REFUSALS)
def test_every_refusal_names_the_argument_the_value_and_what_is_allowed(case):
    call, error, words = _refusals()[case]
    with pytest.raises(error) as info:
        call()
    assert type(info.value) is error or issubclass(type(info.value), error)
    for w in words:
        assert w in str(info.value), (w, str(info.value))


@pytest.mark.parametrize("argv, words", [
    (["bench", "-n", "0"], ["-n", "'0'", ">= 1"]),
    (["bench", "--grid", "48", "-i", "1"], ["grid_size.x", "48", "power of two"]),
    (["validate", "hydrostatic", "--resolution", "3"], ["--resolution", "3", "[4, 2000]"]),
    (["validate", "dambreak", "--dt", "10"], ["fixed_dt", "above the stable limit",
                                              "--allow-unstable-dt"]),
    (["validate", "dambreak", "--allow-unstable-dt"], ["--allow-unstable-dt", "give --dt"]),
    (["run", "no-such-scene"], ["no-such-scene"]),
])
def test_the_command_turns_a_refusal_into_one_line_and_status_2(argv, words):
    import subprocess
    import sys
    result = subprocess.run([sys.executable, "-m", "particles", *argv, "--backend", "numpy"]
                            if argv[0] != "run" else [sys.executable, "-m", "particles", *argv],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    err = result.stderr.strip()
    assert err.count("\n") == 0, err
    for w in words:
        assert w in err, (w, err)
