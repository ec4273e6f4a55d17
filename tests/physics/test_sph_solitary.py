"""A solitary wave travels at sqrt(g (d + H)) and keeps its height (SPH backend), run through
the shared simulation loop and NetCDF writer."""

import numpy as np

from tests.conftest import case_with, highest_crest, run_to_file


def test_solitary_wave_speed_and_height(cpu, tmp_path):
    # 20 particles per depth and a shorter tank keep it within a minute on one core
    case = case_with("solitary_2d.toml", "domain.cell_size=0.02", "domain.length=3.0", "time.duration=1.0")
    ds, solver = run_to_file(case, "sph", tmp_path / "solitary.nc", cpu)
    t, crest, height = highest_crest(ds)
    d, H = 0.2, 0.04
    travelled = (crest > 1.0 + d) & (crest < 3.0 - 2 * d)  # after it has settled, before the wall
    assert crest[travelled].max() - crest[travelled].min() > 5 * d
    speed = np.polyfit(t[travelled], crest[travelled], 1)[0]
    expected = np.sqrt(9.81 * (d + H))
    assert abs(speed / expected - 1.0) < 0.05, f"{speed:.4f} m/s vs {expected:.4f} m/s"
    assert abs(height[travelled][-1] / height[0] - 1.0) < 0.1, (height[0], height[travelled][-1])
    assert float(ds.density_error.max()) < 1.0e-3
