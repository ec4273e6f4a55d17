"""Dam break against Martin & Moyce (1952), n^2 = 2, grid backend at a CI-sized grid."""

import numpy as np

from gridwaves.analysis.events import dam_break_front
from gridwaves.analysis.validation import martin_moyce_errors, nondimensional_front
from tests.conftest import case_with, run_to_file


def test_front_follows_martin_and_moyce(cpu, tmp_path):
    case = case_with("dam_break_2d.toml")
    ds, _ = run_to_file(case, "grid", tmp_path / "dam.nc", cpu)
    T_exp, err = martin_moyce_errors(*nondimensional_front(dam_break_front(ds), case))
    assert np.all(np.abs(err) < 0.10), dict(zip(T_exp, np.round(100 * err, 1)))
    volume = ds.water_volume.values
    assert abs(volume[-1] / volume[0] - 1.0) < 0.01


def test_bed_pressure_of_a_frame_does_not_depend_on_how_its_steps_fall(cpu):
    # frames of 5 ms in steps of 2, 2 and 1 ms, or in three of 5/3 ms: the last step's own
    # pressure (rho q / dt) read 1144 against 896 Pa under the column at 60 ms, because the
    # part of q that removes what P2G left in the velocity does not scale with dt
    from gridwaves.grid import make_solver

    case = case_with("dam_break_2d.toml", "domain.cell_size=0.01", "output.gauges=[]")
    bed = {}
    for steps in ((0.002, 0.002, 0.001), (0.005 / 3,) * 3):
        solver = make_solver(case, cpu)
        for _ in range(12):
            solver.start_frame()
            for dt in steps:
                solver.step(dt)
        bed[steps] = np.nanmean(solver.pressure()[:10, 0, 0])
    a, b = bed.values()
    assert abs(a / b - 1.0) < 0.03, bed
