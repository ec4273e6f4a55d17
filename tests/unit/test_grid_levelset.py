"""The level set built from particles, and its redistancing (grid backend)."""

import numpy as np

from tests.conftest import case_with


def disc_solver(cpu, radius=0.1, centre=(0.25, 0.25)):
    """A solver whose water is a disc: its level set should be |x - c| - R."""
    from gridwaves.grid import make_solver

    case = case_with("dam_break_2d.toml", "domain.length=0.5", "domain.height=0.5", "domain.cell_size=0.01",
                     "column=[]", "water.level=0.0",
                     f"column=[{{min=[{centre[0] - radius}, {centre[1] - radius}], max=[{centre[0] + radius}, "
                     f"{centre[1] + radius}]}}]")  # fmt: skip
    s = make_solver(case, cpu)
    x = s.flip_particles.x.numpy()
    n = s.flip_particles.count
    inside = np.hypot(x[:n, 0] - centre[0], x[:n, 2] - centre[1]) < radius
    keep = x[:n][inside]
    s.flip_particles.count = len(keep)
    s.flip_particles.x.assign(np.pad(keep, ((0, x.shape[0] - len(keep)), (0, 0))))
    s.flip_particles.sort_by_cell()
    s.levelset.build(s.flip_particles, s.radius, s.per_cell)
    return s


def test_level_set_of_a_disc_is_its_signed_distance(cpu):
    s = disc_solver(cpu)
    phi = s.levelset.phi.numpy()[:, 0, :]
    h = s.dx
    xs = (np.arange(phi.shape[0]) + 0.5) * h
    X, Z = np.meshgrid(xs, xs, indexing="ij")
    exact = np.hypot(X - 0.25, Z - 0.25) - 0.1
    near = np.abs(exact) < 2 * h
    # the zero crossing sits within a fraction of a cell of the circle
    assert np.abs(phi[near] - exact[near]).max() < 0.5 * h
    band = (np.abs(exact) > 2 * h) & (np.abs(exact) < 4 * h)
    assert np.abs(phi[band] - exact[band]).max() < 0.6 * h
    # redistanced: |grad phi| = 1 in the band on either side
    gx, gz = np.gradient(phi, h)
    ring = (np.abs(exact) > 1.5 * h) & (np.abs(exact) < 3.5 * h) & (np.hypot(X - 0.25, Z - 0.25) > 0.02)
    assert np.abs(np.hypot(gx, gz)[ring] - 1.0).mean() < 0.1


def test_level_set_is_clamped_to_its_band(cpu):
    s = disc_solver(cpu)
    phi = s.levelset.phi.numpy()
    band = s.levelset.band_cells * s.dx
    assert phi.max() <= band + 1e-6 and phi.min() >= -band - 1e-6


def test_walls_and_bed_under_the_water_are_not_a_surface(cpu):
    # blocks_3d at 5 cm cells, where the blocks' faces lie on cell faces: three blocks
    # stand in still water 0.25 m deep and rise above it. The particles' level set reads
    # the inside of a block as air; were the block's faces a surface, the water beside them
    # would read as a thin layer under it (at 4 cm it read -0.85 dx at the bed, 5.75 dx
    # below the surface), and the narrow band, which takes depth from phi, lost that water
    # (79 % of blocks_3d's in 3 s).
    from scipy.ndimage import binary_dilation

    from gridwaves.grid import make_solver

    s = make_solver(case_with("blocks_3d.toml", "domain.cell_size=0.05", 'grid.narrow_band="off"'), cpu)
    phi, closed, dx = s.levelset.phi.numpy(), s.closed.numpy().astype(bool), s.dx
    assert (s.solid.numpy().astype(bool) == closed).all()  # no cut cells
    level = 0.25
    zc = (np.arange(s.grid.nz) + 0.5) * dx
    beside = np.zeros_like(closed)
    for axis in (0, 1):
        for shift in (1, -1):
            beside |= np.roll(closed, shift, axis=axis)
    beside &= ~closed
    deep = beside & (zc < level - 2.0 * dx)[None, None, :]
    assert deep.sum() > 100
    # there, phi is what it is at the same height in the open water, away from the blocks,
    # within a cell: the particles' surface beside a block sits up to half a cell off
    near = binary_dilation(closed, iterations=3)
    open_water = np.array([np.median(phi[:, :, k][~near[:, :, k]]) for k in range(s.grid.nz)])
    assert (open_water[zc < level - 2.0 * dx] < -1.5 * dx).all()
    error = np.abs(phi - open_water[None, None, :])[deep]
    assert error.max() < 1.0 * dx, f"phi beside the blocks is off its depth by up to {error.max() / dx:.2f} dx"
    # the blocks' cells read wet below the water and dry above it
    wall = closed & (np.roll(beside, 1, axis=0) | np.roll(beside, -1, axis=0))
    assert (phi[wall & (zc < level - dx)[None, None, :]] < 0.0).all()
    assert (phi[wall & (zc > level + dx)[None, None, :]] > 0.0).all()
