"""Live control: a control file replaces the waves from the next step, bad files are
reported and ignored, and the replay case reproduces the controlled run."""

import netCDF4
import numpy as np
import pytest
import xarray as xr

from gridwaves.analysis import seconds
from gridwaves.case import load_case
from gridwaves.control import LiveControl, gated_curve
from gridwaves.simulation import Simulation
from gridwaves.waves import polyline_value
from tests.conftest import CASES

SMALL = ["domain.cell_size=0.04", "time.duration=1.0"]
CHANGE_AT = 0.4  # s


class FakeSolver:
    """What LiveControl needs of a solver: the time and set_waves."""

    def __init__(self):
        self.time = 0.0
        self.applied = []

    def set_waves(self, waves):
        self.applied.append(waves)


@pytest.fixture
def case():
    return load_case(CASES / "plunging_2d.toml", SMALL)


def edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_a_missing_control_file_is_written_with_the_case_waves_and_changes_nothing(case, tmp_path):
    path = tmp_path / "live.toml"
    control = LiveControl(path, case, interval=0.0)
    solver = FakeSolver()
    control(solver)
    assert path.exists() and "[[wave]]" in path.read_text() and 'name = "plunger"' in path.read_text()
    assert solver.applied == [] and control.changes == []


def test_a_change_applies_from_the_next_step_and_bad_files_are_reported_and_ignored(case, tmp_path, capsys):
    path = tmp_path / "live.toml"
    control = LiveControl(path, case, interval=0.0)
    solver = FakeSolver()
    control(solver)
    solver.time = 0.2
    edit(path, "height = 0.24", "height = 0.3")
    control(solver)
    (waves,) = solver.applied
    assert waves[0].height == 0.3 and waves[0].x_break == 2.5
    assert "t = 0.2 s" in capsys.readouterr().err
    good = path.read_text()
    for bad, needle in ((good.replace("height = 0.3", "height = -1.0"), "wave[0].height: Input should be greater"),
                        (good.replace("[[wave]]", "[[wave"), "not valid TOML"),
                        ('title = "no"\n', "only [[wave]] tables belong in a control file; found title"),
                        ("", "no [[wave]] tables (write wave = [] to remove every wave)")):  # fmt: skip
        solver.time += 0.1
        path.write_text(bad)
        control(solver)
        err = capsys.readouterr().err
        assert needle in err and "keeping the previous waves" in err, err
        assert err.count("\n") == 1 and "Traceback" not in err  # one line
        assert len(solver.applied) == 1  # the run goes on with the waves it had
    path.write_text("wave = []\n")
    control(solver)
    assert solver.applied[-1] == () and len(control.changes) == 2


def test_a_retry_that_goes_back_in_time_applies_the_file_again_from_there(case, tmp_path):
    path = tmp_path / "live.toml"
    control = LiveControl(path, case, interval=0.0)
    solver = FakeSolver()
    for t in (0.0, 0.05, 0.1, 0.15):
        solver.time = t
        control(solver)
    edit(path, "height = 0.24", "height = 0.3")
    solver.time = 0.2
    control(solver)
    assert [sw.time for sw, _, _ in control.changes] == [0.2]
    # the driver restores the state of the frame at t = 0.1 s (and its waves) and steps on
    solver.time = 0.1
    control(solver)
    (switch, description, _), = control.changes
    assert switch.time == 0.1 and switch.step == pytest.approx(0.05) and "height 0.24 -> 0.3" in description
    assert len(solver.applied) == 2 and solver.applied[-1][0].height == 0.3
    assert [s.label for s in control.segments if s.on is None and s.off is switch] == ["plunger"]


def test_gated_curve_follows_the_curve_inside_the_gate_and_is_zero_outside():
    curve = [[0.0, 0.0], [0.3, 1.0], [1.0, 0.5]]
    points = gated_curve(curve, on=(0.2, 0.22), off=(0.8, 0.82))
    for tau in (0.22, 0.25, 0.3, 0.5, 0.79, 0.8):
        assert polyline_value(points, tau) == pytest.approx(polyline_value(curve, tau))
    for tau in (0.0, 0.1, 0.2, 0.82, 2.0):
        assert polyline_value(points, tau) == 0.0
    assert gated_curve(None, off=(0.5, 0.6)) == [[0.5, 1.0], [0.6, 0.0]]


def run_file(case, path, cpu, before_step=()):
    sim = Simulation(case, "grid", cpu)
    sim.add_output(path)
    for fn in before_step:
        sim.add_callback(fn, before_step=True)
    sim.run(load=False)
    return xr.open_dataset(path)


def test_replaying_the_exported_case_reproduces_the_controlled_run(case, cpu, tmp_path):
    path = tmp_path / "live.toml"
    control = LiveControl(path, case, tmp_path / "controlled.nc", interval=0.0)

    def user(solver):
        """Edits the control file when the run reaches CHANGE_AT (the user's hand, on cue)."""
        if solver.time >= CHANGE_AT - 1e-9 and not user.done:
            edit(path, "height = 0.24", "height = 0.3")
            user.done = True

    user.done = False
    controlled = run_file(case, tmp_path / "controlled.nc", cpu, [user, control])
    replay = load_case(control.write_replay(tmp_path / "replay.toml"))
    replayed = run_file(replay, tmp_path / "replayed.nc", cpu)
    plain = run_file(case, tmp_path / "plain.nc", cpu)

    (switch, description, _), = control.changes
    assert switch.time == pytest.approx(CHANGE_AT) and "height 0.24 -> 0.3" in description
    assert [w.name for w in replay.spec.wave] == ["plunger (until 0.4 s)", "plunger (from 0.4 s)"]
    eta = {name: ds.eta.values for name, ds in (("c", controlled), ("r", replayed), ("p", plain))}
    # the change made a difference, and the replay makes the same one
    before = seconds(controlled) <= CHANGE_AT + 1e-9
    assert np.nanmax(np.abs(eta["c"][before] - eta["p"][before])) == 0.0
    assert np.nanmax(np.abs(eta["c"][-1] - eta["p"][-1])) > 0.005
    np.testing.assert_allclose(eta["r"], eta["c"], rtol=0, atol=1e-6)
    assert np.array_equal(np.isnan(eta["r"]), np.isnan(eta["c"]))
    with netCDF4.Dataset(tmp_path / "controlled.nc") as ds:
        assert "live control: t = 0.4 s" in ds.history and "height 0.24 -> 0.3" in ds.history
