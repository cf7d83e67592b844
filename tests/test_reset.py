"""reset("grid") / reset("random") / add_sphere give the C++ sample's floats."""
import shutil
import subprocess
import textwrap

import numpy as np
import pytest

from particles import rng
from particles.models.dem import ParticleSystem, grid_cube_side, grid_positions
from particles.rng import CRand

F = np.float32

# The sample's initGrid and CONFIG_RANDOM expressions in C, as compiled on Linux.
C_ORACLE = textwrap.dedent(r"""
    #include <math.h>
    #include <stdio.h>
    #include <stdlib.h>
    #include <string.h>
    static float frand(void) { return rand() / (float)RAND_MAX; }
    static unsigned bits(float f) { unsigned u; memcpy(&u, &f, 4); return u; }
    int main(int argc, char **argv) {
        unsigned n = (unsigned)atoi(argv[1]);
        float r = 1.0f / 64.0f, spacing = r * 2.0f, jitter = r * 0.01f;
        unsigned s = (int)ceilf(powf((float)n, 1.0f / 3.0f));
        srand(1973);
        for (unsigned z = 0; z < s; z++)
            for (unsigned y = 0; y < s; y++)
                for (unsigned x = 0; x < s; x++) {
                    unsigned i = (z * s * s) + (y * s) + x;
                    if (i < n) {
                        float px = (spacing * x) + r - 1.0f + (frand() * 2.0f - 1.0f) * jitter;
                        float py = (spacing * y) + r - 1.0f + (frand() * 2.0f - 1.0f) * jitter;
                        float pz = (spacing * z) + r - 1.0f + (frand() * 2.0f - 1.0f) * jitter;
                        printf("%08x %08x %08x\n", bits(px), bits(py), bits(pz));
                    }
                }
        for (unsigned i = 0; i < 1000; i++) {  /* CONFIG_RANDOM continues the stream */
            float a = frand(), b = frand(), c = frand();
            printf("%08x %08x %08x\n", bits(2 * (a - 0.5f)), bits(2 * (b - 0.5f)), """
    r"""bits(2 * (c - 0.5f)));
        }
        return 0;
    }
""")


def _oracle(tmp_path, n: int) -> np.ndarray:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler for the oracle")
    src = tmp_path / "grid.c"
    src.write_text(C_ORACLE)
    exe = tmp_path / "grid"
    subprocess.run([cc, "-O2", str(src), "-o", str(exe), "-lm"], check=True)
    out = subprocess.run([str(exe), str(n)], check=True, capture_output=True, text=True).stdout
    words = np.array([int(w, 16) for w in out.split()], dtype=np.uint32)
    return words.view(np.float32).reshape(-1, 3)


@pytest.mark.parametrize("n", [16384, 1000, 17, 1])
def test_grid_and_random_equal_the_c_program_bit_for_bit(tmp_path, n):
    expected = _oracle(tmp_path, n)
    ps = ParticleSystem(n, 64, backend="numpy")
    ps.reset("grid")
    pos = ps.get_array("position")
    np.testing.assert_array_equal(pos[:, :3].view(np.uint32), expected[:n].view(np.uint32))
    assert (pos[:, 3] == 1).all()
    assert (ps.get_array("velocity") == 0).all()
    if n == 1000:
        ps.reset("random")  # draws on from where the grid left the stream
        got = ps.get_array("position")[:, :3]
        np.testing.assert_array_equal(got.view(np.uint32), expected[n:n + 1000].view(np.uint32))


def test_grid_matches_the_formula_particle_by_particle():
    """The vectorised reset against the sample's loop, written out one float op at a time."""
    n = 3000
    got = grid_positions(n, 1.0 / 64.0)
    stream = CRand(1973)
    r = F(1.0 / 64.0)
    spacing, jitter = r * F(2.0), r * F(0.01)
    s = grid_cube_side(n)
    assert s == 15
    for i in range(n):
        x, y, z = i % s, (i // s) % s, i // (s * s)
        for axis, k in enumerate((x, y, z)):
            value = ((spacing * F(k)) + r - F(1.0)) + (stream.frand() * F(2.0) - F(1.0)) * jitter
            assert got[i, axis].view(np.uint32) == F(value).view(np.uint32), (i, axis)


def test_cube_side_uses_powf_like_c():
    assert grid_cube_side(16384) == 26
    assert grid_cube_side(1) == 1
    assert grid_cube_side(27) in (3, 4)  # whatever powf gives, as in C; tested exactly above


def test_add_sphere_places_a_jittered_ball():
    ps = ParticleSystem(2000, 64, backend="numpy")
    ps.reset("grid")
    rng.srand(7)
    written = ps.add_sphere(10, (0.1, 0.2, 0.3, 0.0), (0.0, -0.01, 0.0, 0.0), 3, 1.0 / 32.0)
    # lattice points within 3 diameters of the centre: |d| <= 3 spacings
    d = np.array([(x, y, z) for z in range(-3, 4) for y in range(-3, 4) for x in range(-3, 4)])
    assert written == int((np.sqrt((d ** 2).sum(axis=1)) <= 3).sum())
    pos, vel = ps.get_array("position"), ps.get_array("velocity")
    ball = pos[10:10 + written]
    assert np.abs(ball[:, :3].mean(axis=0) - [0.1, 0.2, 0.3]).max() < 1e-3
    assert (ball[:, 3] == 0).all()
    np.testing.assert_array_equal(vel[10:10 + written],
                                  np.tile([0, -0.01, 0, 0], (written, 1)).astype(F))
    assert (vel[:10] == 0).all() and (vel[10 + written:] == 0).all()


def test_add_sphere_stops_at_the_last_particle():
    ps = ParticleSystem(50, 64, backend="numpy")
    assert ps.add_sphere(40, (0, 0, 0, 1), (0, 0, 0, 0), 5, 1.0 / 32.0) == 10


def test_reset_refuses_unknown_config():
    ps = ParticleSystem(8, 64, backend="numpy")
    with pytest.raises(ValueError, match="grid"):
        ps.reset("block")
