"""The field file works with xgcm and cf-xarray out of the box: one X, Y, Z and T axis each;
the gauges, with their own clock, are in the file's group "series", which cf-xarray reads too."""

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
    assert ds.cf["sea_surface_height_above_mean_sea_level"].name == "eta"
    assert ds.cf.standard_names["sea_surface_height_above_mean_sea_level"] == ["eta"]


def test_the_gauges_are_a_cf_time_series_of_their_own(ds):
    series = xr.open_dataset(ds.encoding["source"], group="series")
    assert series.cf.axes == {"T": ["time"]} and series.sizes["time"] > ds.sizes["time"]
    assert series.cf["sea_surface_height_above_mean_sea_level"].dims == ("time", "station")
    assert series.cf.cf_roles == {"timeseries_id": ["station_name"]}
