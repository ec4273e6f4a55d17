"""Cases and postprocess scripts ship with the package and are found by name."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from gridwaves.case import load_case
from gridwaves.cli import main
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface, write_run

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(ROOT)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return next(out.glob("gridwaves-*.whl"))


def test_the_wheel_carries_every_case_and_script(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for kind, pattern in (("cases", "*.toml"), ("cases/sweeps", "*.toml"), ("cases/meshes", "*.stl"),
                          ("postprocess", "*.py")):
        for f in (ROOT / kind).glob(pattern):
            assert f"gridwaves/{kind}/{f.name}" in names


def test_an_installed_wheel_finds_its_cases_by_name(wheel, tmp_path):
    zipfile.ZipFile(wheel).extractall(tmp_path / "site")
    probe = "from gridwaves.shipped import shipped_file; print(shipped_file('cases', 'plunging_2d'))"
    done = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(tmp_path / "site")}, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert Path(done.stdout.strip()) == tmp_path / "site" / "gridwaves" / "cases" / "plunging_2d.toml"


def test_a_case_by_name_is_the_shipped_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no cases/ here
    case = load_case("plunging_2d", ["domain.cell_size=0.04"])
    assert case.path == ROOT / "cases" / "plunging_2d.toml" and case.spec.domain.cell_size == 0.04


def test_an_unknown_name_lists_the_shipped_cases(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["check", "plunging_3d"]) == 2
    err = capsys.readouterr().err
    assert "case file plunging_3d not found" in err and "plunging_2d" in err and "Traceback" not in err


def test_postprocess_script_by_name(tmp_path, capsys):
    case = load_case("plunging_2d", ["time.duration=0.3", "time.max_dt=0.01", 'output.fields=["eta", "h"]'])
    run = write_run(tmp_path / "run.nc", case, solitary_surface(0.2, 0.1, 0.2, 1.7, 0.5))
    assert main(["postprocess", "eta_xt", str(run), "--out", str(tmp_path / "eta.png")]) == 0
    assert (tmp_path / "eta.png").stat().st_size > 10_000
    assert main(["postprocess", "eta_xt", str(tmp_path / "missing.nc")]) == 2
    assert "missing.nc not found" in capsys.readouterr().err
    assert main(["postprocess", "eta_zt", str(run)]) == 2
    err = capsys.readouterr().err
    assert "shipped scripts: " in err and "compare_backends, dam_break, eta_xt" in err


def test_a_sweep_by_name_is_the_shipped_file(tmp_path, monkeypatch):
    from gridwaves.sweep.spec import load_sweep

    monkeypatch.chdir(tmp_path)
    spec = load_sweep("dam_break_resolution", ["time.duration=0.1"])
    assert spec.path == ROOT / "cases" / "sweeps" / "dam_break_resolution.toml" and len(spec.members) > 1
    with pytest.raises(UserError, match="shipped sweeps, by name: dam_break_resolution, plunging_gpus, plunging_resolution, response_2d, "):
        load_sweep("dam_break")
