"""Water volume is conserved through the 2D plunging breaker (grid backend, coarse grid)."""

import numpy as np

from tests.conftest import case_with, run_to_file


def test_plunging_breaker_keeps_its_volume(cpu, tmp_path):
    case = case_with("plunging_2d.toml", "domain.cell_size=0.02")
    ds, solver = run_to_file(case, "grid", tmp_path / "plunging.nc", cpu)
    volume = ds.water_volume.values
    drift = np.abs(volume / volume[0] - 1.0).max()
    assert drift < 0.01, f"volume drift {100 * drift:.2f}%"
    # the wave did run: the surface rose well above still water
    assert np.nanmax(ds.eta.values) > 0.05
