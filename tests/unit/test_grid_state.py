"""The grid solver's state: every device array it holds is either carried by state() or
named as rebuilt each step, fixed by the case, or output scratch (gridwaves/grid/state.py),
and what state() carries is enough to replay the steps bit for bit."""

import numpy as np
import warp as wp

from gridwaves.grid import state as grid_state
from tests.conftest import case_with


def device_arrays(obj, path="", seen=None):
    """Attribute path -> Warp array, for every array reachable from ``obj`` through the
    attributes of gridwaves objects, lists and tuples."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return {}
    seen.add(id(obj))
    if isinstance(obj, wp.array):
        return {path: obj}
    found = {}
    if isinstance(obj, (list, tuple)):
        for i, item in enumerate(obj):
            found.update(device_arrays(item, f"{path}.{i}" if path else str(i), seen))
    elif type(obj).__module__.startswith("gridwaves") and hasattr(obj, "__dict__"):
        for name, value in vars(obj).items():
            found.update(device_arrays(value, f"{path}.{name}" if path else name, seen))
    return found


def band_solver(cpu):
    from gridwaves.grid.solver import FlipSolver

    case = case_with("bench_3d.toml", "domain.cell_size=0.0625", 'grid.narrow_band="on"', "grid.band_cells=2",
                     "output.gauges=[[0.5, 0.5]]")  # fmt: skip
    solver = FlipSolver(case, cpu)
    solver.indicator_columns(np.array([[0.5, 0.5]]))  # the output readers' scratch exists too
    solver.velocity()
    solver.pressure()
    return solver


def covered(path, groups):
    return any(path == p or path.startswith(p + ".") for p in groups)


def test_every_device_array_is_carried_or_named_as_rebuilt(cpu):
    solver = band_solver(cpu)
    solver.step(0.005)
    carried = {*grid_state.CARRIED.values(), *grid_state.CARRIED_BAND.values(), *grid_state.PARTICLES.values(),
               *grid_state.AFFINE.values()}  # fmt: skip
    groups = (*carried, *grid_state.REBUILT, *grid_state.FIXED, *grid_state.OUTPUT)
    arrays = device_arrays(solver)
    assert len(arrays) > 40
    unnamed = sorted(p for p in arrays if not covered(p, groups))
    assert not unnamed, f"arrays in no group of gridwaves/grid/state.py: {unnamed}"


def test_the_carried_state_replays_the_steps_bit_for_bit(cpu):
    solver = band_solver(cpu)
    for _ in range(3):
        solver.step(0.005)
    saved = solver.state()
    for _ in range(3):
        solver.step(0.005)
    x, phi = solver.flip_particles.x.numpy()[: solver.flip_particles.count].copy(), solver.levelset.phi.numpy().copy()
    solver.restore(saved)
    assert solver.step_index == 3
    for _ in range(3):
        solver.step(0.005)
    np.testing.assert_array_equal(solver.flip_particles.x.numpy()[: solver.flip_particles.count], x)
    np.testing.assert_array_equal(solver.levelset.phi.numpy(), phi)
