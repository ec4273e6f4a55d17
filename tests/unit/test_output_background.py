"""Frames written on the background thread: the same file as a run that waits for each
frame, a failed write that a checkpoint carries over, and the waits at the end of a run
and at a checkpoint.

The writer is slowed (or held) by a stand-in for netCDF4 so that the run steps on while
frames wait in the queue, which is the case these tests are about.
"""

import threading
import time
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from gridwaves.analysis import open_merged, particle_frame
from gridwaves.case import load_case
from gridwaves.output import names as N
from gridwaves.simulation import Simulation
from gridwaves.synthetic import PrescribedSolver, solitary_surface, write_run

CASES = Path(__file__).resolve().parents[2] / "cases"
SURFACE = solitary_surface(level=0.2, height=0.08, depth=0.2, speed=1.3, x0=1.2)


class SlowAppends:
    """netCDF4 as the writer sees it, each append to a file first calling ``before(n)``
    (n counts the appends from 1)."""

    def __init__(self, before):
        self.default_fillvals = netCDF4.default_fillvals
        self.appends = 0
        self.before = before

    def Dataset(self, path, mode="r", **kwargs):
        if mode == "a":
            self.appends += 1
            self.before(self.appends)
        return netCDF4.Dataset(path, mode, **kwargs)


def every_value(path):
    """Every variable of a file and its series and particle frames, by name (wall_clock left out)."""
    with open_merged(path) as ds:
        values = {name: ds[name].values for name in ds.variables if name != "wall_clock"}
        if N.FRAME_COUNT in ds:
            for k in range(ds.sizes[N.TIME]):
                p = particle_frame(ds, k)
                values.update({f"{name}/{k}": p[name].values for name in (*N.PARTICLE_POSITION, *N.PARTICLE_VELOCITY)})
    return values


def assert_same_files(a, b):
    want, got = every_value(a), every_value(b)
    assert got.keys() == want.keys()
    for name in want:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)


def test_a_grid_run_written_in_the_background_equals_one_written_from_host_arrays(tmp_path, monkeypatch):
    from gridwaves.output import netcdf

    fields = 'output.fields=["eta", "h", "velocity", "phi", "pressure", "particles"]'
    case = load_case(CASES / "dam_break_2d.toml", ["domain.cell_size=0.02", "time.duration=0.06",
                                                   "output.interval=0.01", fields])  # fmt: skip
    region = {"min": [0.05, 0.02], "max": [0.3, 0.2]}  # a window that starts inside the grid

    def run(folder, background):
        folder.mkdir()
        sim = Simulation(case, "grid", device="cpu")
        outputs = [sim.add_output(folder / "whole.nc"), sim.add_output(folder / "region.nc", region=region,
                                                                  fields=["eta", "velocity", "phi", "pressure"])]
        if not background:  # fields read to NumPy, cut and turned on the host; each frame in the file before a step
            for output in outputs:
                output._copies = None
            sim.add_callback(lambda s: [output.drain() for output in outputs], every="step")
        sim.run(load=False)

    run(tmp_path / "host", background=False)
    # each frame's write takes longer than the steps to the next: the solver's buffers
    # change while the frame waits, which must not reach the file
    monkeypatch.setattr(netcdf, "netCDF4", SlowAppends(lambda n: time.sleep(0.1)))
    run(tmp_path / "background", background=True)
    monkeypatch.undo()
    for name in ("whole.nc", "region.nc"):
        assert_same_files(tmp_path / "host" / name, tmp_path / "background" / name)


def test_a_write_that_fails_behind_queued_frames_is_told_and_the_checkpoint_completes_the_file(tmp_path, monkeypatch):
    from gridwaves.checkpoint import checkpoint_path, load_checkpoint
    from gridwaves.errors import OutputError
    from gridwaves.output import netcdf

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", "time.max_dt=0.01", "output.interval=0.02",
                                                   'output.fields=["eta", "particles"]'])  # fmt: skip
    whole = write_run(tmp_path / "whole.nc", case, SURFACE)
    queued = threading.Event()

    def refuse_frame_2(n):
        if n == 3:  # frame 2 (frame 0 is the first append) fails once frames 3 and 4 wait behind it
            assert queued.wait(60)
            raise OSError(-101, "NetCDF: HDF error", "a test")

    monkeypatch.setattr(netcdf, "netCDF4", SlowAppends(refuse_frame_2))
    monkeypatch.setattr(netcdf, "OPEN_TRIES", 1)
    path = tmp_path / "cut.nc"
    with pytest.raises(OutputError, match="cannot append to output file") as caught:
        write_run(path, case, SURFACE, checkpoint=checkpoint_path(path),
                  on_frame=lambda sim: sim.frame_index == 4 and queued.set())  # fmt: skip
    monkeypatch.undo()
    assert "HDF error" in str(caught.value) and caught.value.checkpoint == checkpoint_path(path)
    saved = load_checkpoint(checkpoint_path(path))
    state = saved["meta"]["driver"]["outputs"][0]
    # frame 2 and the frames 3 and 4 queued behind it wait in the checkpoint; frame 5, not yet
    # taken when the failure was told, is the run's unwritten frame
    assert [h["time"] for h in state["held"]] == pytest.approx([0.04, 0.06, 0.08])
    assert state["position"]["frame"] == 2
    assert saved["meta"]["driver"]["frame_unwritten"]["outputs"] == [0]
    write_run(path, case, SURFACE, resume=saved)
    assert_same_files(whole, path)


def test_a_run_and_a_checkpoint_wait_for_the_frames_taken(tmp_path, monkeypatch):
    from gridwaves.checkpoint import load_checkpoint
    from gridwaves.output import netcdf
    from gridwaves.run import Checkpoints

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", "time.max_dt=0.01", "output.interval=0.02"])
    slow = SlowAppends(lambda n: time.sleep(0.15))  # slower than the steps between two frames
    monkeypatch.setattr(netcdf, "netCDF4", slow)
    sim = Simulation(case, solver=PrescribedSolver(case, SURFACE))
    output = sim.add_output(tmp_path / "run.nc")
    checkpoint = tmp_path / "run.checkpoint.npz"
    seen = []

    def save(s):
        Checkpoints(checkpoint, output).save(s)
        seen.append((slow.appends, output.frames_written))

    sim.add_callback(save, every=0.04)
    sim.run(load=False)
    # at each checkpoint (t = 0, 0.04, 0.08) every frame taken had been appended to the file
    assert seen == [(1, 1), (3, 3), (5, 5)]
    assert load_checkpoint(checkpoint)["meta"]["writer"]["frame"] == 5
    assert slow.appends == 6  # run() returned with its last frame in the file
    monkeypatch.undo()
    with open_merged(tmp_path / "run.nc") as ds:
        assert ds.sizes[N.TIME] == 6


def test_a_run_that_blows_up_behind_a_failed_write_tells_the_write_and_keeps_its_frames(tmp_path, monkeypatch):
    from gridwaves.checkpoint import checkpoint_path, load_checkpoint
    from gridwaves.errors import OutputError, SimulationUnstable
    from gridwaves.output import netcdf

    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", "time.max_dt=0.01", "output.interval=0.02",
                                                   'output.fields=["eta"]'])  # fmt: skip
    whole = write_run(tmp_path / "whole.nc", case, SURFACE)

    def refuse_frame_2(n):
        if n == 3:
            raise OSError(-101, "NetCDF: HDF error", "a test")

    def blow_up(sim):  # after frame 2 is taken, before frame 3 would tell its failed write
        if sim.time > 0.045:
            raise SimulationUnstable("a test's blow-up", sim.time, sim.step_index)

    monkeypatch.setattr(netcdf, "netCDF4", SlowAppends(refuse_frame_2))
    monkeypatch.setattr(netcdf, "OPEN_TRIES", 1)
    monkeypatch.setattr(PrescribedSolver, "step", _failing_after(PrescribedSolver.step, blow_up))
    path = tmp_path / "cut.nc"
    with pytest.raises(OutputError, match="cannot append to output file") as caught:
        write_run(path, case, SURFACE, checkpoint=checkpoint_path(path))
    monkeypatch.undo()
    assert "then the run went unstable at t = 0.05 s: a test's blow-up" in str(caught.value)
    assert caught.value.checkpoint == checkpoint_path(path)
    saved = load_checkpoint(checkpoint_path(path))
    assert [h["time"] for h in saved["meta"]["driver"]["outputs"][0]["held"]] == pytest.approx([0.04])
    write_run(path, case, SURFACE, resume=saved)  # the cause gone, the held frame is written first
    # every frame is there; the surface, from the prescribed solver, is the uninterrupted run's
    # (the step counts of the frame the blow-up cut differ, so the whole files are not compared)
    want, got = every_value(whole), every_value(path)
    np.testing.assert_array_equal(got[N.TIME], want[N.TIME])
    np.testing.assert_array_equal(got["eta"], want["eta"])


def _failing_after(step, check):
    """``step`` that calls ``check(solver)`` after each step (it may raise)."""

    def failing(self, dt, *args, **kwargs):
        out = step(self, dt, *args, **kwargs)
        check(self)
        return out

    return failing
