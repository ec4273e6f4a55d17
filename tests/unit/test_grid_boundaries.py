"""Solids on the grid: fractional face weights, and no water inside solids."""

import numpy as np

from tests.conftest import advance, case_with


def test_face_weights_of_a_sloped_bed(cpu):
    from gridwaves.grid.boundaries import upload_solids
    from gridwaves.grid.layout import make_grid

    # a 1:2 slope z = 0.5 (x - 0.1) from x = 0.1: the open fraction of each w-face
    # (the horizontal segment [x_i, x_i+1] at height z_k) is known exactly
    case = case_with("dam_break_2d.toml", "bed.profile=[[0.1, 0.0], [0.5, 0.2]]")
    g = make_grid(case.spec.domain.shape, case.spec.domain.cell_size, 2)
    nodes, (wu, wv, ww), _, _ = upload_solids(case, g, cpu)
    ww = ww.numpy()[:, 0, :]
    wu = wu.numpy()[:, 0, :]
    h = g.dx
    for i, k in [(30, 4), (40, 10), (50, 20), (60, 30)]:
        x0, x1, z = i * h, (i + 1) * h, k * h
        bed_x = 0.1 + 2.0 * z  # where the bed reaches height z
        exact = np.clip((bed_x - x0) / h, 0.0, 1.0)  # open part lies left of the bed
        assert abs(ww[i, k] - exact) < 0.02, (i, k, ww[i, k], exact)
    assert np.all(wu[0] == 0) and np.all(wu[-1] == 0)  # tank walls are closed
    assert np.all(ww[:, 0] == 0)


def test_no_water_enters_blocks_or_the_bed(cpu):
    from gridwaves.geometry import solid_distance
    from gridwaves.grid import make_solver

    case = case_with("dam_break_2d.toml", "bed.profile=[[0.3, 0.0], [0.6, 0.1]]",
                     "block=[{min=[0.22, 0.0], max=[0.27, 0.06]}]")  # fmt: skip
    s = make_solver(case, cpu)
    worst = 0.0
    for t in np.arange(0.05, 0.351, 0.05):
        advance(s, t)
        x = s.particles()["position"]
        worst = min(worst, solid_distance(case, x[:, 0], x[:, 1], x[:, 2]).min())
    # particles are pushed back out every step; at most a sliver of a cell inside
    assert worst > -0.1 * s.dx, worst


def test_a_block_at_decimal_coordinates_closes_all_its_faces(cpu):
    from gridwaves.grid.boundaries import upload_solids
    from gridwaves.grid.layout import make_grid

    # 2.0, 2.4, 0.06 and 0.16 m are node planes of 0.02 m cells that binary cannot hold
    # exactly: a face on the block's surface is closed on every side, as on a binary grid
    case = case_with("swell_2d.toml", "wave=[]", "domain.cell_size=0.02", "block=[{min=[2.0, 0.06], max=[2.4, 0.16]}]")
    g = make_grid(case.spec.domain.shape, case.spec.domain.cell_size, 2)
    _, (wu, _, ww), _, _ = upload_solids(case, g, cpu)
    wu, ww = wu.numpy()[:, 0, :], ww.numpy()[:, 0, :]
    rows, columns = slice(3, 8), slice(100, 120)  # the block's cells
    assert np.all(wu[100, rows] == 0) and np.all(wu[120, rows] == 0)  # left and right faces
    assert np.all(ww[columns, 3] == 0) and np.all(ww[columns, 8] == 0)  # bottom and top faces
    assert np.all(wu[99, rows] == 1) and np.all(wu[121, rows] == 1)  # the water beside them is open
    assert np.all(ww[columns, 2] == 1) and np.all(ww[columns, 9] == 1)


def host_node_distance(case, g):
    """``geometry.solid_distance`` at the grid's nodes on the host (float64), 0 within
    ON_THE_NODE cells of a solid, as float32: what the device kernel must give."""
    from gridwaves.geometry import solid_distance
    from gridwaves.grid.boundaries import ON_THE_NODE

    xs, ys, zs = (np.arange(n + 1) * g.dx for n in (g.nx, g.ny, g.nz))
    X, Y, Z = np.meshgrid(xs, ys if g.dim == 3 else np.zeros(g.ny + 1), zs, indexing="ij")
    d = solid_distance(case, X, Y, Z)
    return np.where(np.abs(d) < ON_THE_NODE * g.dx, 0.0, d).astype(np.float32)


def test_node_distances_on_the_device_are_the_hosts(cpu):
    # a bed with a vertical step and a slope, a block on decimal node planes (2D); a sloped
    # beach, a mesh breakwater and a block (3D): the node distances the face weights and the
    # initial water come from, computed in one kernel, are geometry.solid_distance's
    from gridwaves.grid.boundaries import node_solid_distance
    from gridwaves.grid.layout import make_grid

    cases = [
        case_with("swell_2d.toml", "wave=[]", "domain.cell_size=0.02", "block=[{min=[2.0, 0.06], max=[2.4, 0.16]}]",
                  "bed.profile=[[0.0, 0.0], [3.0, 0.0], [3.0, 0.05], [6.0, 0.21]]"),
        case_with("breakwater_3d.toml", "domain.cell_size=0.1", "block=[{min=[1.0, 0.5, 0.0], max=[1.3, 1.1, 0.3]}]"),
    ]  # fmt: skip
    for case in cases:
        dom = case.spec.domain
        g = make_grid(dom.shape, dom.cell_size, dom.dimensions)
        device = node_solid_distance(case, g, cpu).numpy()
        host = host_node_distance(case, g)
        assert (host == 0.0).any() and (host < 0.0).any() and (host > 0.0).any()
        np.testing.assert_array_equal(device, host)
