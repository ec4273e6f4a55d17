"""Face velocities on request: the grid backend's own MAC faces with SGRID metadata, by which
xgcm finds each axis's centres and faces; the projection leaves them divergence-free in the water."""

import cf_xarray  # noqa: F401  (registers ds.cf)
import numpy as np
import pytest
import xarray as xr
import xgcm

from gridwaves.case import load_case
from gridwaves.output.faces import faces_from_centres, mask_dry_faces
from gridwaves.simulation import Simulation
from tests.conftest import CASES

CELL = 0.02


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    case = load_case(CASES / "dam_break_2d.toml", ["time.duration=0.1", f"domain.cell_size={CELL}",
                                                   "output.interval=0.05",
                                                   'output.fields=["eta", "velocity", "face_velocity"]'])  # fmt: skip
    path = tmp_path_factory.mktemp("faces") / "faces.nc"
    sim = Simulation(case, "grid", "cpu")
    sim.add_output(path)
    sim.run(load=False)
    return xr.open_dataset(path)


def test_xgcm_finds_the_faces_of_each_axis(ds):
    grid = xgcm.Grid(ds)
    assert {name: axis.coords for name, axis in grid.axes.items()} == {
        "X": {"center": "x", "outer": "x_face"}, "Y": {"center": "y", "outer": "y_face"},
        "Z": {"center": "z", "outer": "z_face"}}  # fmt: skip
    assert ds.u_face.dims == ("time", "z", "y", "x_face") and ds.sizes["x_face"] == ds.sizes["x"] + 1
    np.testing.assert_allclose(ds.x_face.values[[0, -1]], [0.0, ds.sizes["x"] * CELL])
    # cf-xarray reads the SGRID topology too: each axis has its centres and its faces
    assert ds.cf.axes["X"] == ["x", "x_face"] and ds.cf.axes["T"] == ["time"]


def test_the_centre_velocity_is_the_mean_of_the_faces_beside_it(ds):
    grid = xgcm.Grid(ds)
    u = grid.interp(ds.u_face, "X")
    w = grid.interp(ds.w_face, "Z")
    water = np.isfinite(ds.u)
    assert int(water.sum()) > 100
    np.testing.assert_allclose(u.where(water).values, ds.u.values, atol=1e-6)
    np.testing.assert_allclose(w.where(water).values, ds.w.values, atol=1e-6)


def test_the_faces_are_divergence_free_in_the_water(ds):
    grid = xgcm.Grid(ds)
    later = ds.isel(time=slice(1, None))  # after the first step's projection
    div = (grid.diff(later.u_face, "X") + grid.diff(later.w_face, "Z")) / CELL
    speed = np.nanmax(np.abs(later.u.values)) / CELL  # the scale of a velocity gradient, s-1
    water = np.isfinite(later.u) & np.isfinite(div)
    assert speed > 1.0 and int(water.sum()) > 100
    assert float(np.abs(div.where(water)).max()) < 1e-3 * speed


def test_centres_interpolated_to_faces_and_dry_faces_masked():
    centre = np.array([[[1.0]], [[3.0]], [[np.nan]]])  # three cells along x, the last one dry
    faces = faces_from_centres(centre, 0)
    np.testing.assert_allclose(faces[:, 0, 0], [1.0, 2.0, 3.0, np.nan])
    water = np.isfinite(centre)
    np.testing.assert_allclose(mask_dry_faces(np.arange(4.0).reshape(4, 1, 1), water, 0)[:, 0, 0],
                               [0.0, 1.0, 2.0, np.nan])  # fmt: skip
