"""A solitary wave travels at sqrt(g (d + H)) and keeps its height (grid backend)."""

import numpy as np

from tests.conftest import case_with, highest_crest, run_to_file


def test_solitary_wave_speed_and_height(cpu, tmp_path):
    case = case_with("solitary_2d.toml")
    ds, _ = run_to_file(case, "grid", tmp_path / "solitary.nc", cpu)
    t, crest, height = highest_crest(ds)
    d, H = 0.2, 0.04
    travelled = (crest > 1.0 + d) & (crest < 1.0 + 11 * d)  # ten depths, after it has settled
    assert crest[travelled].max() - crest[travelled].min() > 9 * d
    speed = np.polyfit(t[travelled], crest[travelled], 1)[0]
    expected = np.sqrt(9.81 * (d + H))
    assert abs(speed / expected - 1.0) < 0.03, f"{speed:.4f} m/s vs {expected:.4f} m/s"
    assert height[travelled][-1] > 0.9 * height[0], (height[0], height[travelled][-1])
