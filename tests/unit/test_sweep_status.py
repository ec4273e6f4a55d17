"""A member's outcome from its output file, written by the real writer from prescribed surfaces."""

import numpy as np
import pytest

from gridwaves.synthetic import solitary_surface, write_run
from gridwaves.sweep import status as S
from tests.conftest import case_with

DURATION = 0.2


def small_case(duration=DURATION):
    return case_with("plunging_2d.toml", "domain.cell_size=0.02", f"time.duration={duration}", "output.interval=0.1",
                     'output.fields=["eta"]', "output.gauges=[]")  # fmt: skip


def overturning(level, x0, x1, t_from):
    """Still water at ``level`` and, from ``t_from`` on, a lip of water over an air tube for x in [x0, x1]:
    three surface crossings over a wet floor there."""

    def indicator(t, x, y, z):
        phi = (z - level) + 0.0 * x
        if t < t_from - 1e-9:
            return phi
        lip = (x >= x0) & (x <= x1) & (z > level + 0.04) & (z < level + 0.08)
        return np.where(lip, -0.01, phi)

    return indicator


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("status")
    case = small_case()
    level = case.spec.water.level
    swell = write_run(d / "swell.nc", case, solitary_surface(level, 0.05, level, 1.5, 1.0))
    broke = write_run(d / "broke.nc", case, overturning(level, 2.0, 2.3, 0.1))
    short = write_run(d / "short.nc", small_case(DURATION / 2), solitary_surface(level, 0.05, level, 1.5, 1.0))
    return {"swell": swell, "broke": broke, "short": short}


def test_smooth_swell_to_the_duration_is_completed(files):
    info = S.inspect_output(files["swell"], DURATION)
    assert info["complete"] and info["frames"] == 3 and info["simulated_time"] == pytest.approx(DURATION)
    assert info["breaking_onset"] is None
    assert info["steps"] == 40  # max_dt 0.005 s over 0.2 s
    assert S.outcome_of(info) == S.COMPLETED


def test_overturned_surface_is_broke_with_its_onset(files):
    info = S.inspect_output(files["broke"], DURATION)
    assert S.outcome_of(info) == S.BROKE
    onset = info["breaking_onset"]
    assert onset["time"] == pytest.approx(0.1)
    assert 2.0 <= onset["x"] <= 2.3 and onset["columns"] >= 10


def test_file_short_of_the_duration_is_not_complete(files):
    info = S.inspect_output(files["short"], DURATION)
    assert not info["complete"] and info["simulated_time"] == pytest.approx(DURATION / 2)
    assert S.outcome_of(info) is None
    # a record claiming completion does not survive a file that stops short
    assert not S.is_finished({"status": S.COMPLETED}, files["short"], DURATION)
    assert S.is_finished({"status": S.COMPLETED}, files["swell"], DURATION)


def test_which_records_need_no_rerun(files, tmp_path):
    assert S.is_finished({"status": S.BROKE}, files["broke"], DURATION)
    assert S.is_finished({"status": S.UNSTABLE}, files["short"], DURATION)  # its frames stop where it blew up
    assert not S.is_finished({"status": S.UNSTABLE}, tmp_path / "gone.nc", DURATION)
    assert not S.is_finished({"status": S.COMPLETED}, tmp_path / "gone.nc", DURATION)
    assert not S.is_finished({"status": S.FAILED}, files["swell"], DURATION)
    assert not S.is_finished(None, files["swell"], DURATION)


def test_records_round_trip_and_bad_ones_read_as_missing(tmp_path):
    path = tmp_path / "m.json"
    S.write_record(path, {"status": S.UNSTABLE, "reason": "NaN in velocity", "steps": np.int64(12)})
    assert S.read_record(path) == {"status": S.UNSTABLE, "reason": "NaN in velocity", "steps": 12}
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    path.write_text('{"status": "exploded"}')
    assert S.read_record(path) is None
    path.write_text('{"status": "compl')
    assert S.read_record(path) is None
    assert S.read_record(tmp_path / "none.json") is None


def test_cost_leaves_out_the_first_output_interval():
    # the first interval (kernel compilation) took 10 s, then 2 s per simulated second
    assert S.wall_per_simulated_second([0.0, 1.0, 2.0, 3.0], [0.0, 10.0, 12.0, 14.0]) == pytest.approx(2.0)
    assert S.wall_per_simulated_second([0.0, 0.5], [0.0, 3.0]) == pytest.approx(6.0)
    assert np.isnan(S.wall_per_simulated_second([0.0], [0.1]))
