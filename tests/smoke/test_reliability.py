"""Interrupted and resumed runs, checkpoints, retries after a blow-up, bad devices."""

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from gridwaves.cli import main
from tests.conftest import CASES

DAM = [str(CASES / "dam_break_2d.toml"), "--device", "cpu", "--no-preview", "--set", "domain.cell_size=0.01"]


def data_equal(a, b, skip=("wall_clock",)):
    """Every data variable of two output files, value for value (NaN equal to NaN)."""
    with xr.open_dataset(a) as da, xr.open_dataset(b) as db:
        assert da.sizes == db.sizes
        for name in da.data_vars:
            if name in skip:
                continue
            np.testing.assert_array_equal(da[name].values, db[name].values, err_msg=name)


def interrupt_after_first_checkpoint(cmd, checkpoint):
    """Start ``cmd``, send SIGINT once its first checkpoint exists, return (status, stderr)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while not checkpoint.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    return proc.returncode, err


# the SPH dam break at this cell size has 800 particles (spacing cell_size / 2)
RESUMED = {"grid": ["--set", 'grid.narrow_band="off"'], "grid-narrow-band": ["--set", 'grid.narrow_band="on"'],
           "sph": ["--backend", "sph"]}  # fmt: skip


@pytest.mark.parametrize("variant", RESUMED)
def test_ctrl_c_then_resume_reproduces_the_uninterrupted_run(tmp_path, variant):
    opts = [*RESUMED[variant], "--set", "time.duration=0.25"]
    whole = tmp_path / "whole.nc"
    assert main(["run", *DAM, *opts, "--out", str(whole)]) == 0
    cut = tmp_path / "cut.nc"
    checkpoint = tmp_path / "cut.checkpoint.npz"
    cmd = [sys.executable, "-m", "gridwaves", "run", *DAM, *opts, "--out", str(cut), "--checkpoint-every", "3"]
    status, err = interrupt_after_first_checkpoint(cmd, checkpoint)
    assert status == 130, err
    assert "Resume with" in err and "--resume" in err and "Traceback" not in err
    with xr.open_dataset(cut) as ds:
        frames_before = ds.sizes["time"]
    assert 1 < frames_before < 51  # stopped part way, at a frame
    assert main(["run", *DAM, *opts, "--out", str(cut), "--resume", str(checkpoint)]) == 0
    data_equal(whole, cut)


def test_a_frame_that_cannot_be_written_is_saved_and_its_resume_command_completes_the_run(tmp_path, monkeypatch,
                                                                                          capsys):  # fmt: skip
    import shlex

    from gridwaves.errors import OutputError
    from gridwaves.output import netcdf

    opts = ["--set", 'grid.narrow_band="off"', "--set", "time.duration=0.03"]
    whole = tmp_path / "whole.nc"
    assert main(["run", *DAM, *opts, "--out", str(whole)]) == 0
    appends = iter(range(100))
    real = netcdf.open_for_append

    def refuse_frame_3(path, what="append to"):
        if next(appends) == 3:
            raise OutputError(f"cannot {what} output file {path}: the disk went away (a test)")
        return real(path, what)

    monkeypatch.setattr(netcdf, "open_for_append", refuse_frame_3)
    cut = tmp_path / "cut.nc"
    capsys.readouterr()
    assert main(["run", *DAM, *opts, "--out", str(cut)]) == 2
    err = capsys.readouterr().err
    assert "the disk went away" in err and "the state at that frame is saved" in err and "Traceback" not in err
    with xr.open_dataset(cut) as ds:
        assert ds.sizes["time"] == 3
    monkeypatch.undo()
    command = shlex.split(err.split("Resume with:\n", 1)[1].splitlines()[0])
    assert command[:2] == ["gridwaves", "run"] and "--resume" in command
    assert main([*command[1:], "--no-preview"]) == 0
    data_equal(whole, cut)


def test_resume_refuses_another_case(tmp_path, capsys):
    out = tmp_path / "a.nc"
    assert main(["run", *DAM, "--set", "time.duration=0.02", "--checkpoint-every", "1", "--out", str(out)]) == 0
    status = main(["run", *DAM, "--set", "time.duration=0.03", "--out", str(out),
                   "--resume", str(tmp_path / "a.checkpoint.npz")])  # fmt: skip
    assert status == 2
    assert "another case" in capsys.readouterr().err


def test_retry_halves_the_step_and_records_it(tmp_path):
    # steps of 0.1 s at CFL 12: the first one drops particles several cells through the
    # floor (a blow-up by the checks); retried at 0.05 s, it passes
    out = tmp_path / "retry.nc"
    args = ["run", *DAM, "--out", str(out), "--set", "time.cfl=12.0", "--set", "time.max_dt=0.1",
            "--set", "time.duration=0.3", "--set", "output.interval=0.1"]  # fmt: skip
    assert main(args + ["--on-unstable", "stop"]) == 3
    assert main(args + ["--on-unstable", "retry", "--max-retries", "4"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.retries.values[-1] >= 1
        assert "retry 1: back to t = 0 s" in ds.history
        assert ds.sizes["time"] == 4  # every frame is there
        assert float(ds.dt_min.values[1]) <= 0.05 + 1e-9


def test_sph_retry_halves_the_step_after_a_density_blow_up(tmp_path):
    # at CFL 12 the step is the force limit, about 6 ms; a density tolerance of 1 % lets the
    # compression build up to the 10 % health limit soon after t = 0.1 s at that step, not at half of it
    out = tmp_path / "retry.nc"
    args = ["run", *DAM, "--backend", "sph", "--out", str(out), "--set", "time.cfl=12.0",
            "--set", "time.max_dt=0.1", "--set", "sph.density_tolerance=0.01", "--set", "time.duration=0.3",
            "--set", "output.interval=0.1"]  # fmt: skip
    assert main(args + ["--on-unstable", "stop"]) == 3
    assert main(args + ["--on-unstable", "retry", "--max-retries", "4"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.retries.values[-1] >= 1
        assert "retry 1: back to t = 0.1 s" in ds.history
        assert ds.sizes["time"] == 4
        # the retried frame ran at half the step of the next one, which is back to full steps:
        # twice its steps, less the step each frame's equal division may round up by
        steps = np.diff(ds.steps.values)
        assert steps[1] >= 2 * steps[2] - 2, steps
        assert (ds.density_error.values < 0.1).all()


def test_asking_for_a_gpu_without_one(tmp_path, capsys):
    import warp as wp

    from gridwaves.device import init_warp

    init_warp()
    if wp.get_cuda_device_count() > 0:
        pytest.skip("this machine has a GPU, so --device cuda:0 is valid here")
    args = ["run", *DAM, "--set", "time.duration=0.01", "--out", str(tmp_path / "f.nc")]
    args[args.index("cpu")] = "cuda:0"
    assert main(args) == 2
    assert main(args + ["--allow-cpu-fallback"]) == 0
    assert "running on the CPU" in capsys.readouterr().out


def test_a_full_disk_stops_cleanly_with_every_frame_readable(tmp_path):
    import resource

    out = tmp_path / "full.nc"

    def small_file_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    cmd = [sys.executable, "-m", "gridwaves", "run", *DAM, "--set", "time.duration=0.3", "--out", str(out)]
    proc = subprocess.run(cmd, preexec_fn=small_file_limit, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "limited to 300000 bytes" in proc.stderr and "Traceback" not in proc.stderr
    with xr.open_dataset(out) as ds:
        frames = ds.sizes["time"]
        assert 5 < frames < 61
        assert np.isfinite(ds.water_volume.values).all()


def test_an_output_folder_that_is_a_file_is_bad_input(tmp_path, capsys):
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    assert main(["run", *DAM, "--out", str(blocker / "x.nc")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_a_failed_write_checkpoints_and_prints_the_resume_command(tmp_path, capsys, monkeypatch):
    from gridwaves.output import netcdf
    from tests.unit.test_output_netcdf import FailingAppends

    opts = ["--set", "time.duration=0.1"]
    whole = tmp_path / "whole.nc"
    assert main(["run", *DAM, *opts, "--out", str(whole)]) == 0
    out = tmp_path / "cut.nc"
    monkeypatch.setattr(netcdf, "netCDF4", FailingAppends(fail_from=3))
    monkeypatch.setattr(netcdf, "OPEN_TRIES", 2)
    capsys.readouterr()
    assert main(["run", *DAM, *opts, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cannot append to output file" in err and "HDF error" in err and "Traceback" not in err
    resume = err.split("Resume with:\n")[1].split()
    assert resume[:2] == ["gridwaves", "run"] and "--resume" in resume
    monkeypatch.undo()
    assert resume[resume.index("--device") + 1] == "cpu"
    assert main([*resume[1:], "--no-preview"]) == 0
    data_equal(whole, out)
