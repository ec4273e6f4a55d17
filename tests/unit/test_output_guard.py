"""One run per output file, and no run written over a file that is not its output."""

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from gridwaves.cli import main
from gridwaves.output.guard import OutputLock, lock_path
from tests.conftest import CASES

RUN = ["run", str(CASES / "dam_break_2d.toml"), "--device", "cpu", "--no-preview", "--set", "domain.cell_size=0.02",
       "--set", "time.duration=0.01"]  # fmt: skip
HOLDER = textwrap.dedent("""
    import sys, time
    from gridwaves.output.guard import OutputLock

    with OutputLock(sys.argv[1]):
        print("held", flush=True)
        time.sleep(60)
""")


@pytest.fixture
def holder(tmp_path):
    """A process holding the lock of tmp_path / "run.nc"; yields (process, output path)."""
    out = tmp_path / "run.nc"
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    yield proc, out
    proc.kill()
    proc.wait()


def test_a_second_run_on_the_same_out_is_refused_naming_the_first(holder, capsys):
    proc, out = holder
    assert main([*RUN, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"another run is writing it (pid {proc.pid} on " in err
    assert not out.exists()  # the first run's file is left alone


def test_the_lock_of_a_killed_run_is_taken_over(holder, capsys):
    proc, out = holder
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert lock_path(out).exists()  # a SIGKILL leaves the file behind
    assert main([*RUN, "--out", str(out)]) == 0
    assert out.exists() and not lock_path(out).exists()


def test_a_lock_is_held_by_one_holder_at_a_time(tmp_path):
    with OutputLock(tmp_path / "a.nc") as lock:
        assert f'"pid": {os.getpid()}' in lock.path.read_text()
        with pytest.raises(Exception, match="another run is writing it"):
            OutputLock(tmp_path / "a.nc").__enter__()
    with OutputLock(tmp_path / "a.nc"):
        pass


def test_out_naming_the_case_file_is_refused(tmp_path, capsys):
    case = tmp_path / "tank.toml"
    case.write_text((CASES / "dam_break_2d.toml").read_text())
    before = case.read_bytes()
    args = [*RUN, "--out", str(case)]
    args[1] = str(case)
    assert main(args) == 2
    assert main([*args, "--overwrite"]) == 2
    assert "is the case file itself" in capsys.readouterr().err
    assert case.read_bytes() == before


def test_an_existing_file_that_is_not_this_cases_output_needs_overwrite(tmp_path, capsys):
    other = tmp_path / "notes.nc"
    other.write_text("my notes\n")
    assert main([*RUN, "--out", str(other)]) == 2
    assert "exists and is not a gridwaves output file" in capsys.readouterr().err
    assert other.read_text() == "my notes\n"
    out = tmp_path / "run.nc"
    assert main([*RUN, "--out", str(out)]) == 0
    # another case's output is kept; a rerun of the same case replaces its own
    assert main([*RUN, "--set", "time.duration=0.02", "--out", str(out)]) == 2
    assert "a gridwaves output of another case" in capsys.readouterr().err
    assert main([*RUN, "--out", str(out)]) == 0
    assert main([*RUN, "--set", "time.duration=0.02", "--out", str(out), "--overwrite"]) == 0
    assert main([*RUN, "--out", str(other), "--overwrite"]) == 0
