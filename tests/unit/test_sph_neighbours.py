"""Neighbour search on the sorted uniform grid against brute force, in 2D and 3D."""

import numpy as np
import pytest

from gridwaves.case import Case, validate_raw
from gridwaves.device import init_warp
from gridwaves.sph.solver import SphSolver

wp = init_warp()


def _case(dimensions):
    dom = {"dimensions": dimensions, "length": 0.12, "height": 0.08, "cell_size": 0.01}
    if dimensions == 3:
        dom["width"] = 0.04
    raw = {"domain": dom, "water": {"level": 0.05}, "block": [{"min": [0.06, 0.0] + ([] if dimensions == 2 else []),
           "max": [0.08, 0.02]}] if dimensions == 2 else [{"min": [0.06, 0.0, 0.0], "max": [0.08, 0.02, 0.02]}],
           "time": {"duration": 0.1}, "output": {"interval": 0.1}}  # fmt: skip
    return Case(validate_raw(raw), None, raw)


@pytest.mark.parametrize("dimensions", [2, 3])
def test_lists_match_brute_force_after_disorder(dimensions):
    s = SphSolver(_case(dimensions), "cpu")
    f = s.fluid
    rng = np.random.default_rng(5)
    x = f.x.numpy()
    jitter = rng.uniform(-0.45, 0.45, x.shape) * s.spacing
    if dimensions == 2:
        jitter[:, 1] = 0.0
    x = x + jitter
    x = x[rng.permutation(len(x))]  # out of cell order, as after a step
    f.x.assign(x)
    s._update_neighbourhoods()
    x = f.x.numpy()
    bx = s.boundary.x.numpy()
    lists = s.neighbours.lists
    fc, fl = lists.fluid_count.numpy(), lists.fluid.numpy()
    bc, bl = lists.boundary_count.numpy(), lists.boundary.numpy()
    r2 = s.radius**2
    for i in range(len(x)):
        d2 = np.sum((x - x[i]) ** 2, axis=1)
        expect = set(np.nonzero(d2 < r2)[0]) - {i}
        assert set(fl[: fc[i], i]) == expect
        db2 = np.sum((bx - x[i]) ** 2, axis=1)
        assert set(bl[: bc[i], i]) == set(np.nonzero(db2 < r2)[0])
    assert lists.overflow.numpy()[0] == 0
    # particles are sorted by cell: the cell index never decreases along the arrays
    g = s.fluid_grid.grid
    cells = np.floor((x - np.array(g.origin)) * g.inv_cell).astype(int)
    key = cells[:, 0] + g.nx * (cells[:, 1] + g.ny * cells[:, 2])
    assert np.all(np.diff(key) >= 0)


def test_two_dimensional_search_is_planar():
    s = SphSolver(_case(2), "cpu")
    g = s.fluid_grid.grid
    assert g.ny == 1 and g.reach_y == 0
    assert np.all(s.fluid.x.numpy()[:, 1] == 0.0) and np.all(s.boundary.x.numpy()[:, 1] == 0.0)
    # the 2D kernel normalisation: interior lattice particles have exactly the rest density
    rho = s.fluid.density.numpy()
    assert np.median(rho) == pytest.approx(1.0, abs=1e-5)
