"""``compare_files``: refuses runs of different cases, and measures what differs between
two runs of one case (written by different 'backends' at different speeds)."""

import json
import math
from pathlib import Path

import matplotlib.image
import netCDF4
import numpy as np
import pytest
import xarray as xr

from gridwaves.analysis import at_times, common_times, compare_files
from gridwaves.case import load_case
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface, write_run

CASES = Path(__file__).resolve().parents[2] / "cases"
BASE = ["time.duration=1.0", "time.max_dt=0.01", 'output.fields=["eta", "h"]']
SPEED_A, SPEED_B = 1.73, 1.80
HEIGHT_A, HEIGHT_B = 0.10, 0.11


def plunging(*overrides):
    return load_case(CASES / "plunging_2d.toml", BASE + list(overrides))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """a: grid backend; b: sph backend with its own [sph] settings and time step, a faster, higher crest."""
    folder = tmp_path_factory.mktemp("runs")
    a = write_run(folder / "a.nc", plunging(), solitary_surface(0.2, HEIGHT_A, 0.2, SPEED_A, 0.5))
    b = write_run(folder / "b.nc", plunging("sph.solver=iisph", "sph.spacing=0.004"),
                  solitary_surface(0.2, HEIGHT_B, 0.2, SPEED_B, 0.5), backend="sph", dt=0.0075)  # fmt: skip
    return a, b


def test_runs_of_one_case_on_two_backends_are_compared(runs, tmp_path):
    a, b = runs
    m = compare_files(a, b, tmp_path / "cmp")
    assert m["same_case"] and m["case_differences"] == []
    assert m["backends"] == {"a": "grid", "b": "sph"}
    assert m["grid"]["identical"] and m["time"] == {"start": 0.0, "end": 1.0, "frames": 21}
    (wave,) = m["waves"]
    assert wave["name"] == "plunger"
    assert wave["celerity"]["a"] == pytest.approx(SPEED_A, rel=2e-3)
    assert wave["celerity"]["difference"] == pytest.approx(SPEED_B - SPEED_A, abs=0.01)
    assert wave["crest_height_max"]["difference"] == pytest.approx(HEIGHT_B - HEIGHT_A, abs=1e-3)
    # the crests part at the speed difference: rms of 0.07 t over t = 0..1 s is 0.07 / sqrt(3)
    t = np.array(wave["series"]["time"])
    assert wave["crest_position_max_abs_difference"] == pytest.approx(0.07, abs=0.005)
    assert wave["crest_position_rms_difference"] == pytest.approx(0.07 * math.sqrt(np.mean(t**2)), abs=0.003)
    assert m["breaking_onset"] == {"a": None, "b": None, "time_difference": None, "position_difference": None}
    assert m["dam_break_front"] is None
    # gauges: the b - a of two known solitary waves at each gauge, over every step of a
    tg = np.arange(0, 1.0 + 1e-9, 0.01)

    def solitary(height, speed, x):
        return height / np.cosh(math.sqrt(3 * height / (4 * 0.2**3)) * (x - 0.5 - speed * tg)) ** 2

    for g in m["gauges"]:
        d = solitary(HEIGHT_B, SPEED_B, g["x"]) - solitary(HEIGHT_A, SPEED_A, g["x"])
        # b is sampled every 0.0075 s and interpolated linearly onto a's steps: (c dt)^2 / 8 eta''
        assert g["max_abs_difference"] == pytest.approx(np.abs(d).max(), abs=1e-4)
        assert g["rms_difference"] == pytest.approx(np.sqrt(np.mean(d**2)), abs=5e-5)
    assert [g["name"] for g in m["gauges"]] == ["gauge0", "gauge1", "gauge2", "gauge3"]


def test_results_are_written_as_json_markdown_and_figures(runs, tmp_path):
    out = tmp_path / "new" / "cmp"
    m = compare_files(*runs, out)
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(m))
    summary = (out / "summary.md").read_text()
    assert "plunger: celerity" in summary and "1.73" in summary and "1.8" in summary
    assert m["figures"] == ["eta_xt.png", "crest_paths.png", "gauges.png"]
    for name in m["figures"]:
        img = matplotlib.image.imread(out / name)
        assert img.shape[0] > 300 and np.std(img[..., :3]) > 0.05, name


def test_a_file_against_itself_differs_by_nothing(runs, tmp_path):
    m = compare_files(runs[0], runs[0], tmp_path)
    assert m["eta"]["rms_difference"] == 0.0 and m["eta"]["max_abs_difference"] == 0.0
    assert m["waves"][0]["celerity"]["difference"] == 0.0
    assert all(g["max_abs_difference"] == 0.0 for g in m["gauges"])


def test_different_cases_are_refused_with_the_keys_that_differ(runs, tmp_path):
    other = write_run(tmp_path / "c.nc", plunging("wave.0.height=0.3", "water.viscosity=2e-6"),
                      solitary_surface(0.2, HEIGHT_A, 0.2, SPEED_A, 0.5))  # fmt: skip
    with pytest.raises(UserError) as err:
        compare_files(runs[0], other, tmp_path / "cmp")
    message = str(err.value)
    assert "different cases" in message and "--allow-different-cases" in message
    assert "wave.0.height: 0.24 vs 0.3" in message and "water.viscosity: 1e-06 vs 2e-06" in message
    assert not (tmp_path / "cmp").exists()
    m = compare_files(runs[0], other, tmp_path / "cmp", allow_different_cases=True)
    assert not m["same_case"]
    assert {d["key"] for d in m["case_differences"]} == {"wave.0.height", "water.viscosity"}


def test_a_finer_grid_is_interpolated_onto_the_coarser_one(runs, tmp_path):
    fine = write_run(tmp_path / "fine.nc", plunging("domain.cell_size=0.005"),
                     solitary_surface(0.2, HEIGHT_A, 0.2, SPEED_A, 0.5))  # fmt: skip
    m = compare_files(runs[0], fine, tmp_path / "cmp", allow_different_cases=True)
    assert m["grid"] == {"identical": False, "regridded": "b", "cell_size": {"a": 0.01, "b": 0.005}}
    # the same surface on both grids: what is left is linear interpolation, h^2 / 8 eta''
    assert m["eta"]["max_abs_difference"] < 1e-4
    assert m["waves"][0]["celerity"]["difference"] == pytest.approx(0.0, abs=2e-3)


def test_frames_at_other_times_are_interpolated_onto_the_sparser_ones(runs, tmp_path):
    dense = write_run(tmp_path / "dense.nc", plunging("output.interval=0.02"),
                      solitary_surface(0.2, HEIGHT_A, 0.2, SPEED_A, 0.5))  # fmt: skip
    m = compare_files(runs[0], dense, tmp_path / "cmp", allow_different_cases=True)
    assert m["time"]["frames"] == 21  # a's frames, every 0.05 s; b's are interpolated onto them
    # linear interpolation in time of a crest moving 0.0346 m between b's frames
    assert 0.0 < m["eta"]["max_abs_difference"] < 2e-3
    assert m["waves"][0]["celerity"]["difference"] == pytest.approx(0.0, abs=2e-3)


def test_frames_on_a_time_are_taken_as_they_are_and_others_interpolated():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    da = xr.DataArray([[1.0, 2.0], [np.nan, 4.0], [3.0, 6.0], [5.0, 8.0]], dims=("time", "x"), coords={"time": t})
    out = at_times(da, np.array([0.0, 0.2, 0.25]))
    # next to a missing value (a dry column) an exact frame keeps its value
    np.testing.assert_array_equal(out.values[:2], [[1.0, 2.0], [3.0, 6.0]])
    np.testing.assert_allclose(out.values[2], [4.0, 7.0])
    # over the overlap 0.05..0.3 s, the sparser frames are those of the shorter run
    short = xr.DataArray([0.0, 1.0, 2.0], dims="time", coords={"time": [0.05, 0.25, 0.5]})
    np.testing.assert_allclose(common_times(da, short), [0.05, 0.25])
    np.testing.assert_allclose(common_times(da, da), t)
    with pytest.raises(UserError, match="share no time"):
        common_times(da, short.assign_coords(time=[0.5, 0.6, 0.7]))


def test_bad_inputs_are_user_errors(runs, tmp_path):
    a, _ = runs
    with pytest.raises(UserError, match="not found"):
        compare_files(a, tmp_path / "missing.nc", tmp_path / "cmp")
    plain = tmp_path / "plain.nc"
    with netCDF4.Dataset(plain, "w") as nc:
        nc.createDimension("time", 1)
    with pytest.raises(UserError, match="not a gridwaves output file"):
        compare_files(a, plain, tmp_path / "cmp")
    text = tmp_path / "notes.txt"
    text.write_text("not netcdf")
    with pytest.raises(UserError, match="not a readable NetCDF file"):
        compare_files(text, a, tmp_path / "cmp")
    with pytest.raises(UserError, match="is not a folder"):
        compare_files(a, a, text)
