"""The NetCDF writer, read back through xarray: layout, values, missing data, units.

Files are written through the real writer and time loop by a prescribed-surface
stand-in for a solver (gridwaves.synthetic), so their contents are known.
"""

import math
import warnings
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from gridwaves.analysis import open_merged, particle_frame, seconds
from gridwaves.case import case_from_toml, load_case
from gridwaves.errors import UserError
from gridwaves.output import names as N
from gridwaves.output.netcdf import NetCDFWriter
from gridwaves.synthetic import solitary_surface, write_run

CASES = Path(__file__).resolve().parents[2] / "cases"
LEVEL = 0.2
SOLITARY = dict(level=LEVEL, height=0.08, depth=0.2, speed=1.3, x0=1.2)

CASE_3D = """
title = "small 3D tank"
[domain]
dimensions = 3
length = 1.0
width = 0.3
height = 0.3
cell_size = 0.02
[water]
level = 0.1
[bed]
profile = [[0.0, 0.0], [0.6, 0.0], [1.0, 0.05]]
[time]
duration = 0.1
max_dt = 0.01
[output]
interval = 0.05
fields = ["eta", "h", "velocity", "phi", "pressure"]
gauges = [[0.5, 0.15]]
"""


def open_strict(path):
    """xarray's reading of the file, with any warning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return xr.open_dataset(path).load()


@pytest.fixture(scope="module")
def plunging(tmp_path_factory):
    fields = 'output.fields=["eta", "h", "velocity", "phi", "particles"]'
    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.3", "time.max_dt=0.01", fields])
    path = tmp_path_factory.mktemp("out") / "plunging.nc"
    return case, write_run(path, case, solitary_surface(**SOLITARY), dt=0.01)


@pytest.fixture(scope="module")
def dam_break(tmp_path_factory):
    case = load_case(CASES / "dam_break_2d.toml", ["time.duration=0.02"])
    path = tmp_path_factory.mktemp("out") / "dam.nc"
    return case, write_run(path, case, lambda t, x, y, z: np.maximum(x - 0.1, z - 0.2), backend="sph")


def test_round_trip_decodes_time_and_keeps_the_surface(plunging):
    _, path = plunging
    ds = open_strict(path)
    assert np.issubdtype(ds[N.TIME].dtype, np.datetime64)
    np.testing.assert_allclose(seconds(ds), np.arange(7) * 0.05, atol=1e-9)
    assert ds[N.TIME].values[0] == np.datetime64("2000-01-01T00:00:00")
    # the indicator is linear in z, so the surface crossing is exact up to float32
    a = math.sqrt(3 * SOLITARY["height"] / (4 * SOLITARY["depth"] ** 3))
    x, t = ds[N.X].values, seconds(ds)
    expected = SOLITARY["height"] / np.cosh(a * (x[None, :] - SOLITARY["x0"] - SOLITARY["speed"] * t[:, None])) ** 2
    np.testing.assert_allclose(ds[N.ETA].isel({N.Y: 0}).values, expected, atol=2e-6)
    np.testing.assert_allclose(ds[N.H].isel({N.Y: 0}).values, expected + LEVEL, atol=2e-6)
    assert (ds[N.CROSSINGS].values == 1).all()
    assert ds[N.ETA].dtype == np.float32 and ds[N.U].dtype == np.float32


def test_2d_cases_have_one_y_at_zero_and_cell_centres_with_bounds(plunging):
    case, path = plunging
    ds = open_strict(path)
    nx, _, nz = case.spec.domain.shape
    h = case.spec.domain.cell_size
    assert ds.sizes[N.Y] == 1 and float(ds[N.Y][0]) == 0.0
    np.testing.assert_allclose(ds["y_bnds"].values, [[-h / 2, h / 2]])
    assert ds.sizes[N.X] == nx and ds.sizes[N.Z] == nz
    for d in (N.X, N.Z):
        bounds = ds[f"{d}_bnds"].values
        np.testing.assert_allclose(bounds.mean(axis=1), ds[d].values)
        np.testing.assert_allclose(np.diff(bounds, axis=1), h)
    assert ds[N.ETA].dims == (N.TIME, N.Y, N.X)
    assert ds[N.U].dims == (N.TIME, N.Z, N.Y, N.X)


def test_each_field_is_compressed_in_one_chunk_per_frame(plunging):
    _, path = plunging
    with netCDF4.Dataset(path) as nc:
        for name in (N.ETA, N.H, N.CROSSINGS, N.U, N.PHI):
            var = nc[name]
            assert var.chunking() == [1, *var.shape[1:]], name
            assert var.filters()["zlib"], name


def test_missing_values_are_stored_as_fill_and_read_as_nan(dam_break):
    _, path = dam_break
    with netCDF4.Dataset(path) as nc:
        raw = nc[N.ETA][:]
        assert np.ma.is_masked(raw) and not np.isnan(raw.filled(0)).any()  # no NaN stored, only fill
        assert not np.isnan(nc[N.U][:].filled(0)).any()
    ds = open_strict(path)
    x = ds[N.X].values
    eta = ds[N.ETA].isel({N.Y: 0}).values
    assert np.isnan(eta[:, x > 0.1]).all() and np.isfinite(eta[:, x < 0.1]).all()
    np.testing.assert_allclose(eta[:, x < 0.1], 0.2, atol=1e-6)  # level 0: eta is the column height
    np.testing.assert_array_equal(ds[N.H].isel({N.Y: 0}).values[:, x > 0.1], 0.0)
    u = ds[N.U].isel({N.Y: 0}).values
    z = ds[N.Z].values
    assert np.isnan(u[:, z > 0.2][:, :, x < 0.1]).all() and (u[:, z < 0.2][:, :, x < 0.1] == 0).all()
    # a diagnostic the backend never reports reads as missing, not as a huge number
    assert np.isnan(ds["solver_iterations_max"].values[0])
    assert np.isnan(ds["dt_mean"].values[0]) and np.isfinite(ds["dt_mean"].values[1:]).all()


def test_units_follow_the_dimensionality_and_the_backend(plunging, dam_break, tmp_path):
    grid = open_strict(plunging[1])
    assert grid["water_volume"].attrs["units"] == "m2" and grid["kinetic_energy"].attrs["units"] == "J m-1"
    assert grid[N.PHI].attrs["units"] == "m"
    assert open_strict(dam_break[1])[N.PHI].attrs["units"] == "1"
    case = case_from_toml(CASE_3D)
    ds = open_strict(write_run(tmp_path / "3d.nc", case, lambda t, x, y, z: z - 0.1 - 0.01 * x, backend="sph"))
    assert ds["water_volume"].attrs["units"] == "m3" and ds[N.PHI].attrs["units"] == "1"
    # the water volume the stand-in reports per frame arrives as written (m3)
    wet = np.count_nonzero(ds[N.PHI].values[0] < 0)
    assert float(ds["water_volume"][0]) == pytest.approx(wet * 0.02**3)


def test_3d_layout_has_y_cell_centres_bed_and_solid_mask(tmp_path):
    case = case_from_toml(CASE_3D)
    ds = open_strict(write_run(tmp_path / "3d.nc", case, lambda t, x, y, z: z - 0.1))
    nx, ny, nz = case.spec.domain.shape
    assert (ds.sizes[N.X], ds.sizes[N.Y], ds.sizes[N.Z]) == (nx, ny, nz) == (50, 15, 15)
    np.testing.assert_allclose(ds[N.Y].values, (np.arange(15) + 0.5) * 0.02)
    bed = ds[N.BED].values
    assert bed.shape == (ny, nx) and np.allclose(bed[:, ds[N.X].values < 0.6], 0.0)
    np.testing.assert_allclose(bed[0, -1], 0.05 * (0.99 - 0.6) / 0.4, atol=1e-6)
    # cells below the sloping bed are solid, cells above it are not
    below = ds[N.Z].values[:, None] < bed[0][None, :] - 0.011
    above = ds[N.Z].values[:, None] > bed[0][None, :] + 0.011
    mask = ds[N.SOLID].isel({N.Y: 0}).values
    assert (mask[below] == 1).all() and (mask[above] == 0).all()
    # over the slope the water is shallower: h = level - bed
    np.testing.assert_allclose(ds[N.H].values[0, 0], 0.1 - bed[0], atol=1e-6)


def test_gauges_are_a_time_series_sampled_every_step(plunging):
    case, path = plunging
    assert N.GAUGE_ETA not in open_strict(path)  # the field file keeps one time axis
    ds = xr.open_dataset(path, group=N.SERIES)
    assert ds.featureType == "timeSeries"
    g = ds[N.GAUGE_ETA]
    assert g.dims == (N.SERIES_TIME, N.STATION)
    assert ds[N.STATION_NAME].attrs["cf_role"] == "timeseries_id"
    np.testing.assert_allclose(ds[N.STATION_X].values, [p[0] for p in case.spec.output.gauges])
    t = seconds(ds, N.SERIES_TIME)
    steps = round(0.3 / 0.01)
    np.testing.assert_allclose(t, np.arange(steps + 1) * 0.01, atol=1e-9)
    a = math.sqrt(3 * SOLITARY["height"] / (4 * SOLITARY["depth"] ** 3))
    xs = ds[N.STATION_X].values
    expected = SOLITARY["height"] / np.cosh(a * (xs[None, :] - SOLITARY["x0"] - SOLITARY["speed"] * t[:, None])) ** 2
    np.testing.assert_allclose(g.values, expected, atol=2e-6)


def test_particles_are_one_file_per_frame(plunging):
    _, path = plunging
    ds = open_strict(path)
    count = ds[N.FRAME_COUNT].values
    files = sorted(path.parent.glob(f"{path.stem}_particle_frames/*"))
    assert [f.name for f in files] == [f"frame_{k:06d}.nc" for k in range(ds.sizes[N.TIME])]  # no temporary left
    for frame in (0, len(count) - 1):
        p = particle_frame(ds, frame)
        # the stand-in puts one particle in each wet cell: the particles are the water
        assert p.sizes[N.OBS] == count[frame] == np.count_nonzero(ds[N.PHI].values[frame] < 0)
        assert (p["particle_z"].values < LEVEL + SOLITARY["height"]).all()
        assert p[N.TIME].values == ds[N.TIME].values[frame]
        assert p["particle_u"].attrs["standard_name"] == "sea_water_x_velocity"


def test_case_and_provenance_are_stored(plunging):
    case, path = plunging
    ds = open_strict(path)
    assert case_from_toml(ds.attrs["case"]).spec == case.spec
    assert ds.attrs["Conventions"] == "CF-1.12"
    assert ds.attrs["case_name"] == "plunging_2d" and ds.attrs["backend"] == "grid"
    assert "gridwaves 0.1.0" in ds.attrs["source"] and "backend grid" in ds.attrs["source"]
    assert "device cpu" in ds.attrs["source"] and "warp-lang" in ds.attrs["source"]
    stamp = ds.attrs["history"].split()[0]
    assert np.datetime64(stamp.rstrip("Z")) > np.datetime64("2020-01-01")


def test_every_variable_says_what_it_is(plunging):
    """CF 1.12 asks for a long_name or standard_name on every variable, and units on
    every quantity; bounds inherit theirs, flags and names have none."""
    ds = xr.open_dataset(plunging[1], decode_times=False)
    for name, var in ds.variables.items():
        if name.endswith("_bnds"):
            continue
        assert "long_name" in var.attrs or "standard_name" in var.attrs, name
        if name not in (N.SOLID, N.STATION_NAME):
            assert var.attrs.get("units"), name
    for coord, axis in ((N.X, "X"), (N.Y, "Y"), (N.Z, "Z"), (N.TIME, "T")):
        assert ds[coord].attrs["axis"] == axis
    assert ds[N.Z].attrs["positive"] == "up"
    assert ds[N.TIME].attrs["units"] == "seconds since 2000-01-01 00:00:00"
    assert ds[N.TIME].attrs["calendar"] == "proleptic_gregorian"


def test_an_unwritable_path_is_a_user_error(tmp_path):
    case = load_case(CASES / "dam_break_2d.toml")
    with pytest.raises(UserError, match="cannot write output file"):
        NetCDFWriter(tmp_path / "missing" / "run.nc", case, "grid", "cpu", case.spec.output.fields)


class FailingAppends:
    """netCDF4 as the writer sees it, with every append from the ``fail_from``-th on
    refused as HDF5 refuses a file it cannot lock or write."""

    def __init__(self, fail_from):
        self.default_fillvals = netCDF4.default_fillvals
        self.appends = 0
        self.fail_from = fail_from

    def Dataset(self, path, mode="r", **kwargs):
        if mode == "a":
            self.appends += 1
            if self.appends >= self.fail_from:
                raise OSError(-101, "NetCDF: HDF error", str(path))
        return netCDF4.Dataset(path, mode, **kwargs)


def test_a_failed_frame_write_checkpoints_and_the_resume_completes_the_file(tmp_path, monkeypatch):
    from gridwaves.checkpoint import checkpoint_path, load_checkpoint
    from gridwaves.errors import OutputError
    from gridwaves.output import netcdf

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", "time.max_dt=0.01", "output.interval=0.02",
                                                   'output.fields=["eta", "particles"]'])  # fmt: skip
    surface = solitary_surface(**SOLITARY)
    whole = write_run(tmp_path / "whole.nc", case, surface)
    path = tmp_path / "cut.nc"
    failing = FailingAppends(fail_from=4)  # frames 0, 1 and 2 go in, frame 3 is refused
    monkeypatch.setattr(netcdf, "netCDF4", failing)
    monkeypatch.setattr(netcdf, "OPEN_TRIES", 3)
    with pytest.raises(OutputError, match="writing frame 3|cannot append") as caught:
        write_run(path, case, surface, checkpoint=checkpoint_path(path))
    assert failing.appends == 3 + 3  # three frames, then three tries at the fourth
    assert "HDF error" in str(caught.value)
    assert caught.value.checkpoint == checkpoint_path(path)
    with xr.open_dataset(path) as ds:
        assert ds.sizes[N.TIME] == 3
    monkeypatch.undo()
    write_run(path, case, surface, resume=load_checkpoint(checkpoint_path(path)))
    with open_merged(whole) as a, open_merged(path) as b:
        for name in (N.TIME, N.ETA, N.MERGED_SERIES_TIME, N.GAUGE_ETA, N.FRAME_COUNT):
            np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
        for k in range(a.sizes[N.TIME]):
            np.testing.assert_array_equal(particle_frame(a, k).particle_x.values, particle_frame(b, k).particle_x.values)


def test_a_simulation_whose_frame_write_failed_writes_it_first_when_run_again(tmp_path, monkeypatch):
    from gridwaves.errors import OutputError
    from gridwaves.output import netcdf
    from gridwaves.simulation import Simulation
    from gridwaves.synthetic import PrescribedSolver

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", "time.max_dt=0.01", "output.interval=0.02"])
    surface = solitary_surface(**SOLITARY)
    whole = write_run(tmp_path / "whole.nc", case, surface)
    sim = Simulation(case, solver=PrescribedSolver(case, surface))
    sim.add_output(tmp_path / "again.nc")
    monkeypatch.setattr(netcdf, "netCDF4", FailingAppends(fail_from=3))
    monkeypatch.setattr(netcdf, "OPEN_TRIES", 1)
    with pytest.raises(OutputError):
        sim.run(load=False)
    assert sim.driver_state()["frame_unwritten"]["outputs"] == [0]
    monkeypatch.undo()  # the cause fixed
    ds = sim.run()
    assert sim.driver_state()["frame_unwritten"] is None
    with open_merged(whole) as a:
        for name in (N.TIME, N.ETA, N.MERGED_SERIES_TIME, N.GAUGE_ETA, "steps"):
            np.testing.assert_array_equal(a[name].values, ds[name].values, err_msg=name)


def test_an_open_that_fails_for_a_moment_is_tried_again(tmp_path, monkeypatch):
    from gridwaves.output import netcdf

    class Flaky(FailingAppends):
        """Each append is refused twice before it goes through."""

        def Dataset(self, path, mode="r", **kwargs):
            if mode == "a":
                self.appends += 1
                if self.appends % 3:
                    raise OSError(-101, "NetCDF: HDF error", str(path))
            return netCDF4.Dataset(path, mode, **kwargs)

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.04", "output.interval=0.02"])
    flaky = Flaky(fail_from=None)
    monkeypatch.setattr(netcdf, "netCDF4", flaky)
    path = write_run(tmp_path / "flaky.nc", case, solitary_surface(**SOLITARY))
    monkeypatch.undo()
    assert flaky.appends == 3 * 3
    with xr.open_dataset(path) as ds:
        assert ds.sizes[N.TIME] == 3


def test_a_checkpoint_the_output_folder_refuses_goes_to_the_temporary_folder(tmp_path, monkeypatch):
    import tempfile

    from gridwaves.errors import OutputError
    from gridwaves.output import netcdf

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.06", "output.interval=0.02"])
    elsewhere = tmp_path / "tmp"
    elsewhere.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(elsewhere))
    monkeypatch.setattr(netcdf, "netCDF4", FailingAppends(fail_from=2))
    monkeypatch.setattr(netcdf, "OPEN_TRIES", 1)
    unwritable = tmp_path / "gone" / "run.checkpoint.npz"  # its folder is not there to write into
    with pytest.raises(OutputError) as caught:
        write_run(tmp_path / "run.nc", case, solitary_surface(**SOLITARY), checkpoint=unwritable)
    assert caught.value.checkpoint == elsewhere / "run.checkpoint.npz"
    assert caught.value.checkpoint.is_file()


class RecordedOpens:
    """netCDF4 as the writer sees it, recording the path and mode of every open."""

    def __init__(self):
        self.default_fillvals = netCDF4.default_fillvals
        self.opens = []

    def Dataset(self, path, mode="r", **kwargs):
        self.opens.append((Path(path).name, mode))
        return netCDF4.Dataset(path, mode, **kwargs)


def test_the_output_file_is_never_written_in_place_and_its_spare_goes_with_the_writer(tmp_path, monkeypatch):
    import gc

    from gridwaves.output import netcdf

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.06", "output.interval=0.02"])
    recorded = RecordedOpens()
    monkeypatch.setattr(netcdf, "netCDF4", recorded)
    path = write_run(tmp_path / "run.nc", case, solitary_surface(**SOLITARY))
    monkeypatch.undo()
    spare = netcdf.aside_path(path, netcdf.SPARE)
    # made as the spare, then every frame (four) into the spare, which is swapped in
    assert recorded.opens == [(spare.name, "w")] + [(spare.name, "a")] * 4
    gc.collect()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]
    with xr.open_dataset(path) as ds:
        assert ds.sizes[N.TIME] == 4


def test_a_history_line_added_between_frames_by_another_hand_stays_in_the_file(tmp_path):
    from gridwaves.control import append_history
    from gridwaves.simulation import Simulation
    from gridwaves.synthetic import PrescribedSolver

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", "time.max_dt=0.01", "output.interval=0.02"])
    whole = write_run(tmp_path / "whole.nc", case, solitary_surface(**SOLITARY))
    sim = Simulation(case, solver=PrescribedSolver(case, solitary_surface(**SOLITARY)))
    path = sim.add_output(tmp_path / "edited.nc").path
    sim.run(until=0.04, load=False)
    append_history(path, "a wave edited")  # as a --control edit does, renamed over the file
    sim.run(load=False)
    with xr.open_dataset(path) as ds, xr.open_dataset(whole) as want:
        assert ds.history.splitlines()[-1].endswith("a wave edited")
        np.testing.assert_array_equal(ds[N.ETA].values, want[N.ETA].values)
