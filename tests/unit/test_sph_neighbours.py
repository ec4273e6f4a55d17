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


@pytest.mark.parametrize("dimensions", [2, 3])
def test_neighbours_at_the_edge_of_the_support_are_found_from_anywhere_in_a_cell(dimensions):
    # a neighbour just inside R, in any direction, from query points at the corners and
    # the middle of their cells, is in the list: whatever cells a search skips, it may not
    # skip these (the grid's cell edges are read per axis, so the test holds for any)
    s = SphSolver(_case(dimensions), "cpu")
    f = s.fluid
    g = s.fluid_grid.grid
    R = s.radius
    rng = np.random.default_rng(11)
    cap = s.neighbours.lists.fluid.shape[0] // 2  # a query and its shell; room in its list for others near it
    axes = [0, 2] if dimensions == 2 else [0, 1, 2]
    grid_dirs = np.array(np.meshgrid(*[[-1, 0, 1]] * len(axes), indexing="ij")).reshape(len(axes), -1).T
    grid_dirs = grid_dirs[np.any(grid_dirs != 0, axis=1)]
    random_dirs = rng.normal(size=(cap - 1 - len(grid_dirs), len(axes)))
    dirs = np.zeros((cap - 1, 3))
    dirs[:, axes] = np.concatenate([grid_dirs, random_dirs])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    cell = 1.0 / np.broadcast_to(np.array(g.inv_cell, dtype=float), (3,))
    origin = np.array(g.origin)
    # query points in cells 0.03 m apart along x, at offsets within their cells from a corner to the middle
    offsets = [(0.001, 0.001, 0.001), (0.999, 0.999, 0.999), (0.999, 0.001, 0.5), (0.5, 0.5, 0.999)]
    queries = []
    for k, off in enumerate(offsets):
        base = np.array([0.015 + 0.03 * k, 0.02, 0.03])
        q = origin + (np.floor((base - origin) / cell) + off) * cell
        if dimensions == 2:
            q[1] = 0.0
        queries.append(q)
    shells = [q + (1.0 - 1e-5) * R * dirs for q in queries]
    placed = np.concatenate([np.concatenate([[q], sh]) for q, sh in zip(queries, shells)])
    # the other particles anywhere above, more than R from every query point
    rest = rng.uniform([0.002, 0.002, 0.06], [0.118, 0.038, 0.078], (f.count - len(placed), 3))
    if dimensions == 2:
        rest[:, 1] = 0.0
    f.x.assign(np.concatenate([placed, rest]).astype(np.float32))
    names = f.ident.numpy().copy()  # who is where, before the sort moves them
    s._update_neighbourhoods()
    ident = f.ident.numpy()
    lists = s.neighbours.lists
    fc, fl = lists.fluid_count.numpy(), lists.fluid.numpy()
    for k in range(len(queries)):
        query, shell = names[k * cap], set(names[k * cap + 1 : (k + 1) * cap])
        i = int(np.nonzero(ident == query)[0][0])
        found = set(ident[fl[: fc[i], i]])
        assert fc[i] < 2 * cap and shell <= found, f"query {k}: {len(shell - found)} of {len(shell)} missing"


@pytest.mark.parametrize("dimensions", [2, 3])
def test_padded_copies_that_the_loops_gather_match_the_state(dimensions):
    # the neighbour loops read positions and boundary samples from vec4 copies (gather.py):
    # they must be the state's own values, after a sort and after a step
    s = SphSolver(_case(dimensions), "cpu")
    f = s.fluid
    x = f.x.numpy()
    f.x.assign(x[np.random.default_rng(2).permutation(len(x))])
    s._update_neighbourhoods()
    for _ in range(2):
        xp = f.xp.numpy()
        assert np.array_equal(xp[:, :3], f.x.numpy()) and np.all(xp[:, 3] == 0.0)
        s.step(min(s.stable_dt(), s.case.spec.time.max_dt))
    xv = s.boundary.xv.numpy()
    assert np.array_equal(xv[:, :3], s.boundary.x.numpy()) and np.array_equal(xv[:, 3], s.boundary.volume.numpy())
