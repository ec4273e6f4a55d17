"""Dam break (Martin and Moyce 1952, n^2 = 2) with the SPH backend: the surge front against
Table 2, the density error, and no leaks after the surge hits the far wall.

One run of cases/dam_break_2d.toml (a = 0.1 m, 3200 particles) to t = 0.4 s serves all
tests: the front reaches the right wall (Z = 6) at about T = 4.5, t = 0.32 s.
"""

import numpy as np
import pytest

from gridwaves.analysis.validation import MARTIN_MOYCE_1952, martin_moyce_errors
from gridwaves.sph.boundary import fluid_region_distance
from gridwaves.sph.solver import SphSolver
from tests.conftest import case_with, run_to_file

A = 0.1  # column width (m)
G = 9.81
T_PER_S = np.sqrt(2 * G / A)
# Martin and Moyce (1952), Table 2, n^2 = 2
TABLE = np.column_stack([MARTIN_MOYCE_1952["T"], MARTIN_MOYCE_1952["Z"]])


@pytest.fixture(scope="module")
def run(cpu):
    case = case_with("dam_break_2d.toml", "time.duration=0.4")
    s = SphSolver(case, cpu)
    rec = {"T": [], "Z": [], "error": [], "iterations": [], "contacts": [], "leaks": [], "n": s.fluid.count}
    while s.time < 0.4 - 1e-9:
        st = s.step(min(s.stable_dt(), case.spec.time.max_dt, 0.4 - s.time))
        problem = s.health()
        assert problem is None, problem
        x = s.fluid.x.numpy()
        rec["T"].append(s.time * T_PER_S)
        rec["Z"].append(x[:, 0].max() / A)
        rec["error"].append(s.density_error)
        rec["iterations"].append(st["iterations"])
        rec["contacts"].append(st["wall_contacts"])
        if s.time > 0.3:  # the surge is at the far wall and climbing it
            rec["leaks"].append(int(np.count_nonzero(fluid_region_distance(case, x) < 0.0)))
    rec["solver"] = s
    return {k: np.asarray(v) if isinstance(v, list) else v for k, v in rec.items()}


def test_front_follows_martin_and_moyce(run):
    T_exp, err = martin_moyce_errors(run["T"], run["Z"])
    assert np.all(np.abs(err) < 0.10), dict(zip(T_exp, np.round(100 * err, 1)))


def test_front_speed_needs_no_gate_delay(run):
    # over 2 <= T <= 3 the front runs at a steady speed that the gate opening no longer affects
    T, Z = run["T"], run["Z"]
    sel = (T >= 2.0) & (T <= 3.0)
    speed = np.polyfit(T[sel], Z[sel], 1)[0]
    ref = np.polyfit(*TABLE[(TABLE[:, 0] >= 1.95) & (TABLE[:, 0] <= 3.0)].T, 1)[0]
    assert abs(speed / ref - 1.0) < 0.10, (speed, ref)


def test_density_error_and_iterations(run):
    assert run["error"].max() < 1.0e-3, run["error"].max()
    assert run["iterations"].max() < run["solver"].pressure_solver.max_iterations


def test_no_particle_inside_a_solid_after_the_impact(run):
    assert len(run["leaks"]) > 20 and run["leaks"].max() == 0
    x = run["solver"].fluid.x.numpy()
    assert x[:, 0].max() > 0.6 - 0.01  # the surge did reach the wall
    # the boundary particles carry the impact; the kinematic wall condition only catches
    # a few thin-film particles
    assert run["contacts"].mean() < 0.01 * run["n"]


def test_bed_pressure_after_release_follows_the_grid_backend(cpu, tmp_path):
    # the grid's projection gives the release pressure at once (0.25 rho g H averaged under the
    # column, the incompressible release solution) and its rise as the column falls; SPH
    # builds its pressure from none over the first steps, and single frames are noisy
    case = case_with("dam_break_2d.toml", "domain.cell_size=0.01", "time.duration=0.06", "output.interval=0.005",
                     'output.fields=["pressure"]', "output.gauges=[]")  # fmt: skip
    bed = {}
    for backend in ("grid", "sph"):
        ds, _ = run_to_file(case, backend, tmp_path / f"{backend}.nc", cpu)
        bed[backend] = ds.pressure.isel(time=slice(1, None), y=0).values[:, 0, :10].mean()
    assert abs(bed["sph"] / bed["grid"] - 1.0) < 0.10, bed
