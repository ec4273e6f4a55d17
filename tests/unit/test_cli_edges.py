"""Small things the command line and the loop must get right: a closed pipe, a NaN time,
the numbering of retries."""

import subprocess
import sys
from pathlib import Path

import netCDF4
import pytest

from gridwaves.case import load_case
from gridwaves.cli import main
from gridwaves.simulation import Simulation
from gridwaves.solvers import Problem
from gridwaves.synthetic import PrescribedSolver, solitary_surface

CASE = Path(__file__).resolve().parents[2] / "cases" / "plunging_2d.toml"


@pytest.mark.parametrize("command", [["check", str(CASE)], ["schema"]])
def test_a_closed_pipe_ends_the_command_quietly(command):
    proc = subprocess.Popen([sys.executable, "-m", "gridwaves", *command], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)  # fmt: skip
    proc.stdout.close()  # `| head` that has read enough, before anything was written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, err
    assert err == ""


@pytest.mark.parametrize("value", ["nan", "inf", "-1"])
def test_forces_at_a_time_that_is_not_one_is_refused(value, tmp_path, capsys):
    out = tmp_path / "f.png"
    assert main(["forces", str(CASE), "--time", value, "--out", str(out)]) == 2
    assert f"--time {float(value)}: must be a time >= 0 s" in capsys.readouterr().err
    assert not out.exists()


class Unstable(PrescribedSolver):
    """Fails its health check at the first ``fails`` steps that end past t = 0.03 s."""

    def __init__(self, *args, fails, **kwargs):
        super().__init__(*args, **kwargs)
        self.fails = fails

    def health(self):
        if self.time > 0.03 and self.fails:
            self.fails -= 1
            return Problem("a test blow-up")
        return None


def test_retries_in_a_row_are_numbered_on(tmp_path):
    case = load_case(CASE, ["time.duration=0.06", "time.max_dt=0.01", "output.interval=0.02"])
    path = tmp_path / "retried.nc"
    sim = Simulation(case, "grid", solver=Unstable(case, solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2), fails=3))
    sim.max_retries = 3
    sim.add_output(path)
    sim.run(load=False)
    with netCDF4.Dataset(path) as ds:
        history = ds.history
        retries = ds["retries"][:].tolist()
    for k in (1, 2, 3):
        assert f"retry {k}: back to t = 0.02 s" in history, history
    assert "retry 4" not in history
    assert retries == [0, 0, 3, 3]


def test_a_case_too_big_for_the_host_is_bad_input_not_a_bug(tmp_path):
    import resource

    def four_gib():
        resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))

    # 0.2 mm SPH spacing over the 6 m x 0.6 m tank: the seeding lattice alone is 690 MiB an array
    cmd = [sys.executable, "-m", "gridwaves", "run", str(CASE), "--backend", "sph", "--device", "cpu", "--no-preview",
           "--set", "sph.spacing=0.0002", "--out", str(tmp_path / "big.nc")]  # fmt: skip
    proc = subprocess.run(cmd, preexec_fn=four_gib, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "the host ran out of memory" in proc.stderr and "Traceback" not in proc.stderr
