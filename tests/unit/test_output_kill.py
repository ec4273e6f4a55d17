"""A run killed with SIGKILL keeps every frame written before it died.

A child process runs the writer through gridwaves.Simulation with a slow
stand-in solver and reports each frame once the writer has returned; after the
fourth the test kills it with SIGKILL, which no handler can soften, and reads the
file it left.
"""

import math
import signal
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from gridwaves.analysis import seconds
from gridwaves.output import names as N

CASE = Path(__file__).resolve().parents[2] / "cases" / "plunging_2d.toml"
CHILD = textwrap.dedent("""
    import sys
    from gridwaves.case import load_case
    from gridwaves.synthetic import solitary_surface, write_run

    case = load_case(sys.argv[1], ["time.duration=30.0", "time.max_dt=0.01", "output.interval=0.02"])
    write_run(sys.argv[2], case, solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2), step_delay=0.2,
              on_frame=lambda sim: print("frame", sim.time, flush=True))
""")
FRAMES_BEFORE_KILL = 4


def test_sigkill_leaves_a_readable_file_with_the_frames_written(tmp_path):
    path = tmp_path / "killed.nc"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(CASE), str(path)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        for _ in range(FRAMES_BEFORE_KILL):
            line = child.stdout.readline()
            assert line.startswith("frame"), child.stderr.read()
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = xr.open_dataset(path).load()
    t = seconds(ds)
    # the next frame was two 0.2 s steps away when the kill landed
    assert t.size == FRAMES_BEFORE_KILL
    np.testing.assert_allclose(t, np.arange(t.size) * 0.02, atol=1e-9)
    a = math.sqrt(3 * 0.08 / (4 * 0.2**3))
    x = ds[N.X].values
    expected = 0.08 / np.cosh(a * (x[None, :] - 1.2 - 1.3 * t[:, None])) ** 2
    np.testing.assert_allclose(ds[N.ETA].isel({N.Y: 0}).values, expected, atol=2e-6)
    # the gauge samples went out with their frames: every step up to the last frame
    np.testing.assert_allclose(seconds(ds, N.GAUGE_TIME), np.arange(2 * t.size - 1) * 0.01, atol=1e-9)
