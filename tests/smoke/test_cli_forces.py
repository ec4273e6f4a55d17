"""``gridwaves forces`` draws every shipped case; ``run`` refuses what it cannot do."""

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from gridwaves.cli import main

CASES = Path(__file__).resolve().parents[2] / "cases"


@pytest.mark.parametrize("path", sorted(CASES.glob("*.toml")), ids=lambda p: p.name)
def test_forces_writes_a_png(path, tmp_path):
    out = tmp_path / "forces.png"
    assert main(["forces", str(path), "--time", "0.8", "--out", str(out)]) == 0
    img = matplotlib.image.imread(out)
    assert img.shape[0] > 500 and img.shape[1] > 500
    assert np.std(img[..., :3]) > 0.05  # not a blank canvas


def test_forces_into_missing_folder_is_bad_input(tmp_path, capsys):
    assert main(["forces", str(CASES / "plunging_2d.toml"), "--out", str(tmp_path / "no" / "f.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
