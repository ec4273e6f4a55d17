"""A run killed with SIGKILL keeps every frame written before it died.

A child process runs the writer through gridwaves.Simulation with a slow
stand-in solver and reports each frame once the writer has returned; after the
fourth the test kills it with SIGKILL, which no handler can soften, and reads the
file it left.
"""

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from gridwaves.analysis import particle_frame, seconds
from gridwaves.case import load_case
from gridwaves.output import names as N
from gridwaves.simulation import Simulation
from gridwaves.synthetic import PrescribedSolver, solitary_surface

CASE = Path(__file__).resolve().parents[2] / "cases" / "plunging_2d.toml"
CHILD = textwrap.dedent("""
    import sys
    from gridwaves.case import load_case
    from gridwaves.simulation import Simulation
    from gridwaves.synthetic import PrescribedSolver, solitary_surface

    case = load_case(sys.argv[1], ["time.duration=30.0", "time.max_dt=0.01", "output.interval=0.02"])
    sim = Simulation(case, solver=PrescribedSolver(case, solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2), step_delay=0.2))
    writer = sim.add_output(sys.argv[2], command="test").writer
    write_frame = writer.write_frame

    def reported(time, *args, **kwargs):  # on the writer thread: the frame is in the file
        write_frame(time, *args, **kwargs)
        print("frame", time, flush=True)

    writer.write_frame = reported
    sim.run(load=False)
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
    series = xr.open_dataset(path, group=N.SERIES)
    np.testing.assert_allclose(seconds(series, N.SERIES_TIME), np.arange(2 * t.size - 1) * 0.01, atol=1e-9)


# ---- kills timed inside frame writes --------------------------------------------------

PARTICLES_PER_CELL = 16
KILL_TRIALS = int(os.environ.get("GRIDWAVES_KILL_TRIALS", "30"))
KILL_FRAMES = 4  # frames each writer child is given; the kill lands inside one of the last three


def particle_case():
    return load_case(CASE, ["time.duration=0.06", "time.max_dt=0.01", "output.interval=0.02",
                            'output.fields=["eta", "velocity", "particles"]'])  # fmt: skip


class ManyParticles(PrescribedSolver):
    """The stand-in with PARTICLES_PER_CELL particles per wet cell, moving with time, so
    that a particle frame takes long enough to write for a kill to land inside it."""

    def particles(self):
        one = super().particles()["position"]
        offsets = np.linspace(-0.004, 0.004, PARTICLES_PER_CELL)[None, :, None]
        position = (one[:, None, :] + offsets + 0.1 * self.time).reshape(-1, 3)
        return {"position": position, "velocity": np.full_like(position, self.time)}


def write_particle_run(path, case, fd=None):
    """The run into ``path``; with ``fd``, ``b`` and ``e`` (one byte each) go to that pipe around every frame write."""
    sim = Simulation(case, "grid", solver=ManyParticles(case, solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2)))
    writer = sim.add_output(path, command="test").writer
    if fd is not None:
        write_frame = writer.write_frame

        def announced(*args, **kwargs):
            os.write(fd, b"b")
            write_frame(*args, **kwargs)
            os.write(fd, b"e")

        writer.write_frame = announced
    sim.run(load=False)


def frame_values(path):
    """Every frame of an output file, grid fields and particles, as NumPy arrays; raises if unreadable."""
    with xr.open_dataset(path) as ds:
        ds.load()
        frames = []
        for k in range(ds.sizes[N.TIME]):
            values = {name: ds[name].values[k] for name in (N.TIME, N.ETA, N.U, N.W, N.FRAME_COUNT, "steps")}
            p = particle_frame(ds, k)
            values.update({name: p[name].values for name in (*N.PARTICLE_POSITION, *N.PARTICLE_VELOCITY)})
            frames.append(values)
    return frames


def assert_same_frame(got, want, where):
    assert got.keys() == want.keys()
    for name in want:
        np.testing.assert_array_equal(got[name], want[name], err_msg=f"{where}: {name}")


def test_sigkill_inside_frame_writes_never_damages_a_frame(tmp_path):
    case = particle_case()
    reference = tmp_path / "reference.nc"
    read, write = os.pipe()
    began = time.perf_counter()
    write_particle_run(reference, case, write)
    per_frame = (time.perf_counter() - began) / KILL_FRAMES
    os.close(write)
    os.close(read)
    want = frame_values(reference)
    assert len(want) == KILL_FRAMES and want[-1][N.FRAME_COUNT] > 100_000
    rng = np.random.default_rng(30)
    damaged, kept, inside = [], 0, 0
    for trial in range(KILL_TRIALS):
        path = tmp_path / f"killed{trial}.nc"
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the writer; it dies by the signal or leaves without cleaning up
            os.close(read)
            try:
                write_particle_run(path, case, write)
            finally:
                os._exit(0)
        os.close(write)
        target = int(rng.integers(1, KILL_FRAMES))
        begun = 0
        while begun <= target:
            byte = os.read(read, 1)
            assert byte, "the writer ended before the kill"
            begun += byte == b"b"
        time.sleep(rng.uniform(0.0, per_frame))  # somewhere in frame `target`'s write, or just after
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        rest = b""
        while chunk := os.read(read, 64):
            rest += chunk
        os.close(read)
        inside += not rest.startswith(b"e")  # the kill came before frame `target` was done
        try:
            got = frame_values(path)
        except Exception as exc:  # noqa: BLE001  (any failure to read is damage)
            damaged.append(f"trial {trial}: unreadable ({exc})")
            continue
        if len(got) < target:
            damaged.append(f"trial {trial}: {len(got)} frames after a kill in frame {target}")
        for k, frame in enumerate(got):
            try:
                assert_same_frame(frame, want[k], f"trial {trial}, frame {k}")
            except AssertionError as exc:
                damaged.append(str(exc))
        kept += len(got)
    print(f"{KILL_TRIALS} kills, {inside} of them inside a frame write; {kept} frames read back, "
          f"{len(damaged)} damaged")  # fmt: skip
    assert not damaged, damaged[:3]
    assert inside >= KILL_TRIALS // 3  # the kills do land inside writes


# ---- readers while a run writes ---------------------------------------------------------

READER = textwrap.dedent("""
    # a notebook's reader: plain xarray, HDF5 file locking on (the library's default)
    import sys, time
    import xarray as xr

    path, until = sys.argv[1], time.time() + float(sys.argv[2])
    opened = failed = 0
    while time.time() < until:
        try:
            ds = xr.open_dataset(path)  # holds the file open (and locked) until closed
            ds["eta"].load()
            opened += 1
            time.sleep(0.15)
            ds.close()
        except Exception:  # the file mid-write or not there yet: a reader's problem, tried again
            failed += 1
            time.sleep(0.01)
    print(opened, failed)
""")
WRITER_RUNS = int(os.environ.get("GRIDWAVES_READER_RUNS", "3"))


def test_a_reader_holding_the_file_open_never_stops_the_run(tmp_path):
    stopped, opens = [], 0
    for k in range(WRITER_RUNS):
        path = tmp_path / f"watched{k}.nc"
        # 0.3 s simulated, 16 frames, a frame every two steps of 0.1 s of wall-clock time: about 3 s
        child = CHILD.replace("time.duration=30.0", "time.duration=0.3").replace("step_delay=0.2", "step_delay=0.1")
        writer = subprocess.Popen([sys.executable, "-c", child,
                                   str(CASE), str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert writer.stdout.readline().startswith("frame")  # the file exists
        reader = subprocess.run([sys.executable, "-c", READER, str(path), "2.5"], capture_output=True, text=True,
                                env={k: v for k, v in os.environ.items() if k != "HDF5_USE_FILE_LOCKING"},
                                timeout=120)  # fmt: skip
        out, err = writer.communicate(timeout=120)
        if writer.returncode != 0:
            stopped.append(err.strip().splitlines()[-1])
        opened, _ = map(int, reader.stdout.split())
        opens += opened
        with xr.open_dataset(path) as ds:
            assert writer.returncode != 0 or ds.sizes[N.TIME] == 16
    print(f"{WRITER_RUNS} runs watched by a reader that opened the file {opens} times; {len(stopped)} stopped")
    assert opens >= 5 * WRITER_RUNS  # the reader did hold the file open during the runs
    assert not stopped, stopped
