"""A long run keeps its water: the 2D plunging breaker for 60 s at reduced size (grid backend)."""

import numpy as np

from tests.conftest import case_with, run_to_file


def test_sixty_seconds_of_plunging_breaker_keep_the_volume(cpu, tmp_path):
    case = case_with("plunging_2d.toml", "domain.cell_size=0.04", "time.duration=60.0", "time.max_dt=0.01",
                     "output.interval=1.0", 'output.fields=["eta", "h"]', "output.gauges=[]")  # fmt: skip
    ds, solver = run_to_file(case, "grid", tmp_path / "long.nc", cpu)
    volume = ds.water_volume.values
    assert ds.sizes["time"] == 61
    drift = np.abs(volume / volume[0] - 1.0).max()
    assert drift < 0.01, f"volume drift {100 * drift:.2f}%"
    z = solver.particles()["position"][:, 2]
    assert z.min() >= 0.0 and np.isfinite(z).all()
