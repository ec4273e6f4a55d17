"""Active tiles (grid backend): the level set and the extrapolation skip the tiles far from
the surface, and give there what a pass over every cell gives."""

import numpy as np

from tests.conftest import case_with


def tall_breaker(cpu, band):
    from gridwaves.grid.solver import FlipSolver

    # the plunging breaker at 2 cm in a box twice as tall: half the box is air
    case = case_with("plunging_2d.toml", "domain.cell_size=0.02", "domain.height=1.2", f'grid.narrow_band="{band}"')
    return FlipSolver(case, cpu)


def every_tile(solver):
    """Keep every tile active from now on."""
    tiles = solver.tiles
    tiles.update = lambda phi, near: None
    tiles.flags.fill_(1)
    n = tiles.flags.shape[0]
    tiles.list.assign(np.arange(n, dtype=np.int32))
    tiles.count.assign(np.array([n], dtype=np.int32))


def run(solver, steps):
    for _ in range(steps):
        solver.step(0.004)
    return solver.levelset.phi.numpy(), [solver.vel[c].numpy() for c in (0, 2)]


def test_skipped_tiles_change_nothing(cpu):
    for band in ("off", "on"):
        tiled, full = tall_breaker(cpu, band), tall_breaker(cpu, band)
        every_tile(full)
        phi_t, vel_t = run(tiled, 20)
        phi_f, vel_f = run(full, 20)
        assert tiled.tiles.active_fraction() < 0.6, tiled.tiles.active_fraction()
        np.testing.assert_array_equal(phi_t, phi_f)
        for a, b in zip(vel_t, vel_f):
            np.testing.assert_array_equal(a, b)
