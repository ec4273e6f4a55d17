"""The viscous accelerations of the SPH backend (gridwaves/sph/forces.py): on a parabolic
shear flow the Morris term is nu times the Laplacian of the velocity, to the operator's
lattice error, and XSPH pulls each particle towards its neighbours' mean velocity."""

import numpy as np
import pytest

from gridwaves.device import init_warp
from gridwaves.sph.solver import SphSolver
from tests.conftest import case_with, set_sph_clock, set_sph_state

init_warp()
DT = 1e-3
A = 40.0  # s^-1 m^-1: v_x = A (z - z_c)^2


def _acceleration(solver, v):
    """The non-pressure acceleration of every particle with velocities v, as a step of
    DT at t = 0 starts."""
    set_sph_state(solver, v=v)
    set_sph_clock(solver, DT)
    solver._accelerate()
    return solver.fluid.accel.numpy().astype(np.float64)


def _interior(solver):
    """Particles at least two support radii from the column's sides, bed and top."""
    x = solver.fluid.x.numpy().astype(np.float64)
    lo, hi = x.min(axis=0), x.max(axis=0)
    m = 2.0 * solver.radius
    return (x[:, 0] > lo[0] + m) & (x[:, 0] < hi[0] - m) & (x[:, 2] > lo[2] + m) & (x[:, 2] < hi[2] - m)


def _parabolic_shear(solver):
    x = solver.fluid.x.numpy().astype(np.float64)
    zc = 0.5 * (x[:, 2].min() + x[:, 2].max())
    v = np.zeros_like(x)
    v[:, 0] = A * (x[:, 2] - zc) ** 2
    return v


def test_morris_term_is_nu_times_the_laplacian(cpu):
    accelerations = {}
    for nu in (1e-3, 4e-3):
        solver = SphSolver(case_with("dam_break_2d.toml", "domain.cell_size=0.01", "sph.viscosity=0.0",
                                     f"water.viscosity={nu}"), cpu)  # fmt: skip
        inner = _interior(solver)
        assert inner.sum() > 50
        accelerations[nu] = a = _acceleration(solver, _parabolic_shear(solver))[inner]
        # the Laplacian of v_x = A (z - z_c)^2 is 2 A. The lattice sum with 20 neighbours
        # (R = 2.5 spacings) gives 0.81 of the continuum operator, whatever the spacing (a
        # plane lattice summed in NumPy: 0.81 at R = 2.5 spacings, 0.95 at 5 or more, the
        # rest being the 0.01 R^2 regularisation), so the tolerance is 20 %, not 5 %
        laplacian = 2.0 * A * nu
        assert 0.8 * laplacian < a[:, 0].mean() < 1.05 * laplacian
        assert np.ptp(a[:, 0]) < 0.01 * laplacian  # the same at every interior particle
        # divergence-free: nothing across the flow beyond gravity
        np.testing.assert_allclose(a[:, 2], -solver.gravity, atol=0.01 * laplacian)
    np.testing.assert_allclose(accelerations[4e-3][:, 0], 4.0 * accelerations[1e-3][:, 0], rtol=1e-4)
    # a linear shear has no Laplacian
    x = solver.fluid.x.numpy().astype(np.float64)
    v = np.zeros_like(x)
    v[:, 0] = 5.0 * x[:, 2]
    a = _acceleration(solver, v)[inner]
    assert np.abs(a[:, 0]).max() < 0.01 * laplacian


def test_xsph_pulls_towards_the_neighbours_mean(cpu):
    c = 0.01  # sph.viscosity: the velocity moves this share towards the neighbours' kernel mean in a step
    solver = SphSolver(case_with("dam_break_2d.toml", "domain.cell_size=0.01", f"sph.viscosity={c}",
                                 "water.viscosity=0.0"), cpu)  # fmt: skip
    v = _parabolic_shear(solver)
    a = _acceleration(solver, v)
    inner = _interior(solver)
    # the kernel mean of a parabola exceeds its value by A <z^2>_W > 0: every interior
    # particle is pulled forward, by c times that gap, whatever its speed
    gap = a[inner, 0] * DT / c
    assert (gap > 0).all()
    np.testing.assert_allclose(gap, gap.mean(), rtol=0.05)
    # a uniform flow has nothing to smooth
    a = _acceleration(solver, np.tile([0.3, 0.0, 0.0], (solver.fluid.count, 1)))
    assert np.abs(a[inner, 0]).max() < 1e-3
