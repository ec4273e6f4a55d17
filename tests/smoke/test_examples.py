"""The scripts in examples/ run as documented (coarse grid, CPU) and write their figures."""

import importlib.util
from pathlib import Path

import matplotlib.image
import numpy as np

import gridwaves.analysis as ga

ROOT = Path(__file__).resolve().parents[2]


def load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_edit_a_wave_runs_on_after_the_edit_and_draws_eta_xt(tmp_path, capsys):
    example = load("edit_a_wave")
    out = tmp_path / "eta.png"
    ds = example.main(["--out", str(out), "--device", "cpu", "--set", "domain.cell_size=0.04"])
    # one Dataset from t = 0 across the edit, a frame every output.interval
    t = ga.seconds(ds)
    np.testing.assert_allclose(t, np.arange(0.0, example.UNTIL + 1e-9, 0.05), atol=1e-9)
    printed = capsys.readouterr().out
    assert "wave height 0.24 m" in printed and "wave height 0.3 m" in printed
    img = matplotlib.image.imread(out)
    assert img.shape[0] > 300 and np.std(img[..., :3]) > 0.05  # not a blank canvas
