"""Bathymetry from CSV and NetCDF grids: a 2D file becomes the bed profile, a 3D grid a closed solid
whose signed distance is the height above the bed where it is flat."""

import numpy as np
import pytest
import trimesh
import xarray as xr

from gridwaves.bathymetry import heightfield_solid, read_bed_grid
from gridwaves.case import load_case
from gridwaves.errors import UserError
from gridwaves.geometry import solid_distance
from tests.conftest import CASES

BEACH = np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.3]])


def case_file(tmp_path, base, bed):
    path = tmp_path / "case.toml"
    path.write_text((CASES / base).read_text() + f"\n[bed]\n{bed}\n")
    return path


def test_2d_csv_and_netcdf_become_the_profile(tmp_path):
    np.savetxt(tmp_path / "beach.csv", BEACH, delimiter=",", header="x,z", comments="")
    xr.Dataset({"depth": ("x", BEACH[:, 1])}, coords={"x": BEACH[:, 0]}).to_netcdf(tmp_path / "beach.nc")
    for name in ("beach.csv", "beach.nc"):
        case = load_case(case_file(tmp_path, "swell_2d.toml", f'file = "{name}"'), ["domain.length=6.0"])
        assert case.spec.bed.file is None and np.allclose(case.spec.bed.profile, BEACH)
        assert case.spec.bed.elevation(4.5) == pytest.approx(0.15)
        assert "[bed]\nprofile = " in case.to_toml()  # the resolved case holds the bed itself


def sloping_across(tmp_path):
    """z_b = 0.05 + 0.1 y on x in [0, 4], y in [0, 2.5]: a bed no x-profile can describe."""
    x, y = np.linspace(0.0, 4.0, 21), np.linspace(0.0, 2.5, 11)
    z = 0.05 + 0.1 * y[:, None] + 0.0 * x[None, :]
    ds = xr.Dataset({"elevation": (("y", "x"), z, {"units": "m"})}, coords={"x": x, "y": y})
    ds.to_netcdf(tmp_path / "bed.nc")
    X, Y = np.meshgrid(x, y)
    rows = np.stack([X.ravel(), Y.ravel(), z.ravel()], axis=1)
    np.savetxt(tmp_path / "bed.csv", np.random.default_rng(0).permutation(rows), delimiter=",")
    return x, y, z


def test_3d_grid_is_a_closed_solid(tmp_path):
    x, y, z = sloping_across(tmp_path)
    verts, tris = heightfield_solid(x, y, z, -0.016)
    mesh = trimesh.Trimesh(verts, tris, process=True)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(4.0 * 2.5 * (0.05 + 0.125 + 0.016), rel=1e-5)  # mean height 0.175 m
    for name in ("bed.nc", "bed.csv"):
        got = read_bed_grid(tmp_path / name, 3)
        for a, b in zip(got, (x, y, z)):
            np.testing.assert_allclose(a, b, atol=1e-12)


def test_3d_bed_distance_is_the_height_above_it(tmp_path):
    sloping_across(tmp_path)
    case = load_case(case_file(tmp_path, "blocks_3d.toml", 'file = "bed.nc"'), ["block=[]"])
    rng = np.random.default_rng(1)
    x, y, z = rng.uniform(0.5, 3.5, 500), rng.uniform(0.5, 2.0, 500), rng.uniform(0.0, 0.6, 500)
    above = z - (0.05 + 0.1 * y)
    d = solid_distance(case, x, y, z)
    np.testing.assert_array_equal(d < 0, above < 0)
    far = np.abs(above) < 0.3  # nearest to the top face, not to the base or the floor
    np.testing.assert_allclose(d[far & (above > 0)], above[far & (above > 0)] / np.sqrt(1.01), atol=1e-5)


@pytest.mark.parametrize("bed, words", [
    ('file = "none.nc"', "bed.file .*none.nc not found"),
    ('file = "bed.nc"\nvariable = "depth"', "bed.variable 'depth': not in"),
    ('file = "bed.nc"\nprofile = [[0.0, 0.0]]', "bed.file: give bed.profile or bed.file, not both"),
    ('file = "short.csv"', "do not cover a regular grid"),
])  # fmt: skip
def test_bad_bathymetry_is_bad_input(tmp_path, bed, words):
    sloping_across(tmp_path)
    np.savetxt(tmp_path / "short.csv", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], delimiter=",")
    with pytest.raises(UserError, match=words):
        load_case(case_file(tmp_path, "blocks_3d.toml", bed))


def test_a_3d_bed_file_asks_for_the_wave_depth(tmp_path):
    sloping_across(tmp_path)
    with pytest.raises(UserError, match=r"wave\[0\]\.depth: give the depth d"):
        load_case(case_file(tmp_path, "blocks_3d.toml", 'file = "bed.nc"'), ["wave=[{height = 0.1, celerity = 1.0}]"])


def test_the_output_file_holds_the_3d_bed(tmp_path):
    from gridwaves.synthetic import write_run

    sloping_across(tmp_path)
    case = load_case(case_file(tmp_path, "blocks_3d.toml", 'file = "bed.nc"'),
                     ["block=[]", "domain.cell_size=0.1", "time.duration=0.1", "output.interval=0.05",
                      "time.max_dt=0.05"])  # fmt: skip
    ds = xr.open_dataset(write_run(tmp_path / "run.nc", case, lambda t, x, y, z: z - 0.28 + 0.0 * x))
    # the water column stands on the sloping bed: h = 0.28 - z_b(y), where a cell centre is wet
    wet = ds.y.values < 1.9
    np.testing.assert_allclose(ds.h.isel(time=0).values[wet], np.broadcast_to(0.23 - 0.1 * ds.y.values[wet, None],
                                                                               (wet.sum(), ds.sizes["x"])), atol=1e-5)  # fmt: skip
    np.testing.assert_allclose(ds.bed_elevation.values, np.broadcast_to(0.05 + 0.1 * ds.y.values[:, None],
                                                                        ds.bed_elevation.shape), atol=1e-6)  # fmt: skip
    below = ds.z.values[:, None, None] < (0.05 + 0.1 * ds.y.values)[None, :, None]  # (z, y, 1)
    np.testing.assert_array_equal(ds.solid_mask.values == 1, np.broadcast_to(below, ds.solid_mask.shape))
