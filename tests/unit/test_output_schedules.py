"""Several outputs of one run ([[output]]): each its own fields, interval, region or slice and
time average, from one writer; the case checks them with messages that name the key."""

import numpy as np
import pytest
import xarray as xr
import xgcm

from gridwaves.case import load_case
from gridwaves.cli import main
from gridwaves.errors import UserError
from gridwaves.simulation import Simulation
from gridwaves.synthetic import PrescribedSolver, solitary_surface
from tests.conftest import CASES

SURFACE = solitary_surface(level=0.2, height=0.08, depth=0.2, speed=1.3, x0=1.2)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.2", "time.max_dt=0.01", "output.interval=0.01",
                                                  "domain.cell_size=0.05"])  # fmt: skip
    folder = tmp_path_factory.mktemp("schedules")
    sim = Simulation(case, solver=PrescribedSolver(case, SURFACE))
    sim.add_output(folder / "every_step.nc", fields=["eta", "velocity"])
    sim.add_output(folder / "mean.nc", fields=["eta", "h"], interval=0.05, average=True)
    sim.add_output(folder / "box.nc", fields=["eta", "velocity"], interval=0.02,
                   region={"min": [1.0, 0.05], "max": [2.0, 0.15]})  # fmt: skip
    sim.add_output(folder / "plane.nc", fields=["velocity"], interval=0.1, slice={"z": 0.12})
    sim.run(load=False)
    return {name: xr.open_dataset(folder / f"{name}.nc") for name in ("every_step", "mean", "box", "plane")}


def test_each_output_keeps_its_own_interval(run):
    steps = np.arange(21) * 10  # ms
    for name, every in (("every_step", 10), ("mean", 50), ("box", 20), ("plane", 100)):
        got = (run[name].time.values - run[name].time.values[0]) / np.timedelta64(1, "ms")
        np.testing.assert_allclose(got, steps[:: every // 10], atol=1e-6, err_msg=name)


def test_a_region_holds_the_cells_of_the_whole_tank_inside_it(run):
    whole, box = run["every_step"], run["box"]
    np.testing.assert_allclose(box.x.values[[0, -1]], [1.025, 1.975])
    np.testing.assert_allclose(box.z.values, [0.075, 0.125])
    expected = whole.sel(x=box.x, z=box.z, time=box.time)
    np.testing.assert_array_equal(box.eta.values, expected.eta.values)
    np.testing.assert_array_equal(box.u.values, expected.u.values)
    assert xgcm.Grid(box).axes["X"].coords == {"center": "x"}


def test_a_slice_is_the_plane_of_cells_nearest_to_it(run):
    plane = run["plane"]
    assert plane.sizes["z"] == 1 and plane.z.item() == pytest.approx(0.125)
    np.testing.assert_array_equal(plane.w.values, run["every_step"].w.sel(z=[0.125], time=plane.time).values)


def test_an_average_is_the_mean_over_the_steps_of_its_interval(run):
    mean, whole = run["mean"], run["every_step"]
    assert "surface_crossings" not in mean and mean.eta.attrs["cell_methods"] == "time: mean"
    assert mean.time.attrs["bounds"] == "time_bnds"
    for k in range(1, mean.sizes["time"]):
        start, end = mean.time_bnds.values[k]
        inside = whole.eta.sel(time=slice(start + np.timedelta64(1, "ms"), end))  # the steps ending in (start, end]
        assert inside.sizes["time"] == 5
        np.testing.assert_allclose(mean.eta.values[k], inside.mean("time").values, atol=1e-6)
    # frame 0 holds the initial state
    np.testing.assert_array_equal(mean.eta.values[0], whole.eta.values[0])


@pytest.mark.parametrize("keys, words", [
    ({"fields": ["particles"], "region": {"min": [1.0, 0.0], "max": [2.0, 0.2]}}, "particles are written whole"),
    ({"slice": {"y": 0.5}}, "a 2D case has no y"),
    ({"slice": {"x": 1.0, "z": 0.1}}, "give one of x, y, z"),
    ({"region": {"min": [3.2, 0.0], "max": [3.21, 0.2]}}, "no cell centre lies within"),
    ({"fields": ["eta"], "average": True, "slice": {"x": 9.0}}, "outside the domain"),
])  # fmt: skip
def test_add_output_names_what_does_not_fit(keys, words, tmp_path):
    case = load_case(CASES / "plunging_2d.toml", ["domain.cell_size=0.05"])
    sim = Simulation(case, solver=PrescribedSolver(case, SURFACE))
    with pytest.raises(UserError, match=words):
        sim.add_output(tmp_path / "x.nc", **keys)


LATER = """
[[output]]
name = "{name}"
{extra}
"""


@pytest.mark.parametrize("name, extra, words", [
    ("mid", "gauges = [[1.0]]", "output[1].gauges: belongs in the first [[output]] table"),
    ("mid", 'region = {min = [1.0], max = [2.0]}', "output[1].region.min: a 2D case takes (x, z) corners"),
    ("a b", "", "output[1].name: give each later [[output]] table a name"),
    ("mid", "average = 1", "output[1].average"),
    ("mid", 'fields = ["vorticity"]', "output[1].fields"),
])  # fmt: skip
def test_bad_output_tables_are_bad_input(name, extra, words, tmp_path, capsys):
    text = (CASES / "swell_2d.toml").read_text().replace("[output]", "[[output]]", 1)
    case = tmp_path / "c.toml"
    case.write_text(text + LATER.format(name=name, extra=extra))
    assert main(["check", str(case)]) == 2
    assert words in capsys.readouterr().err


def test_a_first_output_takes_no_region(tmp_path, capsys):
    assert main(["check", "swell_2d", "--set", "output.average=true"]) == 2
    assert "output.average: only a later [[output]] table takes it" in capsys.readouterr().err


def test_an_average_resumed_from_a_checkpoint_begins_again_there(run, tmp_path):
    from gridwaves.checkpoint import load_checkpoint, save_checkpoint

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", "time.max_dt=0.01", "output.interval=0.01",
                                                  "domain.cell_size=0.05"])  # fmt: skip
    checkpoint = tmp_path / "at_0.03.npz"

    def outputs(sim, resume=None):
        main = sim.add_output(tmp_path / "main.nc", fields=["eta"], resume=resume and resume[0])
        sim.add_output(tmp_path / "mean.nc", fields=["eta"], interval=0.05, average=True, resume=resume and resume[1])
        return main

    sim = Simulation(case, solver=PrescribedSolver(case, SURFACE))
    main = outputs(sim)
    sim.add_callback(lambda s: save_checkpoint(checkpoint, case, "grid", s.solver, s.driver_state(),
                                               main.writer.position()), every=0.03)  # fmt: skip
    sim.run(until=0.04, load=False)
    loaded = load_checkpoint(checkpoint)
    again = Simulation(case, solver=PrescribedSolver(case, SURFACE))
    outputs(again, [o["position"] for o in loaded["meta"]["driver"]["outputs"]])
    again.resume(loaded)
    again.run(load=False)
    mean = xr.open_dataset(tmp_path / "mean.nc")
    start, end = mean.time_bnds.values[1]
    assert (start - mean.time.values[0], end - mean.time.values[0]) == (np.timedelta64(30, "ms"), np.timedelta64(50, "ms"))
    whole = run["every_step"]
    inside = whole.eta.sel(time=slice(start + np.timedelta64(1, "ms"), end))
    assert inside.sizes["time"] == 2
    np.testing.assert_allclose(mean.eta.values[1], inside.mean("time").values, atol=1e-6)
