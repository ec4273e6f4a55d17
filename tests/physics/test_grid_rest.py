"""A tank of water at rest stays at rest, with hydrostatic pressure (grid backend)."""

import numpy as np

from tests.conftest import advance, case_with


def test_tank_at_rest_for_two_seconds(cpu):
    from gridwaves.grid import make_solver

    case = case_with("swell_2d.toml", "domain.length=0.5", "domain.height=0.3", "wave=[]", "output.gauges=[]")
    solver = make_solver(case, cpu)
    volume0 = solver.diagnostics()["water_volume"]
    advance(solver, 2.0)
    speed = np.linalg.norm(solver.particles()["velocity"], axis=1)
    assert speed.max() < 1.0e-3, f"max particle speed {speed.max():.2e} m/s"
    # bed pressure: extrapolate the two lowest cell centres (z = dx/2, 3dx/2) to z = 0
    p = solver.pressure()[:, 0, :]
    bed = 1.5 * p[:, 0] - 0.5 * p[:, 1]
    expected = 1000.0 * 9.81 * 0.2
    assert np.all(np.abs(bed / expected - 1.0) < 0.01), (bed.min() / expected, bed.max() / expected)
    assert abs(solver.diagnostics()["water_volume"] / volume0 - 1.0) < 1e-3
