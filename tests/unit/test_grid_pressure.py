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


def poisson_stencil(shape, seed=0):
    """A 7-point SPD stencil with uneven couplings, air cells (no unknown) and a surface."""
    rng = np.random.default_rng(seed)
    water = rng.random(shape) < 0.9
    cx, cy, cz = (rng.uniform(0.5, 1.0, shape).astype(np.float32) for _ in range(3))
    for c, axis in ((cx, 0), (cy, 1), (cz, 2)):
        idx = [slice(None)] * 3
        idx[axis] = slice(-1, None)
        c[tuple(idx)] = 0.0  # no coupling past the last cell
        c *= water & np.roll(water, -1, axis)
    diag = (cx + cy + cz + np.roll(cx, 1, 0) * (np.arange(shape[0]) > 0)[:, None, None]
            + np.roll(cy, 1, 1) * (np.arange(shape[1]) > 0)[None, :, None]
            + np.roll(cz, 1, 2) * (np.arange(shape[2]) > 0)[None, None, :] + 0.5)  # fmt: skip
    diag = np.where(water, diag, 0.0).astype(np.float32)
    return [a.astype(np.float32) for a in (diag, cx, cy, cz)], rng.standard_normal(shape).astype(np.float32)


def test_one_block_bottom_levels_repeat_the_level_by_level_v_cycle(cpu, monkeypatch):
    import warp as wp

    from gridwaves.grid import multigrid
    from gridwaves.grid.layout import make_grid

    grid = make_grid((32, 32, 32), 0.1, 3)
    (diag, cx, cy, cz), r = poisson_stencil((32, 32, 32))
    z = []
    for bottom_cells in (multigrid.BOTTOM_CELLS, 0):
        monkeypatch.setattr(multigrid, "BOTTOM_CELLS", bottom_cells)
        mg = multigrid.MultigridPCG(grid, cpu)
        mg.set_matrix(*(wp.array(a, dtype=float, device=cpu) for a in (diag, cx, cy, cz)))
        out = wp.zeros(r.shape, dtype=float, device=cpu)
        mg.precondition(wp.array(r, dtype=float, device=cpu), out)
        z.append((mg.first_bottom, out.numpy()))
    # 32^3: levels 32, 16, 8, the last two in the one-block kernel; then none of them
    assert (z[0][0], z[1][0]) == (1, 3)
    assert np.abs(z[0][1]).max() > 0
    np.testing.assert_array_equal(z[0][1], z[1][1])


def test_the_device_loop_and_the_host_loop_solve_alike(cpu):
    """The iterations looping on the device's flag (one recorded graph per solve) and from
    the host (CUDA without conditional graph nodes) make the same solve, bit for bit."""
    import warp as wp

    s = solver_after_steps(cpu, 'grid.pressure_solver="mgpcg"', steps=1)
    s.mg.set_matrix(s.diag, s.cx, s.cy, s.cz)
    results = []
    for device_loop in (True, False):
        s.q.zero_()
        s.mg._graphs.clear()
        s.mg._device_loop = lambda flag=device_loop: flag
        its, rel = s.mg.solve(s.rhs, s.q, 1e-6, 200)
        assert 1 < its < 200 and rel <= 1e-6
        results.append((its, rel, s.q.numpy()))
    assert results[0][:2] == results[1][:2]
    np.testing.assert_array_equal(results[0][2], results[1][2])
    # the iteration limit stops it, with the residual reached
    s.q.zero_()
    its, rel = s.mg.solve(s.rhs, s.q, 1e-6, 2)
    assert its == 2 and rel > 1e-6
    # no right-hand side: x = 0 whatever the guess, without iterating
    s.q.fill_(1.0)
    assert s.mg.solve(wp.zeros_like(s.rhs), s.q, 1e-6, 200) == (0, 0.0)
    assert not s.q.numpy().any()


def test_the_solve_leaves_the_cells_above_the_water_alone(cpu):
    """Cells from the highest unknown up are skipped by every kernel of the solve: what
    they hold from earlier solves (here: noise) changes nothing below, bit for bit."""
    import warp as wp

    from gridwaves.grid import multigrid
    from gridwaves.grid.layout import make_grid

    shape = (32, 32, 32)
    (diag, cx, cy, cz), b = poisson_stencil(shape, seed=1)
    above = np.arange(32) >= 20
    for a in (diag, cx, cy, cz):
        a[:, :, above] = 0.0
    cz[:, :, 19] = 0.0  # no coupling into the air above
    rng = np.random.default_rng(2)
    solutions = []
    for noisy in (False, True):
        mg = multigrid.MultigridPCG(make_grid(shape, 0.1, 3), cpu)
        mg.set_matrix(*(wp.array(a, dtype=float, device=cpu) for a in (diag, cx, cy, cz)))
        if noisy:
            for arr in [mg.r, mg.z, mg.p, mg.ap] + [a for lvl in mg.levels[1:] for a in (lvl.x, lvl.b)]:
                arr.assign(rng.standard_normal(arr.shape).astype(np.float32))
            z_before = mg.z.numpy()
        q = wp.zeros(shape, dtype=float, device=cpu)
        its, rel = mg.solve(wp.array(b * (diag != 0), dtype=float, device=cpu), q, 1e-6, 200)
        assert rel <= 1e-6 and its > 2
        if noisy:  # the preconditioned residual was never written above the top
            np.testing.assert_array_equal(mg.z.numpy()[:, :, above], z_before[:, :, above])
        solutions.append((its, q.numpy()))
    assert int(mg.top.numpy()[0]) == 20
    assert solutions[0][0] == solutions[1][0]
    water = diag != 0
    np.testing.assert_array_equal(solutions[0][1][water], solutions[1][1][water])
