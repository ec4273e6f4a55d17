"""Status lines go through the ``gridwaves`` logger: --quiet keeps warnings and errors, --verbose adds debug lines."""

from gridwaves.cli import main
from tests.conftest import CASES

TINY = ["--set", "domain.cell_size=0.02", "--set", "time.duration=0.02", "--set", "output.interval=0.01"]


def test_quiet_drops_status_lines_but_not_errors(tmp_path, capsys):
    png = tmp_path / "f.png"
    assert main(["forces", "plunging_2d", "--time", "1.0", "--out", str(png), "--quiet"]) == 0
    assert png.stat().st_size > 10_000 and capsys.readouterr().out == ""
    assert main(["forces", "plunging_2d", "--time", "1.0", "--out", str(png)]) == 0
    assert capsys.readouterr().out == f"gridwaves: wrote {png} (forces at t = 1 s)\n"
    assert main(["forces", "plunging_2d", "--time", "-1", "-q"]) == 2
    assert "gridwaves: error: --time -1" in capsys.readouterr().err


def test_verbose_run_logs_every_frame_and_quiet_run_nothing(tmp_path, capsys):
    out = tmp_path / "dam.nc"
    args = ["run", str(CASES / "dam_break_2d.toml"), "--device", "cpu", "--no-preview", *TINY]
    assert main([*args, "--out", str(out), "--verbose"]) == 0
    lines = capsys.readouterr().out.splitlines()
    frames = [line for line in lines if line.startswith("gridwaves: frame ")]
    assert [f.split()[2] for f in frames] == ["0", "1", "2"]  # t = 0, 0.01, 0.02 s
    assert lines[-1].startswith("gridwaves: done, ")
    assert main([*args, "--out", str(tmp_path / "quiet.nc"), "-q"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""  # no status lines, no progress bar
    assert (tmp_path / "quiet.nc").stat().st_size > 0
