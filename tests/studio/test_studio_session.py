"""The studio without a browser: the controls' units and ranges come from the schema, and
the session adds, removes and restarts as a user asks, pausing where it is told to."""

import subprocess
import sys
import time

import pytest

from gridwaves.case import Curves, WaveSpec, load_case
from gridwaves.errors import UserError
from gridwaves.studio.panels import describe_field
from tests.conftest import CASES

SMALL = ["domain.cell_size=0.04", "time.duration=0.3"]


def test_each_wave_control_names_the_unit_and_range_of_its_schema_field():
    assert describe_field(WaveSpec, "height")[:2] == ("m", "> 0")
    assert describe_field(WaveSpec, "celerity")[:2] == ("m s-1", "any value; empty: the default")
    assert describe_field(WaveSpec, "start_time")[:2] == ("s", ">= 0")
    assert describe_field(WaveSpec, "direction")[:2] == ("degrees", ">= -360, <= 360")
    assert describe_field(WaveSpec, "lambda_z")[0] == "s-2"
    assert describe_field(Curves, "height")[2] == "factor on H"


def _wait(condition, what, timeout_s=60):
    end = time.perf_counter() + timeout_s
    while not condition():
        assert time.perf_counter() < end, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_the_session_steps_a_frame_adds_and_removes_waves_and_restarts_with_them():
    from gridwaves.studio.session import Session

    session = Session(load_case(CASES / "plunging_2d.toml", SMALL), "grid", "cpu")
    try:
        _wait(lambda: session.latest is not None, "the first frame")
        assert session.time == 0.0 and session.status == "paused"
        session.step_frame()
        _wait(lambda: session.status == "paused" and session.latest.time > 0, "one frame")
        assert session.time == pytest.approx(session.case.spec.output.interval)

        index = session.add_wave()
        assert index == 1 and session.waves[1]["start_time"] == pytest.approx(session.time)
        with pytest.raises(UserError, match=r"wave\[1\]\.direction: a 2D case takes direction 0 or 180"):
            session.replace_wave(1, {**session.waves[1], "direction": 45.0})
        with pytest.raises(UserError, match="no wave 5"):
            session.remove_wave(5)
        session.replace_wave(1, {**session.waves[1], "height": 0.1})
        session.remove_wave(0)
        assert [t["height"] for t in session.waves] == [0.1]
        session.step_frame()
        _wait(lambda: session.status == "paused" and len(session.solver_waves) == 1, "the new list in the solver")
        assert session.solver_waves[0].height == 0.1

        session.reset()
        _wait(lambda: session.time == 0.0 and session.latest.time == 0.0, "the restart")
        assert [w.height for w in session.case.spec.wave] == [0.1] and session.control.changes == []
        session.play()
        _wait(lambda: session.status.startswith("finished"), "the end of the run")
        assert session.time == pytest.approx(0.3)
    finally:
        session.close()


def test_the_studio_command_reports_a_missing_case_in_one_line():
    proc = subprocess.run([sys.executable, "-m", "gridwaves", "studio", "no_such_case.toml"], check=False,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and line.startswith("gridwaves: error: case file no_such_case.toml not found; shipped "
                                                 "cases, by name: ")  # fmt: skip
    assert "plunging_2d" in line.split(": ")[-1].split(", ")
