"""Each postprocess script runs as ``python postprocess/NAME.py FILE.nc`` on a synthetic
run and writes a PNG; a bad path is one line on stderr, no traceback."""

import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from gridwaves.case import load_case
from gridwaves.synthetic import solitary_surface, write_run

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "cases"


def script(name, *args):
    return subprocess.run([sys.executable, str(ROOT / "postprocess" / name), *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def assert_png(path):
    img = matplotlib.image.imread(path)
    assert img.shape[0] > 300 and np.std(img[..., :3]) > 0.05  # not a blank canvas


def wave_run(path, height=0.1, speed=1.7, backend="grid", *overrides):
    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.5", "time.max_dt=0.01",
                                                  'output.fields=["eta", "h"]', *overrides])  # fmt: skip
    return write_run(path, case, solitary_surface(0.2, height, 0.2, speed, 0.5), backend=backend)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    return wave_run(folder / "grid.nc"), wave_run(folder / "sph.nc", 0.11, 1.8, "sph")


def test_eta_xt(runs, tmp_path):
    done = script("eta_xt.py", runs[0], "--out", tmp_path / "eta.png")
    assert done.returncode == 0, done.stderr
    assert_png(tmp_path / "eta.png")


def test_eta_xt_draws_the_forcing_crests_instead_of_the_tracks(runs, tmp_path):
    done = script("eta_xt.py", runs[0], "--forcing", "--no-tracks", "--out", tmp_path / "eta.png")
    assert done.returncode == 0, done.stderr
    assert_png(tmp_path / "eta.png")
    forcing = matplotlib.image.imread(tmp_path / "eta.png")
    script("eta_xt.py", runs[0], "--out", tmp_path / "tracks.png")
    assert not np.array_equal(forcing, matplotlib.image.imread(tmp_path / "tracks.png"))


def test_eta_xt_default_output_lies_beside_the_file(runs):
    done = script("eta_xt.py", runs[1])
    assert done.returncode == 0, done.stderr
    assert_png(runs[1].with_name("sph_eta_xt.png"))


def test_compare_backends(runs, tmp_path):
    done = script("compare_backends.py", *runs, "--out", tmp_path / "cmp.png")
    assert done.returncode == 0, done.stderr
    assert "plunger: celerity 1.7 m/s (grid) vs 1.8 m/s (sph)" in done.stdout
    assert_png(tmp_path / "cmp.png")


def test_dam_break(tmp_path):
    case = load_case(CASES / "dam_break_2d.toml", ["time.duration=0.2", 'output.fields=["eta", "h"]'])

    def surge(t, x, y, z):
        return z - 0.2 * np.sqrt(np.clip(1.0 - x / (0.1 + 1.5 * t), 0.0, None))

    path = write_run(tmp_path / "dam.nc", case, surge)
    done = script("dam_break.py", path, "--out", tmp_path / "front.png")
    assert done.returncode == 0, done.stderr
    assert_png(tmp_path / "front.png")


def test_open_sweep(tmp_path):
    pytest.importorskip("dask", reason="open_mfdataset needs dask")
    for h in (0.08, 0.1):
        wave_run(tmp_path / f"h{h}.nc", h, 1.7, "grid", f"wave.0.height={h + 0.1}")
    done = script("open_sweep.py", tmp_path, "--parameter", "wave.0.height")
    assert done.returncode == 0, done.stderr
    assert "2 runs, 11 frames" in done.stdout
    assert_png(tmp_path / "sweep.png")


@pytest.mark.parametrize("name", ["eta_xt.py", "dam_break.py", "open_sweep.py"])
def test_a_missing_input_is_one_line_of_error(name, tmp_path):
    done = script(name, tmp_path / "missing.nc")
    assert done.returncode == 1
    assert done.stderr.startswith("error: ") and "Traceback" not in done.stderr
