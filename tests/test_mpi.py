"""A scene decomposed over MPI processes gives the one-process bits.

``mpiexec -n 2, 3, 4 particles run`` of a small DEM scene and a small dam break for 200
steps, against the same run on one process: the final checkpoints (every state array,
the clock, the parameters) byte for byte, so particle count and masses too; the frames'
pieces hold every particle once and particles move between processes on the way; a
checkpoint of 1, 2 or 3 processes restarts on another count with the same bits. Then
the bad inputs: one line each, exit status 2. Skips when mpi4py or mpiexec is missing.
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from particles.decomposition import Slabs, balanced_bounds, halo_depth
from particles.output import read_pvd
from particles.scene import load_scene
from tests.helpers.mpi import (
    assert_one_error_line,
    assert_same_bits,
    checkpoint_arrays,
    mpiexec_or_skip,
    run_particles,
    small_scene_files,
)

STEPS = 200


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    """The small scenes and their one-process runs (frames and checkpoints every 100)."""
    folder = tmp_path_factory.mktemp("mpi")
    scenes = small_scene_files(folder)
    one = {}
    for kind, path in scenes.items():  # a process of its own, as the command runs
        out = folder / f"{kind}_one"
        done = run_particles(0, ["run", str(path), "--steps", str(STEPS), "--every", "100",
                                 "--checkpoint-every", "100", "--backend", "numpy", "--out",
                                 str(out)], folder)
        assert done.returncode == 0, done.stderr
        one[kind] = out
    return folder, scenes, one


def _pieces(pvtu: Path) -> list[dict]:
    """Each piece of a .pvtu frame: its particle ids (read with output.read_vtu)."""
    from particles.output import read_vtu
    root = ET.parse(pvtu).getroot()
    assert root.get("type") == "PUnstructuredGrid"
    names = [p.get("Source") for p in root.iter("Piece")]
    declared = {a.get("Name") for a in root.find("./PUnstructuredGrid/PPointData")}
    out = []
    for name in names:
        _, point_data, _ = read_vtu(pvtu.parent / name)
        assert set(point_data) == declared
        out.append(np.asarray(point_data["id"]).reshape(-1))
    return out


@pytest.mark.parametrize("ranks", [2, 3, 4])
@pytest.mark.parametrize("kind", ["dem", "sph"])
def test_decomposed_run_has_the_one_process_bits(cases, kind, ranks):
    folder, scenes, one = cases
    out = folder / f"{kind}_{ranks}"
    done = run_particles(ranks, ["run", str(scenes[kind]), "--steps", str(STEPS), "--every",
                                 "100", "--backend", "numpy", "--out", str(out), "-v"],
                        folder)
    assert done.returncode == 0, done.stderr
    assert f"{ranks} MPI processes" in done.stderr
    assert done.stderr.count("done:") == 1  # the log comes from process 0 alone
    name = f"checkpoint_{STEPS:08d}.npz"
    single, multi = checkpoint_arrays(one[kind] / name), checkpoint_arrays(out / name)
    assert_same_bits(single, multi, f"{kind} on {ranks} processes")
    n = int(single["num_particles"])
    assert len(multi["position"]) == n
    # the frames: one piece per process, every particle in exactly one
    first, last = _pieces(out / "frame_00000.pvtu"), _pieces(out / "frame_00002.pvtu")
    assert len(first) == len(last) == ranks
    for pieces in (first, last):
        assert np.array_equal(np.sort(np.concatenate(pieces)), np.arange(n))
    moves = re.search(r"decomposition: (\d+) particle moves between processes, (\d+) "
                      r"rebalances", done.stderr)
    assert moves and int(moves.group(1)) > 0, done.stderr  # migration did happen
    if kind == "dem":  # the thrown block drags the balance along: the slabs moved
        assert int(moves.group(2)) > 0, done.stderr
    assert (one[kind] / "diagnostics.csv").read_text() == (out / "diagnostics.csv").read_text()


@pytest.mark.parametrize("kind", ["dem", "sph"])
def test_vtk_reads_a_decomposed_frame_as_one_with_its_time(cases, kind):
    """ParaView's own reader (vtkXMLPUnstructuredGridReader) opens the .pvtu over the
    pieces: every particle once, the frame's time and the model in its field data."""
    vtk = pytest.importorskip("vtk", reason="VTK's reader: pip install -e '.[vtk]'")
    from vtk.util.numpy_support import vtk_to_numpy
    folder, scenes, one = cases
    out = folder / f"{kind}_vtk"
    done = run_particles(2, ["run", str(scenes[kind]), "--steps", "20", "--every", "10",
                             "--backend", "numpy", "--out", str(out)], folder)
    assert done.returncode == 0, done.stderr
    reader = vtk.vtkXMLPUnstructuredGridReader()
    reader.SetFileName(str(out / "frame_00001.pvtu"))
    reader.Update()
    grid = reader.GetOutput()
    n = int(checkpoint_arrays(one[kind] / f"checkpoint_{STEPS:08d}.npz")["num_particles"])
    assert grid.GetNumberOfPoints() == n
    ids = vtk_to_numpy(grid.GetPointData().GetArray("id"))
    assert np.array_equal(np.sort(ids), np.arange(n))
    fields = grid.GetFieldData()
    times = [t for t, _ in read_pvd(out / f"{load_scene(str(scenes[kind])).name}.pvd")]
    assert vtk_to_numpy(fields.GetArray("TimeValue"))[0] == times[1] > 0
    assert fields.GetAbstractArray("model").GetValue(0) == kind.upper()


@pytest.mark.parametrize("first,then", [(2, 3), (2, 1), (1, 3), (3, 2)])
@pytest.mark.parametrize("kind", ["dem", "sph"])
def test_a_checkpoint_restarts_on_any_count_of_processes(cases, kind, first, then):
    """A checkpoint is one file in the one-process format (a decomposed run's gathered on
    process 0, in global-id order), so a run of ``first`` processes stopped at step 100
    continues on ``then`` with the bits of the run never stopped."""
    folder, scenes, one = cases
    out = folder / f"{kind}_restart_{first}_{then}"
    common = ["run", str(scenes[kind]), "--every", "100", "--backend", "numpy", "--out",
              str(out)]
    ranks = {1: 0, 2: 2, 3: 3}  # one process: the command without mpiexec
    done = run_particles(ranks[first], common + ["--steps", "100"], folder)
    assert done.returncode == 0, done.stderr
    checkpoint = out / "checkpoint_00000100.npz"
    assert_same_bits(checkpoint_arrays(one[kind] / checkpoint.name),
                     checkpoint_arrays(checkpoint), f"{kind}: the checkpoint of {first}")
    done = run_particles(ranks[then], common + ["--steps", str(STEPS), "--restart",
                                                str(checkpoint)], folder)
    assert done.returncode == 0, done.stderr
    name = f"checkpoint_{STEPS:08d}.npz"
    assert_same_bits(checkpoint_arrays(one[kind] / name), checkpoint_arrays(out / name),
                     f"{kind}: {first} processes, then {then} from the checkpoint")
    suffix = {1: "vtu", 2: "pvtu", 3: "pvtu"}
    pvd = ET.parse(out / f"{load_scene(str(scenes[kind])).name}.pvd").getroot()
    assert [d.get("file") for d in pvd.iter("DataSet")] == \
        [f"frame_{k:05d}.{suffix[first]}" for k in range(2)] + [f"frame_00002.{suffix[then]}"]
    if then > 1:
        assert len(_pieces(out / "frame_00002.pvtu")) == then


# -- bad input: one line, exit status 2 --------------------------------------------------

def _tiny_scene(folder: Path) -> Path:
    """A DEM scene on a grid of 2 cells per side (8 particles)."""
    from particles.scene.loader import builtin_text
    text = builtin_text("default")
    for old, new in (("count = 16384", "count = 8"), ("grid_size = 64", "grid_size = 2"),
                     ("particle_radius = 0.015625 ", "particle_radius = 0.5 ")):
        text = text.replace(old, new)
    path = folder / "tiny.toml"
    path.write_text(text)
    return path


def test_more_processes_than_cells_is_refused(tmp_path):
    scene = _tiny_scene(tmp_path)
    done = run_particles(3, ["run", str(scene), "--steps", "1", "--backend", "numpy",
                             "--out", str(tmp_path / "o")], tmp_path)
    assert_one_error_line(done, "3 processes for a grid of 2 cells", "at most 2")


def test_a_process_without_a_gpu_is_refused(tmp_path):
    from particles.backends import cuda_status
    if cuda_status()[0]:
        pytest.skip("this machine has a GPU: every process finds one")
    scene = _tiny_scene(tmp_path)
    done = run_particles(2, ["run", str(scene), "--steps", "1", "--backend", "cuda",
                             "--out", str(tmp_path / "o")], tmp_path)
    assert_one_error_line(done, "process 0", "no usable GPU for --backend cuda", "--backend numpy")


def test_a_launcher_without_mpi4py_is_refused(tmp_path):
    mpiexec_or_skip()
    fake = tmp_path / "fake" / "mpi4py"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text('raise ImportError("no MPI library found")\n')
    scene = _tiny_scene(tmp_path)
    done = run_particles(2, ["run", str(scene), "--steps", "1", "--backend", "numpy",
                             "--out", str(tmp_path / "o")], tmp_path,
                         extra_env={"PYTHONPATH": f"{fake.parent}:{Path.cwd()}"})
    assert_one_error_line(done, "mpi4py is not usable", "no MPI library found")


def test_validate_stays_on_one_process(tmp_path):
    done = run_particles(2, ["validate", "thesis", "--backend", "numpy"], tmp_path)
    assert_one_error_line(done, "validate runs on one process")


# -- the geometry, without MPI ---------------------------------------------------------

def test_halo_depth_follows_the_stages():
    assert halo_depth((False,)) == 2  # one stencil, and a cell for rounding
    assert halo_depth((True,)) == 4  # DEM: collide on the moved positions
    assert halo_depth((False,) * 2 + (True,) * 2) == 2 + 6 + 1  # symplectic with walls
    with pytest.raises(ValueError):
        halo_depth(())


def test_balanced_bounds_split_counts_and_keep_a_cell_each():
    counts = np.array([0, 0, 10, 10, 10, 10, 0, 0])
    assert balanced_bounds(counts, 2).tolist() == [0, 4, 8]
    assert balanced_bounds(counts, 4).tolist() == [0, 3, 4, 5, 8]
    assert balanced_bounds(np.zeros(4, int), 4).tolist() == [0, 1, 2, 3, 4]
    lopsided = np.array([100, 0, 0, 0])
    assert balanced_bounds(lopsided, 3).tolist() == [0, 1, 2, 4]


def test_slabs_owner_and_distance_across_a_periodic_seam():
    slabs = Slabs(np.zeros(3), np.ones(3), (4, 4, 16), (True, True, True), 4)
    assert slabs.axis == 2 and slabs.bounds.tolist() == [0, 4, 8, 12, 16]
    cells = np.arange(16)
    assert slabs.owner(np, cells).tolist() == [0] * 4 + [1] * 4 + [2] * 4 + [3] * 4
    # slab 0 holds cells 0..3: cell 15 is one cell away across the seam, cell 8 five
    d = slabs.distance(np, cells, 0)
    assert d[15] == 1 and d[8] == 5 and d[4] == 1 and d[:4].tolist() == [0] * 4
    pos = np.array([[0.0, 0.0, -0.5, 1.0], [0.0, 0.0, 16.5, 1.0]])
    assert slabs.cell_of(np, pos).tolist() == [15, 0]
    flat = Slabs(np.zeros(3), np.ones(3), (8, 4, 4), (False, False, False), 2)
    assert flat.axis == 0
    assert flat.cell_of(np, np.array([[-3.0, 0, 0, 1], [99.0, 0, 0, 1]])).tolist() == [0, 7]
    assert flat.distance(np, np.arange(8), 1).tolist() == [4, 3, 2, 1, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="at most 8"):
        Slabs(np.zeros(3), np.ones(3), (8, 4, 4), (False,) * 3, 9)


def test_bench_decomposes_and_names_the_processes(tmp_path):
    done = run_particles(2, ["bench", "-n", "512", "--grid", "16", "--radius", "0.0625", "-i",
                             "3", "--backend", "numpy"], tmp_path)
    assert done.returncode == 0, done.stderr
    line = [x for x in done.stdout.splitlines() if x.startswith("particles, Throughput")]
    assert len(line) == 1 and "Size = 512 particles, NumDevsUsed = 2" in line[0]
    assert re.search(r"exchange: [\d.]+ ms of [\d.]+ ms per step", done.stdout)


def test_rows_pack_and_unpack_every_array_bit_for_bit():
    from particles.transport import pack, row_layout, row_width, unpack
    rng = np.random.default_rng(7)
    arrays = {"position": rng.random((5, 4), dtype=np.float32),
              "density": rng.random(5),  # float64
              "ptype": np.array([0, 1, 0, 1, 1], dtype=np.uint32),
              "id": np.array([9, 3, 4, 0, 7], dtype=np.int64)}
    arrays["position"][2, 1] = np.nan  # a NaN's bits travel as they are
    layout = row_layout(arrays)
    rows = pack(np, arrays, layout)
    assert rows.shape == (5, row_width(layout)) == (5, 16 + 8 + 4 + 8)
    back = unpack(np, rows[[4, 0]], layout)
    for k, v in arrays.items():
        assert back[k].dtype == v.dtype and back[k].tobytes() == v[[4, 0]].tobytes()
    empty = pack(np, {k: v[:0] for k, v in arrays.items()}, layout)
    assert empty.shape == (0, rows.shape[1])
    assert all(v.shape[0] == 0 for v in unpack(np, empty, layout).values())


def test_merge_order_interleaves_two_sets_in_id_order():
    from particles.distributed import merge_order
    # the first 5 entries are the owned set (id order), of which 1, 2, 4 stay; 3 came
    ids = np.array([1, 3, 4, 6, 10, 7, 0, 5])
    order = merge_order(np, ids, np.array([0, 2, 3, 4]), 5)
    assert ids[order].tolist() == [0, 1, 4, 5, 6, 7, 10]
    assert merge_order(np, ids, np.zeros(0, dtype=np.int64), 5).tolist() == [6, 7, 5]
    assert merge_order(np, ids[:5], np.arange(5), 5).tolist() == list(range(5))


def test_exchange_buffers_grow_by_a_margin_and_keep_what_they_hold():
    from particles.distributed import ExchangeBuffers
    from particles.grid import GROWTH
    layout = [("id", np.dtype(np.int64), ()), ("position", np.dtype(np.float32), (4,))]
    buffers = ExchangeBuffers(np, layout)
    own = buffers.rows("own", 100)
    own["id"][:] = np.arange(100)
    held = [id(b) for b in buffers.held()]
    for count in (90, 100, 100 + int(100 * GROWTH)):  # within the capacity: the same arrays
        rows = buffers.rows("own", count)
        assert rows["position"].shape == (count, 4) and rows["id"].base is not None
        assert [id(b) for b in buffers.held()] == held and buffers.allocations == 1
    grown = buffers.rows("own", 200, keep=100)  # beyond it: a new store, the first rows kept
    assert buffers.allocations == 2 and grown["id"][:100].tolist() == list(range(100))
    assert len(buffers.held()[0]) == 200 + int(200 * GROWTH)
    flat = buffers.bytes("send", 1000)
    assert flat.dtype == np.uint8 and buffers.bytes("send", 1200) is flat
    assert buffers.bytes("send", 2000) is not flat and buffers.allocations == 4


def test_blocks_pack_into_aligned_chunks_and_read_back_as_views():
    from particles.transport import (
        CHUNK_ALIGN,
        blocks_of,
        chunk_offsets,
        pack_blocks,
        row_layout,
        row_width,
    )
    rng = np.random.default_rng(5)
    arrays = {"position": rng.random((7, 4), dtype=np.float32), "density": rng.random(7),
              "ptype": rng.integers(0, 2, 7).astype(np.uint32),
              "rho": rng.random(7, dtype=np.float32), "id": np.arange(7, dtype=np.int64)}
    layout = row_layout(arrays)
    assert [np.dtype(d).itemsize for _, d, _ in layout] == [8, 8, 4, 4, 4]  # widest first
    width = row_width(layout)
    picks = [np.array([6, 0, 3]), np.array([], dtype=np.int64), np.array([1])]
    starts, total = chunk_offsets([len(p) for p in picks], width)
    assert all(s % CHUNK_ALIGN == 0 for s in starts) and total >= 4 * width
    flat = np.full(total, 0xEE, dtype=np.uint8)
    for at, pick in zip(starts, picks):
        pack_blocks(np, flat[at:], arrays, layout, pick)
    for at, pick in zip(starts, picks):
        back = blocks_of(flat[at:], len(pick), layout)
        for k, v in arrays.items():
            assert back[k].base is not None and back[k].tobytes() == v[pick].tobytes(), k
            assert back[k].ctypes.data % back[k].dtype.itemsize == 0, k  # aligned views


def test_each_process_builds_and_holds_its_share_alone(tmp_path):
    """4 processes, the sample's random start of 4096 particles on its 64^3 grid: each
    builds the 1024 ids of its share and no model ever holds the whole set (about N/P
    owned plus the halo, in buffers of a capacity that stop growing after the first
    steps: the model's and the exchange's alike), each hashes into a window of the global
    grid, and the bits after 19 steps (before the first rebalance) are the one-process
    ones."""
    import json
    import subprocess
    import sys

    from tests.helpers.mpi import ROOT, environment
    n, ranks = 4096, 4
    done = subprocess.run([mpiexec_or_skip(), "-n", str(ranks), sys.executable,
                           str(ROOT / "tests" / "helpers" / "mpi_held.py"), "random", str(n),
                           "19"], cwd=tmp_path, env=environment(), capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    reports = sorted((json.loads(line) for line in done.stdout.splitlines() if line.strip()),
                     key=lambda r: r["rank"])
    assert [r["rank"] for r in reports] == list(range(ranks))
    for r in reports:
        assert r["first_grid_particles"] == n // ranks, r  # its share, built alone
        assert r["most_grid_particles"] <= 2 * n // ranks, r  # owned + halo, never all
        assert r["grids_built_after_two_steps"] == 0, r  # the buffers are reused
        assert r["exchange_allocations_after_two_steps"] == 0, r  # and the exchange's
        assert r["exchange_buffers_kept"] is True, r
        assert r["grid_cells"] < r["global_cells"], r  # a window, not the global grid
        assert r["device_bytes"] < 0.6 * reports[0]["one_process_bytes"], r
    assert reports[0]["one_process_grid_cells"] == reports[0]["global_cells"]
    assert reports[0]["same_bits"] is True


def test_a_frame_one_process_cannot_write_stops_every_process(tmp_path):
    """Process 1's piece of the second frame cannot be written (a folder stands in its
    place): every process stops at that frame with process 1's line, exit status 2, no
    process left waiting for the others."""
    scene = small_scene_files(tmp_path)["dem"]
    out = tmp_path / "o"
    (out / "frame_00001" / "piece_0001.vtu").mkdir(parents=True)
    done = run_particles(2, ["run", str(scene), "--steps", "40", "--every", "10",
                             "--backend", "numpy", "--out", str(out)], tmp_path, timeout=120)
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and errors[0] == done.stderr.strip().splitlines()[-1], done.stderr
    assert "process 1: IsADirectoryError" in errors[0] and "piece_0001.vtu" in errors[0]
    assert (out / "frame_00000.pvtu").exists() and not (out / "frame_00001.pvtu").exists()
    assert not list(out.glob("checkpoint_*.npz"))  # stopped there, not at the end


def _box_scene(folder: Path) -> Path:
    """A DEM scene of overlapping blocks: random, a box by count, a box by spacing."""
    path = folder / "boxes.toml"
    path.write_text('[scene]\nname = "boxes"\nmodel = "dem"\n[domain]\nunits = "dimensionless"\n'
                    'grid_size = 16\nparticle_radius = 0.0625\n[time]\ndt = 0.5\nsteps = 10\n'
                    '[[block]]\ntype = "random"\ncount = 700\n'
                    '[[block]]\ntype = "box"\nstart = 100\ncount = 300\n'
                    'min = [-0.9, -0.9, -0.9]\nmax = [0.2, 0.5, 0.1]\n'
                    'velocity = [0.01, 0.0, 0.0]\n'
                    '[[block]]\ntype = "box"\nstart = 450\nspacing = 0.2\n'
                    'min = [0.0, 0.0, 0.0]\nmax = [0.6, 0.6, 0.6]\n')
    return path


@pytest.mark.parametrize("name", ["sphere-drop", "boxes", "dambreak", "thesis-tank",
                                  "taylor-green"])
def test_a_part_of_the_ids_is_built_with_the_whole_scenes_bits(tmp_path, name):
    """What a process of a decomposed run builds: any range of the ids alone, the rows
    (and for DEM the rand() stream after them) those of the whole scene."""
    from particles import rng
    scene = load_scene(str(_box_scene(tmp_path)) if name == "boxes" else name)
    whole = scene.create_model("numpy")
    after = list(rng.stream()._state)
    arrays = whole.particle_arrays()
    n = scene.num_particles
    assert len(arrays["position"]) == n
    fluid = getattr(whole, "particles", None)
    cut = fluid.info["num_fluid"] if fluid is not None else n // 2
    for lo, hi in [(0, 1), (1, n // 3), (n // 3, min(cut + 1, n)), (max(cut - 1, 0), n)]:
        if lo >= hi:
            continue
        rng.srand(5)  # whatever the stream held before, the part leaves the whole's
        part = scene.create_model("numpy", part=(lo, hi))
        assert part.num_particles == hi - lo
        assert part.grid_geometry()[2] == whole.grid_geometry()[2]
        for k, v in part.particle_arrays().items():
            assert v.tobytes() == arrays[k][lo:hi].tobytes(), (name, k, lo, hi)
        if scene.model == "dem":
            assert list(rng.stream()._state) == after
    with pytest.raises(ValueError, match="part must be ids"):
        scene.create_model("numpy", part=(0, n + 1))


def test_a_mapped_checkpoint_read_gives_the_arrays_a_plain_read_gives(tmp_path):
    from particles.simulation import read_checkpoint, write_checkpoint
    rng = np.random.default_rng(3)
    arrays = {"position": rng.random((20000, 4), dtype=np.float32),  # mapped
              "ptype": rng.integers(0, 2, 20000).astype(np.uint32), "steps": np.array(7),
              "scene_name": np.array("dambreak"), "empty": np.zeros((0, 4))}
    path = write_checkpoint(tmp_path / "c.npz", arrays)
    plain, mapped = read_checkpoint(path), read_checkpoint(path, mapped=True)
    assert isinstance(mapped["position"], np.memmap) and str(mapped["scene_name"]) == "dambreak"
    for k, v in plain.items():
        assert mapped[k].dtype == v.dtype and mapped[k].shape == v.shape, k
        assert np.asarray(mapped[k]).tobytes() == v.tobytes(), k
    rows = np.asarray(mapped["position"][100:200])
    assert rows.tobytes() == arrays["position"][100:200].tobytes()
