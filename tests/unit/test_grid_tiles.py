"""Active tiles (grid backend): the level set and the extrapolation skip the tiles far from
the surface, the density correction and the output sums the tiles of air, the gather to
the faces the tiles no particle reaches, and all give there what a pass over every cell
gives."""

import numpy as np

from tests.conftest import case_with


def tall_breaker(cpu, band):
    from gridwaves.grid.solver import FlipSolver

    # the plunging breaker at 2 cm over 0.5 m of water in a box 1.6 m tall: most of the box
    # is air, and the bottom tiles are deep water, wet but not near the surface. The solver
    # stores the whole box here (it would store the water's reach: test_grid_extent.py), so
    # that the tiles are what skips the air
    case = case_with("plunging_2d.toml", "domain.cell_size=0.02", "domain.height=1.6", "water.level=0.5",
                     f'grid.narrow_band="{band}"')  # fmt: skip
    return FlipSolver(case, cpu, top=case.spec.domain.shape[2])


def every_tile(solver):
    """Keep every tile active from now on."""
    tiles = solver.tiles
    tiles.update = lambda phi, near: None
    tiles.flag_reached = lambda cell_start, cell_end: None
    tiles.reached.fill_(1)
    n = tiles.flags.shape[0]
    for flags, tile_list, count in ((tiles.flags, tiles.list, tiles.count),
                                    (tiles.wet_flags, tiles.wet_list, tiles.wet_count)):  # fmt: skip
        flags.fill_(1)
        tile_list.assign(np.arange(n, dtype=np.int32))
        count.assign(np.array([n], dtype=np.int32))


def run(solver, steps):
    for _ in range(steps):
        solver.step(0.004)
    n = solver.flip_particles.count
    return solver.levelset.phi.numpy(), [solver.vel[c].numpy() for c in (0, 2)], solver.flip_particles.x.numpy()[:n]


def test_skipped_tiles_change_nothing(cpu):
    for band in ("off", "on"):
        tiled, full = tall_breaker(cpu, band), tall_breaker(cpu, band)
        every_tile(full)
        phi_t, vel_t, x_t = run(tiled, 20)
        phi_f, vel_f, x_f = run(full, 20)
        assert tiled.tiles.active_fraction() < 0.6, tiled.tiles.active_fraction()
        # the top of the box is air: its tiles are dry; the deep ones are wet, and the
        # density correction reads them (without the band)
        wet = tiled.tiles.wet_fraction()
        assert tiled.tiles.active_fraction() < wet < 0.6, (tiled.tiles.active_fraction(), wet)
        # the gather to the faces skips the tiles no particle reaches: the air, and with
        # the band the deep water too
        reached = tiled.tiles.reached.numpy().mean()
        assert reached < (tiled.tiles.active_fraction() + 0.1 if band == "on" else 0.6), reached
        np.testing.assert_array_equal(phi_t, phi_f)
        for a, b in zip(vel_t, vel_f):
            np.testing.assert_array_equal(a, b)
        # the density correction moved the same particles by the same displacements
        np.testing.assert_array_equal(x_t, x_f)
        # the frame sums over the wet tiles are those over the box
        d_t, d_f = tiled.diagnostics(), full.diagnostics()
        assert d_t["water_volume"] > 0.0
        assert d_t["water_volume"] == d_f["water_volume"]
        assert d_t["kinetic_energy"] == d_f["kinetic_energy"]
