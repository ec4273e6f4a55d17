"""Mesh and particle export: the free-surface mesh is closed, faces out of the water and
lies on the prescribed surface; PLY files read back to what was written."""

import numpy as np
import pytest

from gridwaves.case import load_case
from gridwaves.output.meshes import (EXTRUDED_CELLS, MeshExport, ParticleExport, read_ply, surface_mesh,
                                     vertex_speed, write_ply)  # fmt: skip
from gridwaves.synthetic import PrescribedSolver, solitary_surface, write_run
from tests.conftest import CASES

CELL = 0.05
LEVEL = 0.2123  # between cell centres, so the surface cuts through cells


def flat_water(nx=20, ny=8, nz=10):
    z = (np.arange(nz) + 0.5) * CELL
    return np.broadcast_to(z - LEVEL, (nx, ny, nz)).astype(np.float32)


def edges_shared_twice(tris):
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return np.all(counts == 2)


def enclosed_volume(verts, tris):
    """Signed volume by the divergence theorem: positive when the normals point outwards."""
    a, b, c = (verts[tris[:, k]].astype(float) for k in range(3))
    return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0


def test_flat_water_gives_a_closed_box_facing_out_of_the_water(cpu):
    phi = flat_water()
    verts, tris = surface_mesh(phi, np.zeros(phi.shape, bool), CELL, 3, cpu)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    np.testing.assert_allclose(lo, [0.0, 0.0, 0.0], atol=1e-6)  # closed at the walls and the floor
    np.testing.assert_allclose(hi, [20 * CELL, 8 * CELL, LEVEL], atol=1e-6)
    assert edges_shared_twice(tris)
    # the still surface: one vertex on the level in every column of cell centres
    assert np.count_nonzero(np.abs(verts[:, 2] - LEVEL) < 1e-6) == 20 * 8
    box = 20 * CELL * 8 * CELL * LEVEL
    # marching cubes bevels the box's edges, by less than a right triangle with legs of a cell;
    # a surface a cell off would change the volume by 20 x 8 cells
    edges = 4 * (20 * CELL + 8 * CELL + LEVEL)
    volume = enclosed_volume(verts, tris)
    assert box - edges * CELL**2 / 2 < volume < box


def test_a_2d_slice_is_extruded_into_a_closed_slab(cpu):
    phi = flat_water(ny=1)
    verts, tris = surface_mesh(phi, np.zeros(phi.shape, bool), CELL, 2, cpu)
    np.testing.assert_allclose(verts.min(axis=0), 0.0, atol=1e-6)
    np.testing.assert_allclose(verts.max(axis=0), [20 * CELL, EXTRUDED_CELLS * CELL, LEVEL], atol=1e-6)
    assert edges_shared_twice(tris) and enclosed_volume(verts, tris) > 0


def test_water_ends_at_a_solid_block(cpu):
    phi = flat_water()
    x = (np.arange(20) + 0.5) * CELL
    solid = np.zeros(phi.shape, bool)
    solid[(x > 0.4) & (x < 0.6)] = True  # a wall across the tank, through the surface
    verts, tris = surface_mesh(phi, solid, CELL, 3, cpu)
    assert not np.any((verts[:, 0] > 0.4 + 1e-6) & (verts[:, 0] < 0.6 - 1e-6))
    assert np.any(np.abs(verts[:, 0] - 0.4) < 1e-6) and np.any(np.abs(verts[:, 0] - 0.6) < 1e-6)
    assert edges_shared_twice(tris)


def test_vertex_speed_is_that_of_the_nearest_water_cell():
    speed = np.full((10, 4, 6), np.nan)
    centres = (np.arange(10) + 0.5) * CELL
    speed[:, :, :3] = centres[:, None, None]  # water below z = 3 cells, speed = x
    verts = np.array([[0.26, 0.1, 0.15], [0.26, 0.1, 0.29], [0.49, 0.19, 0.0]])  # on, above, in a corner
    np.testing.assert_allclose(vertex_speed(verts, speed, CELL), [0.275, 0.275, 0.475], atol=1e-7)


def test_ply_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    vertex = {"x": rng.random(7, dtype=np.float32), "y": rng.random(7, dtype=np.float32),
              "z": rng.random(7, dtype=np.float32), "red": rng.integers(0, 255, 7, dtype=np.uint8)}  # fmt: skip
    faces = rng.integers(0, 7, (5, 3)).astype(np.int32)
    write_ply(tmp_path / "a.ply", vertex, faces)
    back, back_faces = read_ply(tmp_path / "a.ply")
    assert list(back) == list(vertex)
    for name in vertex:
        np.testing.assert_array_equal(back[name], vertex[name])
    np.testing.assert_array_equal(back_faces, faces)
    write_ply(tmp_path / "b.ply", vertex)
    assert read_ply(tmp_path / "b.ply")[1] is None
    assert (tmp_path / "a.ply").read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A short prescribed run of the plunging scene with both exports."""
    folder = tmp_path_factory.mktemp("export")
    case = load_case(CASES / "plunging_2d.toml", ["domain.cell_size=0.04", "time.duration=0.1", "time.max_dt=0.01"])
    surface = solitary_surface(0.2, 0.08, 0.2, 1.5, 1.0)
    write_run(folder / "run.nc", case, surface,
              on_frame=[MeshExport(case, folder / "mesh"), ParticleExport(case, folder / "particles")])  # fmt: skip
    return case, folder, surface


def test_one_mesh_per_frame_on_the_prescribed_surface(exported):
    case, folder, surface = exported
    names = sorted(p.name for p in (folder / "mesh").iterdir())
    assert names == ["frame_0000.ply", "frame_0001.ply", "frame_0002.ply"]
    vertex, tris = read_ply(folder / "mesh" / "frame_0002.ply")
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1)
    h = case.spec.domain.cell_size
    # the free surface: vertices off the closing faces at the walls and the floor
    top = (xyz[:, 2] > 0.1) & (xyz[:, 0] > h) & (xyz[:, 0] < 6.0 - h)
    top &= (xyz[:, 1] > 1e-6) & (xyz[:, 1] < EXTRUDED_CELLS * h - 1e-6)
    height = -surface(0.1, xyz[top, 0], 0.0, 0.0)  # the indicator is z - level - eta
    # on the solitary wave of t = 0.1 s, to the accuracy of linear interpolation
    assert top.sum() > 150 and np.max(np.abs(xyz[top, 2] - height)) < 0.1 * h
    assert set(vertex) == {"x", "y", "z", "speed", "red", "green", "blue"} and edges_shared_twice(tris)


def test_particles_are_written_as_the_solver_gave_them(exported):
    case, folder, surface = exported
    solver = PrescribedSolver(case, surface)
    for n, t in enumerate((0.0, 0.05, 0.1)):
        solver.time = t
        given = solver.particles()
        vertex, faces = read_ply(folder / "particles" / f"frame_{n:04d}.ply")
        assert faces is None and len(vertex["x"]) == len(given["position"]) > 0
        np.testing.assert_allclose(np.stack([vertex["x"], vertex["y"], vertex["z"]], 1), given["position"], atol=1e-6)
        np.testing.assert_allclose(vertex["speed"], np.linalg.norm(given["velocity"], axis=1), atol=1e-7)
