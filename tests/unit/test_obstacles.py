"""Mesh obstacles: their signed distance from Warp's mesh queries, on the host and in the SPH
wall condition, and clear errors for mesh files that cannot make a solid."""

import numpy as np
import pytest

from gridwaves.case import load_case
from gridwaves.errors import UserError
from gridwaves.geometry import solid_distance
from tests.conftest import CASES
from tests.meshes import depth_in_rotated_box, prism, rotated_box

CENTRE, HALF, ANGLE = np.array([0.35, 0.15, 0.08]), np.array([0.04, 0.06, 0.05]), 30.0


@pytest.fixture(scope="module")
def box_case(tmp_path_factory):
    folder = tmp_path_factory.mktemp("obstacle")
    rotated_box(CENTRE, HALF, ANGLE).export(folder / "box.stl")
    case = folder / "case.toml"
    text = (CASES / "dam_break_2d.toml").read_text().replace("dimensions = 2", "dimensions = 3\nwidth = 0.3")
    text = text.replace("max = [0.1, 0.2]", "max = [0.1, 0.3, 0.2]").replace("min = [0.0, 0.0]", "min = [0.0, 0.0, 0.0]")
    case.write_text(text + '\n[[obstacle]]\nmesh = "box.stl"\n')  # relative to the case file
    return load_case(case)


def test_distance_to_a_turned_box(box_case):
    rng = np.random.default_rng(3)
    pts = CENTRE + rng.uniform(-0.1, 0.1, size=(4000, 3))
    pts = pts[pts[:, 2] > 0.01]  # above the bed (z = 0), which is a solid too
    d = solid_distance(box_case, pts[:, 0], pts[:, 1], pts[:, 2])
    depth = depth_in_rotated_box(pts, CENTRE, HALF, ANGLE)
    np.testing.assert_array_equal(d < 0, depth > 0)  # the same inside as the box
    inside = depth > 0
    np.testing.assert_allclose(-d[inside], depth[inside], atol=1e-5)  # inside, the distance to the nearest face


def test_the_sph_walls_see_the_same_solid(box_case, cpu):
    from gridwaves.sph.walls import make_solids, solid_distances

    rng = np.random.default_rng(4)
    pts = CENTRE + rng.uniform(-0.07, 0.07, size=(2000, 3))
    host = solid_distance(box_case, pts[:, 0], pts[:, 1], pts[:, 2])
    near_walls = np.minimum.reduce([pts[:, 0], 0.6 - pts[:, 0], pts[:, 1], 0.3 - pts[:, 1], pts[:, 2], 0.3 - pts[:, 2]])
    np.testing.assert_allclose(solid_distances(make_solids(box_case, cpu), pts, cpu), np.minimum(host, near_walls),
                               atol=1e-5)  # fmt: skip


def test_the_resolved_case_names_the_mesh_by_its_full_path(box_case):
    assert box_case.spec.obstacle[0].mesh == str(box_case.path.parent / "box.stl")
    assert f'mesh = "{box_case.path.parent / "box.stl"}"' in box_case.to_toml()


def test_sph_samples_fill_the_shell_of_the_obstacle(box_case):
    from gridwaves.obstacles import mesh_solids
    from gridwaves.sph.boundary import layer_depths, obstacle_samples

    s = 0.01
    pts = obstacle_samples(box_case, mesh_solids(box_case)[0], s, layer_depths(3))
    depth = depth_in_rotated_box(pts, CENTRE, HALF, ANGLE)
    assert len(pts) > 500 and depth.min() > 0 and depth.max() < len(layer_depths(3)) * s
    assert np.sum(depth < s) > 0.3 * len(pts)  # a layer next to the surface, where the fluid meets it


@pytest.mark.parametrize("write, words", [
    (lambda f: None, "not found"),
    (lambda f: f.write_text("solid nothing\nendsolid nothing\n"), "cannot read|no triangles"),
    (lambda f: rotated_box(CENTRE, HALF, 0.0).slice_plane([0, 0, 0.08], [0, 0, -1]).export(f), "not watertight"),
])  # fmt: skip
def test_a_mesh_that_cannot_make_a_solid_is_bad_input(tmp_path, write, words):
    write(tmp_path / "m.stl")
    case = tmp_path / "case.toml"
    case.write_text((CASES / "dam_break_2d.toml").read_text() + '\n[[obstacle]]\nmesh = "m.stl"\n')
    with pytest.raises(UserError, match=rf"obstacle\[0\]\.mesh: .*({words})"):
        load_case(case)


def test_a_mesh_path_that_is_no_path_is_bad_input(tmp_path):
    case = tmp_path / "case.toml"
    case.write_text((CASES / "dam_break_2d.toml").read_text() + '\n[[obstacle]]\nmesh = "m\\u0000.stl"\n')
    with pytest.raises(UserError, match=r"obstacle\[0\]\.mesh 'm\\x00\.stl' is not a usable file path"):
        load_case(case)


def test_a_2d_case_cuts_the_mesh_at_slice_y(tmp_path):
    prism([[0.3, 0.0], [0.42, 0.0], [0.38, 0.08], [0.34, 0.08]], 0.5, 1.5).export(tmp_path / "bw.stl")
    case = tmp_path / "case.toml"
    case.write_text((CASES / "dam_break_2d.toml").read_text() + '\n[[obstacle]]\nmesh = "bw.stl"\nslice_y = 1.0\n')
    c = load_case(case)
    d = solid_distance(c, np.array([0.36, 0.36, 0.2]), 0.0, np.array([0.04, 0.079, 0.04]))
    assert d[0] < -0.03 and -0.002 < d[1] < 0 and d[2] == pytest.approx(0.04)  # (0.2, 0.04): nearer the bed
    high = (np.array([0.36]), 0.0, np.array([0.25]))  # 0.17 m above the crest, 0.25 m above the bed
    assert solid_distance(c, *high)[0] == pytest.approx(0.17, abs=1e-5)
    away = load_case(case, ["obstacle.0.slice_y=2.0"])  # a plane that misses the mesh
    assert solid_distance(away, *high)[0] == pytest.approx(0.25)
