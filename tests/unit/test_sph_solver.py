"""The SPH solver as the simulation loop sees it: health checks, the captured step, the
interface through the shared loop and writer, the benchmark."""

import math

import numpy as np
import pytest

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.errors import UserError
from gridwaves.sph.bench import bench_sph
from gridwaves.sph.pressure import DIVERGENCE
from gridwaves.sph.solver import SphSolver
from tests.conftest import case_with, run_to_file, set_sph_clock, set_sph_state


@pytest.fixture
def solver(cpu):
    return SphSolver(case_with("dam_break_2d.toml", "domain.cell_size=0.01"), cpu)


def test_health_is_quiet_at_the_start(solver):
    assert solver.health() is None
    assert solver.diagnostics()["density_error"] < 1e-5


def test_health_reports_nan_with_its_location(solver):
    v = solver.fluid.v.numpy()
    v[17] = np.nan
    where = tuple(solver.fluid.x.numpy()[17])
    set_sph_state(solver, v=v)
    problem = solver.health()
    assert "NaN" in problem.cause
    assert np.allclose(problem.location, where, atol=solver.spacing)


def test_health_reports_particles_leaving_the_domain(solver):
    x = solver.fluid.x.numpy()
    x[3, 2] = -0.01
    set_sph_state(solver, x=x)
    problem = solver.health()
    assert "left the domain" in problem.cause and problem.location[2] == pytest.approx(-0.01)


def test_health_reports_speed_past_the_bound(solver):
    v = solver.fluid.v.numpy()
    v[5, 0] = 60.0  # output.max_speed is 50 m/s
    set_sph_state(solver, v=v)
    assert "exceeds output.max_speed" in solver.health().cause


def test_health_reports_a_compressed_fluid(solver):
    x = solver.fluid.x.numpy()
    x[:, [0, 2]] *= 0.95  # 10 % denser
    set_sph_state(solver, x=x)
    assert "density error" in solver.health().cause


def test_stable_dt_follows_cfl_and_forces(solver):
    s = solver.spacing
    dt = solver.stable_dt()
    # at rest: the force step 0.25 sqrt(h / g), h = R / 2
    assert dt == pytest.approx(0.25 * math.sqrt(0.5 * solver.radius / 9.81), rel=1e-9)
    v = solver.fluid.v.numpy()
    v[0, 0] = 4.0
    set_sph_state(solver, v=v)
    # a particle at 4 m/s may not advance more than cfl spacings
    dt = solver.stable_dt()
    assert 4.0 * dt + 0.5 * 9.81 * dt**2 == pytest.approx(solver.case.spec.time.cfl * s, rel=1e-6)


def _divergence_solve(solver, dt):
    """The divergence-free stage alone at the solver's current positions and velocities,
    as a step runs it (density pass, then the solve); returns its iteration count and the
    mean compression (max(e, 0)) its last iteration measured before its update."""
    ps = solver.pressure_solver
    set_sph_clock(solver, dt)
    solver._compute_density()
    ps.correct_divergence()
    return int(ps.iterations.numpy()[DIVERGENCE]), float(ps.error.numpy().astype(np.float64).mean())


def test_divergence_solve_removes_compression_from_a_cold_start(solver):
    dt = solver.case.spec.time.max_dt  # the tolerance applies unscaled
    tolerance = solver.pressure_solver.divergence_tolerance
    # at rest: the one iteration finds nothing to remove
    assert _divergence_solve(solver, dt) == (1, 0.0)
    assert not solver.fluid.v.numpy().any() and not solver.fluid.kappa_div.numpy().any()
    # a flow converging on the column's centre, rho_hat rising 2 % a step (4 times the tolerance)
    x = solver.fluid.x.numpy()
    rate = 0.02 / dt / 2.0  # D rho_hat / Dt = -div v = 2 rate in the x-z plane
    v = np.zeros_like(x)
    v[:, [0, 2]] = -rate * (x[:, [0, 2]] - x[:, [0, 2]].mean(axis=0))
    results = []
    for stale in (0.0, 50.0):  # whatever the last step's kappa_div, the solve starts from 0
        state = solver.state()
        state["v"] = v.astype(np.float32)
        state["kappa_div"] = np.full_like(state["kappa_div"], stale)
        solver.restore(state)
        iterations, last_error = _divergence_solve(solver, dt)
        assert iterations > 1 and last_error <= tolerance
        results.append(solver.fluid.v.numpy().copy())
        # the velocities it leaves: a new solve starts within the tolerance and stops after one iteration
        assert _divergence_solve(solver, dt)[0] == 1
        assert solver.pressure_solver.error.numpy().astype(np.float64).mean() <= tolerance
    np.testing.assert_array_equal(results[0], results[1])
    # it removed compression and only that: the flow still converges, less
    w = results[0]
    assert np.einsum("ij,ij->", w, v) > 0.0 and np.abs(w).sum() < np.abs(v).sum()


def test_captured_step_matches_uncaptured(cpu):
    case = case_with("dam_break_2d.toml", "domain.cell_size=0.01")
    runs = []
    for capture in (False, True):
        s = SphSolver(case, cpu, capture=capture)
        assert s.captured == capture
        its = [s.step(1e-3)["iterations"] for _ in range(6)]
        runs.append((s.particles()["position"], its))
    np.testing.assert_allclose(runs[0][0], runs[1][0], atol=1e-7)
    assert runs[0][1] == runs[1][1]


def test_runs_through_the_simulation_loop(cpu, tmp_path):
    case = case_with("dam_break_2d.toml", "domain.cell_size=0.01", "time.duration=0.04", "output.interval=0.005",
                     'output.fields=["eta", "h", "velocity", "phi", "pressure", "particles"]', "output.gauges=[[0.05], [0.3]]")  # fmt: skip
    ds, s = run_to_file(case, "sph", tmp_path / "dam.nc", cpu)
    assert ds.sizes["time"] == 9 and s.time == pytest.approx(0.04)
    nx, ny, nz = case.spec.domain.shape
    assert ds.phi.shape == (9, nz, ny, nx)
    phi = ds.phi.isel(time=0, y=0).values  # (z, x): water in the column, air beside it
    assert phi[2, 2] < 0 and phi[2, nx - 2] > 0
    u = ds.u.isel(time=-1).values
    assert np.isnan(u[0, 0, nx - 2]) and np.isfinite(u[1, 0, 2])
    # the bed under the column (lowest row of cells, 0 < x < 0.1 m) over the 40 ms after release:
    # pressure, and no burst past hydrostatic (how close it comes to the grid backend's is
    # tests/physics/test_sph_dam_break.py)
    p = ds.pressure.isel(time=slice(1, None), y=0).values
    assert p[:, 0, :10].mean() > 0.0 and (p[:, 0, :10] < 1000 * 9.81 * 0.2).all()
    assert (p[:, nz - 2, nx - 2] == 0.0).all()  # air
    assert int(ds.particle_count.values[-1]) == s.fluid.count
    assert np.isfinite(ds.gridwaves.series().gauge_eta.values).any()
    d = s.diagnostics()
    assert set(d) == {"water_volume", "kinetic_energy", "max_speed", "particle_count", "density_error"}
    assert d["water_volume"] == pytest.approx(0.1 * 0.2, rel=0.02) and d["kinetic_energy"] > 0


def test_bench_reports_positive_times(cpu):
    r = bench_sph(2000, cpu, steps=3)
    assert 1500 < r["particles"] < 2500 and r["warp_example_particles"] > 1500
    for key in ("substep_ms", "substep_mean_ms", "warp_example_ms_per_substep", "ratio_to_warp_example", "iterations",
                "iterations_median"):  # fmt: skip
        assert r[key] > 0, key
    assert set(r["phases_ms"]) == {"neighbours", "pressure", "forces", "integration"}
    assert all(v > 0 for v in r["phases_ms"].values())
    assert r["neighbours"]["same_neighbour_counts"] and r["neighbours"]["hashgrid_ms"] > 0
    assert r["density_error"] < 1e-3
    assert r["health"] is None and r["density_error_max"] < 1e-3 and r["steps_run"] == 3 + 2 * 3


def test_more_particles_than_the_lists_can_index_is_a_user_error(cpu, monkeypatch):
    import gridwaves.sph.solver as sph_solver

    case = case_with("dam_break_2d.toml")  # 3200 particles
    monkeypatch.setattr(sph_solver, "MAX_PARTICLES", 3000)
    with pytest.raises(UserError, match=r"3,200 fluid particles.*set a larger sph\.spacing"):
        SphSolver(case, cpu)
