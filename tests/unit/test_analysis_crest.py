"""Crest tracking and celerity recover the speed of synthetic crests, not the forcing's.

Each file holds a solitary crest that runs at a speed other than the case's wave
celerity (2 m/s in plunging_2d), so a result equal to the truth was measured.
"""

import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.analysis import celerity, crest_height, crest_path
from gridwaves.case import case_from_toml, load_case
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface, write_run

CASES = Path(__file__).resolve().parents[2] / "cases"
CELL = 0.01
SPEED, HEIGHT = 1.73, 0.12
# a second wave of the case, running back from the far end at its own speed
BACKWARD = """
[[wave]]
name = "back"
height = 0.1
depth = 0.2
celerity = 1.6
direction = 180.0
origin = [6.0, 0.0]
x_shoal = 0.5
start_time = 0.2
"""
BACK_SPEED, BACK_HEIGHT = 1.45, 0.09


@pytest.fixture(scope="module")
def two_waves(tmp_path_factory):
    """plunging_2d plus a wave running towards -x that starts at t = 0.2 s."""
    text = (CASES / "plunging_2d.toml").read_text() + BACKWARD
    case = case_from_toml(text.replace("duration = 3.0", "duration = 1.0").replace("max_dt = 0.005", "max_dt = 0.01"))
    forward = solitary_surface(0.2, HEIGHT, 0.2, SPEED, 0.5)
    # at x' = 0.5 from x = 6 when it starts at t = 0.2 s
    backward = solitary_surface(0.2, BACK_HEIGHT, 0.2, BACK_SPEED, 0.5 - 0.2 * BACK_SPEED, direction=180.0,
                                origin=(6.0, 0.0))  # fmt: skip

    def indicator(t, x, y, z):
        # the backward wave only exists from its start_time on
        rise = backward(t, x, y, z) - (z - 0.2) if t >= 0.2 - 1e-9 else 0.0
        return forward(t, x, y, z) + rise

    path = write_run(tmp_path_factory.mktemp("crest") / "two.nc", case, indicator)
    return xr.open_dataset(path).load()


def test_crest_path_follows_the_crest_to_a_fraction_of_a_cell(two_waves):
    path = crest_path(two_waves, 0)
    t = path["t"].values
    assert path.attrs["units"] == "m" and path.name == "crest_position"
    np.testing.assert_allclose(path.values, 0.5 + SPEED * t, atol=0.2 * CELL)


def test_celerity_is_the_crest_speed_not_the_forcing_speed(two_waves):
    c = celerity(two_waves, "plunger")
    assert c.item() == pytest.approx(SPEED, rel=2e-3)
    assert c.attrs["units"] == "m s-1" and c.attrs["samples"] == two_waves.sizes["time"]
    assert c.attrs["intercept"] == pytest.approx(0.5, abs=0.2 * CELL)


def test_crest_height_is_the_crest_eta(two_waves):
    np.testing.assert_allclose(crest_height(two_waves, 0).values, HEIGHT, rtol=2e-3)


def test_a_backward_wave_is_tracked_along_its_own_direction_from_its_start(two_waves):
    path = crest_path(two_waves, "back")
    t = path["t"].values
    before = t < 0.2 - 1e-9
    assert np.isnan(path.values[before]).all()  # no crest before the wave starts
    # distance along travel: from x = 6 towards -x, starting at x_shoal = 0.5 at t = 0.2 s
    np.testing.assert_allclose(path.values[~before], 0.5 + BACK_SPEED * (t[~before] - 0.2), atol=0.2 * CELL)
    assert two_waves.gridwaves.celerity("back").item() == pytest.approx(BACK_SPEED, rel=2e-3)
    np.testing.assert_allclose(two_waves.gridwaves.crest_height(1).values[~before], BACK_HEIGHT, rtol=2e-3)


def test_celerity_can_be_fitted_over_part_of_the_track(two_waves):
    c = two_waves.gridwaves.celerity(0, start=0.5)
    assert c.attrs["start"] == pytest.approx(0.5) and c.attrs["samples"] == 11
    assert c.item() == pytest.approx(SPEED, rel=2e-3)


def test_a_crest_that_falls_far_behind_the_forcing_is_still_followed(tmp_path):
    """At half the forcing speed the crest ends 1 m behind the forcing crest, beyond the
    search window around it: the track keeps up because it starts from the last crest."""
    case = load_case(CASES / "plunging_2d.toml", ["time.duration=1.0", "time.max_dt=0.01", 'output.fields=["eta"]'])
    ds = xr.open_dataset(write_run(tmp_path / "slow.nc", case, solitary_surface(0.2, HEIGHT, 0.2, 1.0, 0.5))).load()
    path = ds.gridwaves.crest_path()
    np.testing.assert_allclose(path.values, 0.5 + 1.0 * path["t"].values, atol=0.2 * CELL)
    assert ds.gridwaves.celerity().item() == pytest.approx(1.0, rel=2e-3)


def test_an_oblique_crest_in_3d_is_tracked_along_its_direction(tmp_path):
    case = case_from_toml("""
        [domain]
        dimensions = 3
        length = 2.0
        width = 1.0
        height = 0.2
        cell_size = 0.02
        [water]
        level = 0.1
        [[wave]]
        height = 0.05
        celerity = 1.0
        direction = 30.0
        origin = [0.2, 0.2]
        x_shoal = 0.2
        [time]
        duration = 0.8
        max_dt = 0.02
        [output]
        interval = 0.08
        fields = ["eta"]
    """)
    speed = 0.9
    surface = solitary_surface(0.1, 0.05, 0.1, speed, 0.2, direction=30.0, origin=(0.2, 0.2))
    ds = xr.open_dataset(write_run(tmp_path / "oblique.nc", case, surface)).load()
    path = ds.gridwaves.crest_path()
    np.testing.assert_allclose(path.values, 0.2 + speed * path["t"].values, atol=0.25 * 0.02)
    assert ds.gridwaves.celerity().item() == pytest.approx(speed, rel=5e-3)
    # the profile along the line of travel is the solitary wave in its own coordinate
    line = ds.gridwaves.along_wave("eta")
    assert line.dims == ("time", "along")
    a = math.sqrt(3 * 0.05 / (4 * 0.1**3))
    s, t = line["along"].values, line["t"].values
    expected = 0.05 / np.cosh(a * (s[None, :] - 0.2 - speed * t[:, None])) ** 2
    np.testing.assert_allclose(line.values, expected, atol=5e-4)  # bilinear interpolation, h^2/8 eta''


def test_asking_for_a_wave_the_case_lacks_is_a_user_error(two_waves, tmp_path):
    with pytest.raises(UserError, match="2 wave"):
        crest_path(two_waves, 2)
    with pytest.raises(UserError, match="no wave named 'swell'.*plunger, back"):
        crest_path(two_waves, "swell")
    case = load_case(CASES / "dam_break_2d.toml", ["time.duration=0.01"])
    dam = xr.open_dataset(write_run(tmp_path / "dam.nc", case, lambda t, x, y, z: np.maximum(x - 0.1, z - 0.2)))
    with pytest.raises(UserError, match="no \\[\\[wave\\]\\]"):
        dam.gridwaves.celerity()
