"""Wave response measures and breaker types, from files the real writer made of prescribed surfaces.

Each surface holds a solitary crest running at 1.5 m/s (the case's forcing runs at 2 m/s,
so a speed of 1.5 was measured, not copied) and, for the breaking ones, a lip over an air
tube that rides ahead of the crest from t = 0.5 s: long (a plunger), short (a spiller), or
far behind the crest (someone else's breaking). A beach case lifts the still water onto
a shore (a surger) or leaves it dry.
"""

import math

import numpy as np
import pytest
import xarray as xr

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.analysis.response import (BREAKER_TYPES, PLUNGE_CELLS, PLUNGE_FRACTION, WaveResponse, classify,
                                         measure_response)  # fmt: skip
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface, write_run
from tests.conftest import case_with

CELL = 0.02
LEVEL, HEIGHT, SPEED, X0 = 0.2, 0.08, 1.5, 0.5
LIP_FROM = 0.5  # s: the lip appears in the frame at t = 0.5 s
LIP_AHEAD = 0.6  # m ahead of the crest, 0.045 to 0.075 m above still water: below the crest, over air
BEACH = "bed.profile=[[0.0, 0.0], [4.0, 0.0], [6.0, 0.4]]"  # dry above z = 0.2 from x = 5 m on


def box(x, z, xr_, zr):
    return np.maximum(np.maximum(xr_[0] - x, x - xr_[1]), np.maximum(zr[0] - z, z - zr[1]))


def crest_at(t):
    return X0 + SPEED * t


def with_lip(length, height=HEIGHT, behind=None):
    """A solitary crest, plus from LIP_FROM on a lip ``length`` m long above air, LIP_AHEAD ahead of
    the crest (or ``behind`` m behind it)."""
    swell = solitary_surface(LEVEL, height, LEVEL, SPEED, X0)

    def indicator(t, x, y, z):
        water = swell(t, x, y, z)
        if t < LIP_FROM - 1e-9:
            return water
        start = crest_at(t) + LIP_AHEAD if behind is None else crest_at(t) - behind
        return np.minimum(water, box(x, z, (start, start + length), (LEVEL + 0.045, LEVEL + 0.075)))

    return indicator


@pytest.fixture(scope="module")
def flat_case():
    return case_with("plunging_2d.toml", f"domain.cell_size={CELL}", "time.duration=1.0", "time.max_dt=0.01",
                     'output.fields=["eta"]', "output.gauges=[]")  # fmt: skip


@pytest.fixture(scope="module")
def measured(flat_case, tmp_path_factory):
    """name -> WaveResponse of each prescribed surface on the flat bed."""
    d = tmp_path_factory.mktemp("response")
    surfaces = {
        "swell": solitary_surface(LEVEL, HEIGHT, LEVEL, SPEED, X0),
        "plunger": with_lip(5 * CELL),  # 0.10 m: 5 cells, 1.25 H
        "spiller": with_lip(1.5 * CELL),  # one or two cells
        "high_spiller": with_lip(5 * CELL, height=0.25),  # 0.10 m under a 0.25 m crest: 0.4 H
        "far_behind": with_lip(5 * CELL, behind=2.0),  # 2 m behind the crest: not this wave's
    }
    out = {}
    for name, indicator in surfaces.items():
        with xr.open_dataset(write_run(d / f"{name}.nc", flat_case, indicator)) as ds:
            out[name] = (measure_response(ds), measure_response(ds, at_x=1.2), measure_response(ds, "plunger"))
    return out


def test_every_type_is_recognised_and_only_where_it_is(measured):
    types = {name: r[0].breaker_type for name, r in measured.items()}
    assert types == {"swell": "none", "plunger": "plunging", "spiller": "spilling", "high_spiller": "spilling",
                     "far_behind": "none"}  # fmt: skip
    assert set(types.values()) <= set(BREAKER_TYPES)


def test_crest_speed_and_height_are_the_surfaces_not_the_forcings(measured):
    for name, (r, at, by_name) in measured.items():
        assert by_name == r and r.wave == "plunger" and r.cell_size == CELL
        assert r.crest_speed == pytest.approx(SPEED, rel=0.02), name
        expected = 0.25 if name == "high_spiller" else HEIGHT
        assert r.peak_crest_height == pytest.approx(expected, rel=0.02) and r.crest_height == r.peak_crest_height
        assert r.at_x is None and at.at_x == 1.2
        assert at.crest_height == pytest.approx(expected, rel=0.03)  # the crest passes x = 1.2 m at t = 0.47 s


def test_breaking_onset_place_time_and_extent(measured):
    plunger, spiller, swell = measured["plunger"][0], measured["spiller"][0], measured["swell"][0]
    assert plunger.breaks and plunger.break_t == pytest.approx(LIP_FROM)
    # the lip's columns at t = 0.5 s: from crest + 0.6 m, 0.10 m long
    assert plunger.break_x == pytest.approx(crest_at(LIP_FROM) + LIP_AHEAD + 0.05, abs=CELL)
    assert plunger.overturned_extent == pytest.approx(5 * CELL, abs=CELL + 1e-9)
    assert CELL <= spiller.overturned_extent <= 2 * CELL and spiller.break_t == plunger.break_t
    assert not swell.breaks and swell.break_x is None and swell.overturned_extent == 0.0 and swell.runup is None
    assert measured["far_behind"][0].break_t is None


def test_classification_thresholds():
    cell, h = 0.01, 0.1
    plunge = max(PLUNGE_CELLS * cell, PLUNGE_FRACTION * h)
    assert classify(True, plunge, h, None, cell) == "plunging"
    assert classify(True, 0.99 * plunge, h, None, cell) == "spilling"
    assert classify(True, 0.2, 0.3, 0.5, 0.1) == "spilling"  # 2 cells is not a resolved tube
    assert classify(False, 0.0, h, None, cell) == "none"
    assert classify(False, 0.0, h, 0.03, cell) == "surging"
    assert classify(False, 0.0, h, 0.01, cell) == "none"  # run-up below 0.2 H
    assert classify(False, 0.0, math.nan, 0.0, cell) == "none"


def rising(lift):
    """A crest on still water that rises by ``lift`` m over the run (a beach case floods its shore)."""
    swell = solitary_surface(LEVEL, HEIGHT, LEVEL, SPEED, X0)

    def indicator(t, x, y, z):
        return swell(t, x, y, z) - lift * t

    return indicator


@pytest.mark.parametrize("lift, expected", [(0.06, "surging"), (0.0, "none")])
def test_run_up_on_a_shore_is_a_surge(tmp_path, lift, expected):
    case = case_with("plunging_2d.toml", f"domain.cell_size={CELL}", "time.duration=1.0", "time.max_dt=0.01",
                     'output.fields=["eta"]', "output.gauges=[]", BEACH)  # fmt: skip
    with xr.open_dataset(write_run(tmp_path / "beach.nc", case, rising(lift))) as ds:
        r = measure_response(ds)
    assert r.breaker_type == expected and not r.breaks
    # the water's edge climbs the bed to still water + lift: eta there is the lift, to a cell
    assert r.runup == pytest.approx(lift, abs=CELL)


def test_water_run_up_a_shore_is_run_up_not_the_crest(tmp_path):
    """A 2 cm film over the shore from x = 5 to 5.6 m stands 0.14 m above still water at its top,
    higher than the 0.08 m crest: it is the run-up, and the crest stays the wave's. The forcing runs at
    6 m/s, so that the stretch the crest is looked for in reaches the shore from t = 0.75 s."""
    case = case_with("plunging_2d.toml", f"domain.cell_size={CELL}", "time.duration=1.0", "time.max_dt=0.01",
                     'output.fields=["eta"]', "output.gauges=[]", BEACH, "wave.0.omega=0.006")  # fmt: skip
    swell = solitary_surface(LEVEL, HEIGHT, LEVEL, SPEED, X0)

    def indicator(t, x, y, z):
        bed = np.clip(0.2 * (x - 4.0), 0.0, None)
        return np.minimum(swell(t, x, y, z), box(x, z - bed, (5.0, 5.6), (-1.0, 0.02)))

    with xr.open_dataset(write_run(tmp_path / "film.nc", case, indicator)) as ds:
        r = measure_response(ds)
    assert r.peak_crest_height == pytest.approx(HEIGHT, rel=0.02) and r.crest_speed == pytest.approx(SPEED, rel=0.02)
    assert r.runup == pytest.approx(0.2 * (5.6 - 4.0) + 0.02 - LEVEL, abs=CELL) and r.breaker_type == "surging"


def test_record_is_json_friendly_and_bad_input_is_refused(measured, flat_case, tmp_path):
    record = measured["swell"][0].as_record()
    assert record["break_t"] is None and record["breaker_type"] == "none" and set(record) == set(
        WaveResponse.__dataclass_fields__)
    bare = case_with("plunging_2d.toml", "time.duration=0.05", 'output.fields=["velocity"]', "output.gauges=[]")
    with xr.open_dataset(write_run(tmp_path / "bare.nc", bare, rising(0.0))) as ds:
        with pytest.raises(UserError, match="add 'eta' to output.fields"):
            measure_response(ds)
    with xr.open_dataset(write_run(tmp_path / "w.nc", flat_case, rising(0.0))) as ds:
        assert ds.gridwaves.response(at_x=1.0) == measure_response(ds, 0, 1.0)
        with pytest.raises(UserError, match="wave 3: the case has 1 wave"):
            measure_response(ds, wave=3)


def test_a_hump_left_behind_by_a_faster_forcing_is_the_waves_crest(tmp_path):
    """Forcing at 4 m/s over water whose hump, 2 cm high, runs at 1 m/s: the crest is the water's, far behind
    the forcing, and lower than the 0.1 H that crest_path asks of a crest."""
    case = case_with("plunging_2d.toml", f"domain.cell_size={CELL}", "time.duration=1.0", "time.max_dt=0.01",
                     'output.fields=["eta"]', "output.gauges=[]", "wave.0.omega=0.004")  # fmt: skip
    with xr.open_dataset(write_run(tmp_path / "slow.nc", case, solitary_surface(LEVEL, 0.02, LEVEL, 1.0, 0.6))) as ds:
        r = measure_response(ds)
        assert np.isnan(ds.gridwaves.celerity().item())
    assert r.crest_speed == pytest.approx(1.0, rel=0.02) and r.peak_crest_height == pytest.approx(0.02, rel=0.03)
    assert r.breaker_type == "none"
