"""The grid solver stores the box's height only up to the water's reach (gridwaves/grid/extent.py):
it steps as if it stored the whole box, bit for bit, grows as the water rises, resumes from a
state of any height, needs memory for the water and not for the box, and the simulation's
fields still cover the box."""

import numpy as np
import pytest

from gridwaves.grid import estimate_memory
from tests.conftest import case_with
from tests.unit.test_grid_state import device_arrays

LOW = 48  # cells stored at the start: the breaker's crest must make the solver store more


def tall_breaker(band, height=1.6):
    # the plunging breaker at 2 cm over 0.5 m of water, in a box mostly air
    return case_with("plunging_2d.toml", "domain.cell_size=0.02", f"domain.height={height}", "water.level=0.5",
                     f'grid.narrow_band="{band}"')  # fmt: skip


def by_id(solver):
    pt = solver.flip_particles
    n = pt.count
    return pt.x.numpy()[:n][np.argsort(pt.ident.numpy()[:n])]


def assert_same_state(part, whole):
    """``part`` (storing the lowest cells) holds what ``whole`` (the whole box) holds there,
    and ``whole`` holds air above them."""
    top = part.top
    np.testing.assert_array_equal(by_id(part), by_id(whole))
    phi = whole.levelset.phi.numpy()
    np.testing.assert_array_equal(part.levelset.phi.numpy(), phi[:, :, :top])
    assert (phi[:, :, top - 1 :] > 0).all()
    for c in (0, 2):
        np.testing.assert_array_equal(part.vel[c].numpy(), whole.vel[c].numpy()[:, :, : part.vel[c].shape[2]])


@pytest.mark.parametrize("band", ["off", "on"])
def test_a_low_stored_part_grows_with_the_water_and_steps_as_the_whole_box(cpu, band):
    from gridwaves.grid.solver import FlipSolver

    case = tall_breaker(band)
    part, whole = FlipSolver(case, cpu, top=LOW), FlipSolver(case, cpu, top=case.spec.domain.shape[2])
    assert whole.top == 80 and part.top == LOW
    for _ in range(100):
        part.step(0.004)
        whole.step(0.004)
    # the crest rose into the margin: the solver stores a tile more, still less than the box
    assert LOW < part.top < whole.top, part.top
    assert float(part.speed.numpy()[1]) < (part.top - 8) * case.spec.domain.cell_size
    assert_same_state(part, whole)

    # a state of the grown height resumes in a solver that starts lower: the same steps
    resumed = FlipSolver(case, cpu, top=LOW)
    resumed.restore(part.state())
    assert resumed.top == part.top
    for _ in range(8):
        part.step(0.004)
        resumed.step(0.004)
    np.testing.assert_array_equal(by_id(resumed), by_id(part))
    np.testing.assert_array_equal(resumed.levelset.phi.numpy(), part.levelset.phi.numpy())


def test_the_solver_stores_the_water_not_the_box(cpu):
    from gridwaves.grid.solver import FlipSolver

    cases = [tall_breaker("off", height) for height in (1.6, 6.4)]
    solvers = [FlipSolver(case, cpu) for case in cases]
    assert [s.top for s in solvers] == [64, 64]  # the water's reach and its margin, whatever the box
    stored = [sum(a.capacity for a in device_arrays(s).values()) for s in solvers]
    # a box four times as tall: the same arrays (the solids' distance at the nodes too)
    assert stored[1] == stored[0], stored
    # the estimate grows only by the box-high bytes outside the solver (the output's fields)
    short, tall = (estimate_memory(case) for case in cases)
    assert tall < 1.2 * short, (short, tall)


def test_the_simulation_reads_fields_over_the_whole_box(cpu):
    from gridwaves.simulation import Simulation

    case = tall_breaker("off", 3.2)
    sim = Simulation(case, backend="grid", device="cpu")
    nx, ny, nz = case.spec.domain.shape
    top = sim.solver.top
    assert top < nz
    phi = sim.indicator()
    assert phi.shape == (nx, ny, nz)
    np.testing.assert_array_equal(phi[:, :, :top], sim.solver.levelset.phi.numpy())
    assert (phi[:, :, top:] > 0).all()
    u, v, w = sim.velocity()
    assert u.shape == (nx, ny, nz) and np.isnan(u[:, :, top:]).all() and np.isfinite(u[:, :, :10]).any()
    assert sim.pressure().shape == (nx, ny, nz)
    faces = sim.face_velocity()
    assert [f.shape for f in faces] == [(nx + 1, ny, nz), (nx, ny + 1, nz), (nx, ny, nz + 1)]
    # the surface read from the stored part is the still water's
    eta = sim.eta()
    assert np.nanmax(np.abs(eta)) < 0.5 * case.spec.domain.cell_size
