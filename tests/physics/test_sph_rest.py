"""A tank of water at rest for 2 s (SPH backend, both pressure solvers): the pressure on the
bed is hydrostatic and the particles stay where they are.

The bed pressure is the mean of 20 frames, read from ``pressure()`` at the cell centres as
for the grid backend. The frames come 5, 7 and 13 ms apart in turn, so that the run loop
reaches them in two, three or several steps of different lengths: the pressure must not
depend on how the steps fall. With a per-step solver tolerance it read 0.76 to 1.02 of
rho g d at such intervals, and with the last step's pressure instead of the frame's mean
0.91 at 5 ms (docs/sph_solver.md, "Still water").
"""

import numpy as np
import pytest

from gridwaves.sph.solver import SphSolver
from tests.conftest import advance, case_with, set_sph_state

DEPTH = 0.05  # m
SOLVERS = ["iisph", "dfsph"]


@pytest.fixture(scope="module", params=SOLVERS)
def rested(request):
    from gridwaves.device import init_warp

    cpu = init_warp().get_device("cpu")
    case = case_with("swell_2d.toml", "domain.length=0.2", "domain.height=0.1", "domain.cell_size=0.005",
                     f"water.level={DEPTH}", "wave=[]", "output.gauges=[]", f'sph.solver="{request.param}"')  # fmt: skip
    s = SphSolver(case, cpu)
    advance(s, 1.5)
    x_mid = s.particles()["position"]
    advance(s, 1.8)
    bed = []
    for k in range(20):
        advance(s, s.time + (0.005, 0.007, 0.013)[k % 3])
        p = s.pressure()[2:-2, 0, :]  # away from the side walls
        bed.append(1.5 * p[:, 0] - 0.5 * p[:, 1])  # the two lowest cell centres extrapolated to the bed
    return {"solver": s, "x_mid": x_mid, "bed": np.mean(bed, axis=0), "method": request.param}


def test_bed_pressure_is_hydrostatic(rested):
    expected = 1000.0 * 9.81 * DEPTH
    ratio = rested["bed"].mean() / expected
    assert abs(ratio - 1.0) < 0.02, ratio
    assert rested["solver"].density_error < 1e-3


def test_particles_do_not_drift(rested):
    s = rested["solver"]
    drift = np.linalg.norm(s.particles()["position"] - rested["x_mid"], axis=1) / (s.time - 1.5)
    assert drift.max() < 5e-3, f"largest mean speed over the last 0.5 s {drift.max():.2e} m/s"


def test_particles_are_still(rested):
    speed = np.linalg.norm(rested["solver"].particles()["velocity"], axis=1)
    assert speed.max() < 5e-3, f"max particle speed {speed.max():.2e} m/s"


@pytest.mark.parametrize("method", SOLVERS)
def test_steps_capped_by_max_dt_remove_the_compression(cpu, method):
    """A step of time.max_dt, shorter than the stable step, is the driver's full step: it
    removes the whole existing compression, not the share max_dt / stable_dt of it (which
    let the compression of a deep column build up over the steps, to 0.18 % in the 255k
    benchmark against its 0.05 % tolerance)."""
    case = case_with("swell_2d.toml", "domain.length=0.1", "domain.height=0.1", "domain.cell_size=0.005",
                     f"water.level={DEPTH}", "wave=[]", "output.gauges=[]", "time.max_dt=2e-4",
                     f'sph.solver="{method}"')  # fmt: skip
    s = SphSolver(case, cpu)
    x = s.fluid.x.numpy()
    x[:, 2] *= 0.99  # squeeze the column by 1 %
    set_sph_state(s, x=x)
    squeezed = s.density_error
    assert squeezed > 5e-3
    assert s.stable_dt() > 2.0 * case.spec.time.max_dt
    s.step(case.spec.time.max_dt)
    # the solve stops on its linear prediction meeting the 0.05 % tolerance; the state it
    # leaves must meet the backend's target, 0.1 % (0.06 % measured; 0.90 % without the fix)
    assert s.density_error < 1e-3, (squeezed, s.density_error)
