"""Breaking onset and the dam-break front, found where synthetic surfaces put them."""

import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.analysis import breaking_onset, dam_break_front
from gridwaves.analysis.validation import MARTIN_MOYCE_1952, column_scales, nondimensional_front
from gridwaves.case import load_case
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface, write_run

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "cases"
LIP = dict(x=(2.50, 2.56), z=(0.30, 0.33), appears=0.475)  # a lip over an air tube, from t = 0.5 s


def box(x, z, xr_, zr):
    """Signed distance-like indicator of a box: negative inside."""
    return np.maximum(np.maximum(xr_[0] - x, x - xr_[1]), np.maximum(zr[0] - z, z - zr[1]))


@pytest.fixture(scope="module")
def plunging_case():
    fields = 'output.fields=["eta", "h"]'
    return load_case(CASES / "plunging_2d.toml", ["time.duration=0.8", "time.max_dt=0.01", fields])


def write(tmp_path, case, indicator, name="run.nc"):
    return xr.open_dataset(write_run(tmp_path / name, case, indicator)).load()


def test_breaking_onset_is_the_first_frame_and_place_of_an_overturned_lip(plunging_case, tmp_path):
    swell = solitary_surface(0.2, 0.08, 0.2, 1.5, 1.0)

    def indicator(t, x, y, z):
        lip = box(x, z, LIP["x"], LIP["z"]) if t >= LIP["appears"] else np.inf
        return np.minimum(swell(t, x, y, z), lip)

    ds = write(tmp_path, plunging_case, indicator)
    onset = ds.gridwaves.breaking_onset()
    columns = np.count_nonzero((ds.x.values > LIP["x"][0]) & (ds.x.values < LIP["x"][1]))
    assert onset.time == pytest.approx(0.5) and onset.columns == columns == 6
    assert onset.x == pytest.approx(np.mean(LIP["x"]), abs=1e-9) and onset.y == 0.0
    assert breaking_onset(ds, min_columns=columns + 1) is None
    assert breaking_onset(ds, min_columns=columns) == onset


def test_a_swell_and_spray_over_a_dry_floor_do_not_break(tmp_path):
    # a dam break whose surge throws a drop ahead of itself: 2 crossings over dry floor
    case = load_case(CASES / "dam_break_2d.toml", ["time.duration=0.05", 'output.fields=["eta", "h"]'])

    def indicator(t, x, y, z):
        return np.minimum(box(x, z, (0.0, 0.1 + t), (0.0, 0.1)), box(x, z, (0.3, 0.31), (0.05, 0.06)))

    ds = write(tmp_path, case, indicator, "spray.nc")
    assert (ds.surface_crossings.sel(x=0.305, method="nearest") == 2).all()
    assert breaking_onset(ds) is None
    swell = load_case(CASES / "swell_2d.toml", ["time.duration=0.2"])
    ds = write(tmp_path, swell, solitary_surface(0.2, 0.1, 0.2, 2.0, 1.0), "swell.nc")
    assert ds.gridwaves.breaking_onset() is None


def front_indicator(front):
    """A surge on a dry floor: h = 0.2 sqrt(1 - x / x_f(t)) behind the front x_f(t)."""

    def indicator(t, x, y, z):
        xf = front(t)
        depth = 0.2 * np.sqrt(np.clip(1.0 - x / xf, 0.0, None))
        spray = box(x, z, (xf + 0.05, xf + 0.06), (0.04, 0.05))  # a drop ahead of the front
        return np.minimum(z - depth, spray)

    return indicator


def test_dam_break_front_is_the_surge_tip_within_a_cell(tmp_path):
    case = load_case(CASES / "dam_break_2d.toml", ["time.duration=0.15"])
    cell = case.spec.domain.cell_size
    speed = 1.2
    ds = write(tmp_path, case, front_indicator(lambda t: 0.1 + speed * t))
    front = dam_break_front(ds)
    assert front.attrs["units"] == "m" and front.attrs["threshold"] == 0.5 * cell
    truth = 0.1 + speed * front["t"].values
    np.testing.assert_array_less(np.abs(front.values - truth), cell)
    assert np.polyfit(front["t"].values, front.values, 1)[0] == pytest.approx(speed, rel=0.03)
    # a thicker threshold finds the front further back, where the surge is that deep
    deeper = ds.gridwaves.dam_break_front(threshold=0.05)
    np.testing.assert_allclose(deeper.values, truth * (1 - (0.05 / 0.2) ** 2), atol=cell)


def test_a_front_on_the_martin_moyce_curve_reads_back_as_their_table(tmp_path):
    """End to end in their variables: a synthetic surge that follows Table 2 exactly."""
    case = load_case(CASES / "dam_break_2d.toml", ["time.duration=0.3"])
    x0, a, n = column_scales(case)
    assert (x0, a, n) == (0.0, 0.1, pytest.approx(np.sqrt(2.0)))
    g = case.spec.domain.gravity
    T, Z = np.array(MARTIN_MOYCE_1952["T"]), np.array(MARTIN_MOYCE_1952["Z"])

    def table_front(t):
        return x0 + a * np.interp(n * t * np.sqrt(g / a), np.concatenate([[0.0], T]), np.concatenate([[1.0], Z]))

    ds = write(tmp_path, case, front_indicator(table_front))
    t_nd, z_nd = nondimensional_front(dam_break_front(ds), case)
    inside = (t_nd >= T[0]) & (t_nd <= T[-1])
    assert inside.sum() >= 20
    np.testing.assert_allclose(z_nd[inside], np.interp(t_nd[inside], T, Z), atol=case.spec.domain.cell_size / a)


def test_martin_moyce_table_matches_the_transcription_of_the_paper():
    # tests/data holds the table as transcribed from the paper, apart from the package's copy
    transcription = ROOT / "tests" / "data" / "martin_moyce_1952.md"
    rows = re.findall(r"^\|\s*([\d.]+)\s*\|\s*([\d.]+)\s*\|$", transcription.read_text(), flags=re.M)
    assert len(rows) == 15
    assert [float(r[0]) for r in rows] == list(MARTIN_MOYCE_1952["T"])
    assert [float(r[1]) for r in rows] == list(MARTIN_MOYCE_1952["Z"])


def test_events_need_their_fields(plunging_case, tmp_path):
    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.05", 'output.fields=["velocity"]'])
    ds = write(tmp_path, case, solitary_surface(0.2, 0.08, 0.2, 1.5, 1.0), "bare.nc")
    with pytest.raises(UserError, match="no surface_crossings: add 'eta'"):
        breaking_onset(ds)
    with pytest.raises(UserError, match="no h: add 'h'"):
        dam_break_front(ds)
    with pytest.raises(UserError, match="not a dam break"):
        column_scales(plunging_case)
