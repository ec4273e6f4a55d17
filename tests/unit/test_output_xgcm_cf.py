"""The field file works with xgcm and cf-xarray out of the box: one X, Y, Z and T axis each,
the gauges' own clock and positions identified by their units and names, not as axes."""

import cf_xarray  # noqa: F401  (registers ds.cf)
import pytest
import xarray as xr
import xgcm

from gridwaves.synthetic import solitary_surface, write_run
from tests.conftest import case_with


@pytest.fixture(scope="module", params=["plunging_2d.toml", "oblique_3d.toml"])
def ds(request, tmp_path_factory):
    size = {"plunging_2d.toml": "0.05", "oblique_3d.toml": "0.1"}[request.param]
    gauges = "[[1.0], [2.0]]" if "2d" in request.param else "[[1.0, 1.0], [2.0, 1.5]]"
    case = case_with(request.param, f"domain.cell_size={size}", "time.duration=0.1", "time.max_dt=0.01",
                     "output.interval=0.05", f"output.gauges={gauges}")  # fmt: skip
    path = write_run(tmp_path_factory.mktemp("xgcm") / "run.nc", case, solitary_surface(0.2, 0.05, 0.2, 1.5, 1.0))
    return xr.open_dataset(path)


def test_xgcm_finds_one_axis_per_dimension(ds):
    grid = xgcm.Grid(ds)
    assert {name: axis.coords for name, axis in grid.axes.items()} == {
        "X": {"center": "x"}, "Y": {"center": "y"}, "Z": {"center": "z"}, "T": {"center": "time"}}  # fmt: skip


def test_cf_xarray_lookups(ds):
    assert ds.cf.axes == {"X": ["x"], "Y": ["y"], "Z": ["z"], "T": ["time"]}
    assert ds.cf["X"].name == "x" and ds.cf["T"].name == "time" and ds.cf["Z"].name == "z"
    assert ds.cf["sea_water_x_velocity"].name == "u"
    # the gauges keep their meaning: their clock decodes as time, their eta is still sea surface height
    assert ds.gauge_time.dtype.kind == "M" and ds.sizes["gauge_time"] > ds.sizes["time"]
    assert set(ds.cf.standard_names["sea_surface_height_above_mean_sea_level"]) == {"eta", "gauge_eta"}
