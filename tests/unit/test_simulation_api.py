"""gridwaves.Simulation from Python: what run() returns, callback schedules, wave edits
validated by the case schema, split runs and reset."""

import numpy as np
import pytest

import gridwaves
from gridwaves.case import load_case
from gridwaves.errors import UserError
from gridwaves.synthetic import PrescribedSolver, solitary_surface
from gridwaves.schedules import Frames
from tests.conftest import CASES

PLUNGING = ["domain.cell_size=0.04", "time.duration=0.6", "output.interval=0.1"]


def prescribed(interval=0.05, max_dt=0.01):
    case = load_case(CASES / "plunging_2d.toml", ["domain.cell_size=0.04", "time.duration=0.5",
                                                   f"output.interval={interval}", f"time.max_dt={max_dt}"])  # fmt: skip
    surface = solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2)
    return gridwaves.Simulation(case, solver=PrescribedSolver(case, surface))


def test_run_returns_the_frames_in_memory_and_leaves_no_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sim = prescribed()
    ds = sim.run(until=0.2)
    t = (ds.time - ds.time[0]).dt.total_seconds().values
    np.testing.assert_allclose(t, [0.0, 0.05, 0.1, 0.15, 0.2], atol=1e-9)
    assert ds.eta.dims == ("time", "y", "x") and float(ds.eta.max()) == pytest.approx(0.08, abs=0.02)
    assert sim.time == pytest.approx(0.2) and list(tmp_path.iterdir()) == []
    assert "controlling swells and breaking waves" in ds.attrs["references"]  # the seed paper
    # running on appends: the Dataset holds every frame since t = 0
    ds = sim.run(until=0.3)
    assert ds.sizes["time"] == 7


def test_the_end_of_a_run_is_a_frame_and_outputs_keep_their_own_interval(tmp_path):
    sim = prescribed()
    sim.add_output(tmp_path / "coarse.nc", fields=["eta"], interval=0.1)
    ds = sim.run(until=0.25)
    t = (ds.time - ds.time[0]).dt.total_seconds().values
    np.testing.assert_allclose(t, [0.0, 0.1, 0.2, 0.25], atol=1e-9)
    assert "u" not in ds and "eta" in ds


def test_callbacks_run_on_their_schedules_and_time_schedules_land_exactly():
    sim = prescribed(max_dt=0.007)
    calls = {"steps": [], "seconds": [], "frames": [], "before": []}
    sim.add_callback(lambda s: calls["steps"].append(s.step_index), every=4)
    sim.add_callback(lambda s: calls["seconds"].append(s.time), every=0.03)
    sim.add_callback(lambda s: calls["frames"].append(s.frame_index), every=Frames(2))
    before = sim.add_callback(lambda s: calls["before"].append(s.step_index), before_step=True)
    sim.run(until=0.1)
    assert calls["steps"] and all(n % 4 == 0 for n in calls["steps"]) and calls["steps"][0] == 0
    np.testing.assert_allclose(calls["seconds"], [0.0, 0.03, 0.06, 0.09], atol=1e-12)
    assert calls["frames"] == [0, 2]  # frames at 0, 0.05, 0.1 s
    assert calls["before"] == list(range(sim.step_index))
    before.remove()
    sim.run(until=0.2)
    assert len(calls["before"]) < sim.step_index  # no call after remove()


def test_a_schedule_that_means_nothing_is_refused():
    sim = prescribed()
    for bad in (0, -2, 0.0, "often", True):
        with pytest.raises(UserError, match="every"):
            sim.add_callback(print, every=bad)


@pytest.fixture(scope="module")
def plunging(cpu):
    return gridwaves.Simulation(CASES / "plunging_2d.toml", backend="grid", device=cpu, overrides=PLUNGING)


def test_bad_wave_edits_name_the_key_and_change_nothing(plunging):
    sim = plunging
    before = sim.waves
    with pytest.raises(UserError, match=r"wave\[0\]\.height"):
        sim.edit_wave(0, height=-0.1)
    with pytest.raises(UserError, match=r"wave\[0\].*unknown key 'hieght'"):
        sim.edit_wave(0, hieght=0.3)
    with pytest.raises(UserError, match="1 wave"):
        sim.edit_wave(1, height=0.3)
    with pytest.raises(UserError, match=r"wave\[1\]"):
        sim.add_wave(height=0.1)  # neither celerity nor omega
    assert sim.waves == before and sim.solver.waves == before
    sim.edit_wave(0, height=0.3, celerity=1.8)  # celerity replaces the table's omega
    assert sim.waves[0].height == 0.3 and sim.waves[0].celerity == 1.8
    assert "omega" not in sim.wave_tables()[0]
    sim.set_waves(before)
    assert sim.waves == before


def test_split_runs_and_a_reset_reproduce_one_run(cpu):
    whole = gridwaves.Simulation(CASES / "plunging_2d.toml", backend="grid", device=cpu, overrides=PLUNGING)
    one = whole.run(until=0.4)
    split = gridwaves.Simulation(CASES / "plunging_2d.toml", backend="grid", device=cpu, overrides=PLUNGING)
    split.run(until=0.2)
    two = split.run(until=0.4)
    np.testing.assert_array_equal(one.eta.values, two.eta.values)
    # a higher wave from t = 0.4 s changes what follows; reset goes back to t = 0 with it
    split.edit_wave(0, height=0.3)
    split.reset()
    assert split.time == 0.0 and split.waves[0].height == 0.3
    again = split.run(until=0.4)
    assert again.sizes["time"] == one.sizes["time"]
    assert np.nanmax(np.abs(again.eta.values[-1] - one.eta.values[-1])) > 1e-3
    assert np.array_equal(again.eta.values[0], one.eta.values[0], equal_nan=True)
