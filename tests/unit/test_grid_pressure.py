"""The pressure projection of the grid backend: both solvers, divergence, multigrid scaling."""

import numpy as np
import pytest

from tests.conftest import case_with


def solver_after_steps(cpu, *overrides, steps=3, dt=0.002):
    from gridwaves.grid import make_solver

    s = make_solver(case_with("dam_break_2d.toml", *overrides), cpu)
    for _ in range(steps):
        s.step(dt)
    return s


def weighted_divergence(s):
    """Per water cell, dx * sum_f s_f w_f u_f after the projection (m/s)."""
    wu, _, ww = (w.numpy() for w in s.weights)
    u, _, w = (v.numpy() for v in s.vel)
    div = (wu[1:] * u[1:] - wu[:-1] * u[:-1]) + (ww[:, :, 1:] * w[:, :, 1:] - ww[:, :, :-1] * w[:, :, :-1])
    return div[s.active.numpy() == 1]


def test_projection_leaves_a_divergence_free_field(cpu):
    s = solver_after_steps(cpu)
    # re-run only the projection on the current state, as the step does
    s._build_pressure_system()
    s._solve_pressure()
    s._subtract_pressure_gradient()
    assert s.last_residual <= s.tolerance
    div = np.abs(weighted_divergence(s))
    speed = float(np.abs(s.vel[0].numpy()).max() + np.abs(s.vel[2].numpy()).max())
    assert div.max() < 1e-3 * speed, (div.max(), speed)


def test_warp_mgpcg_and_pyamg_solve_the_same_system(cpu):
    from gridwaves.grid import amg

    s = solver_after_steps(cpu, 'grid.pressure_solver="mgpcg"')
    arrays = [a.numpy() for a in (s.diag, s.cx, s.cy, s.cz, s.rhs)]
    q_amg, its_amg, rel_amg = amg.solve(*arrays, np.zeros_like(arrays[0]), 1e-8, 500)
    s.q.zero_()
    s.mg.set_matrix(s.diag, s.cx, s.cy, s.cz)
    its_mg, rel_mg = s.mg.solve(s.rhs, s.q, 1e-8, 500)
    assert rel_amg <= 1e-8 and rel_mg <= 1e-8
    q_mg = s.q.numpy()
    active = s.active.numpy() == 1
    scale = np.abs(q_amg[active]).max()
    assert scale > 0
    np.testing.assert_allclose(q_mg[active], q_amg[active], atol=1e-5 * scale)


def mg_iterations(cpu, size):
    from gridwaves.grid.bench import bench_case
    from gridwaves.grid import make_solver

    s = make_solver(bench_case(size, 2, ['grid.pressure_solver="mgpcg"']), cpu)
    s.step(0.25 / size)
    s.q.zero_()
    s.mg.set_matrix(s.diag, s.cx, s.cy, s.cz)
    its, rel = s.mg.solve(s.rhs, s.q, 1e-5, 200)
    assert rel <= 1e-5
    return its


def test_multigrid_iterations_stay_flat_under_refinement(cpu):
    its = [mg_iterations(cpu, n) for n in (32, 64, 128)]
    # a plain CG needs about twice the iterations per doubling; MGPCG should not grow
    assert its[2] <= its[0] + 2, its


@pytest.mark.parametrize("tol", [1e-3, 1e-6])
def test_solver_stops_at_the_requested_tolerance(cpu, tol):
    s = solver_after_steps(cpu, f"grid.tolerance={tol}", 'grid.pressure_solver="mgpcg"')
    assert s.last_residual <= tol
    s2 = solver_after_steps(cpu, f"grid.tolerance={tol}", 'grid.pressure_solver="amg"')
    assert s2.last_residual <= tol
