"""``gridwaves run`` end to end on small cases: output written, blow-ups reported."""

import subprocess
import sys

import pytest
import xarray as xr

from gridwaves.cli import main
from tests.conftest import CASES


def test_run_writes_frames(tmp_path, capsys):
    out = tmp_path / "dam.nc"
    status = main(["run", str(CASES / "dam_break_2d.toml"), "--device", "cpu", "--out", str(out),
                   "--set", "domain.cell_size=0.01", "--set", "time.duration=0.05"])  # fmt: skip
    assert status == 0
    ds = xr.open_dataset(out)
    assert ds.sizes["time"] == 11  # t = 0 and every 5 ms to 50 ms
    assert ds.backend == "grid" and "cpu" in ds.source
    assert float(ds.water_volume[-1]) > 0


def test_blow_up_stops_with_exit_3_and_keeps_the_frames(tmp_path):
    out = tmp_path / "boom.nc"
    cmd = [sys.executable, "-m", "gridwaves", "run", str(CASES / "plunging_2d.toml"), "--device", "cpu",
           "--out", str(out), "--set", "domain.cell_size=0.04", "--set", "wave.0.lambda_z=5000.0",
           "--set", "wave.0.curves={}", "--set", "output.max_speed=5.0"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 3, proc.stderr
    assert "unstable" in proc.stderr and "step" in proc.stderr and "(x, y, z)" in proc.stderr
    assert "Traceback" not in proc.stderr
    ds = xr.open_dataset(out)
    assert ds.sizes["time"] >= 1  # the frames written before the blow-up are there


def test_cuda_requested_without_a_gpu_is_bad_input(tmp_path, capsys):
    import warp as wp

    from gridwaves.device import init_warp

    init_warp()
    if wp.get_cuda_device_count() > 0:
        pytest.skip("this machine has a GPU, so --device cuda:0 is valid here")
    status = main(["run", str(CASES / "dam_break_2d.toml"), "--device", "cuda:0", "--out", str(tmp_path / "x.nc")])
    assert status == 2
    assert "no CUDA device" in capsys.readouterr().err


def test_a_case_too_big_for_the_device_is_refused_before_allocating(tmp_path, capsys):
    out = tmp_path / "huge.nc"
    status = main(["run", str(CASES / "plunging_2d.toml"), "--device", "cpu", "--out", str(out),
                   "--set", "domain.cell_size=0.0002"])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 2
    assert "needs about" in err and "GiB free" in err and "cell_size" in err
    assert not out.exists()  # nothing half-written under the final name
