"""The particle density correction (gridwaves/grid/density.py), the packed-cell rule of the
level set and the box walls: a packed cluster is water, is spread in bounded moves, and
particles past a wall come back apart."""

import numpy as np

from tests.conftest import advance, case_with


def still_tank(cpu):
    """Still water 5 cells deep (400 particles) after one step."""
    from gridwaves.grid import make_solver

    case = case_with("swell_2d.toml", "domain.length=0.2", "domain.height=0.1", "domain.cell_size=0.01",
                     "water.level=0.05", "wave=[]", "sponge=[]", "output.gauges=[]")  # fmt: skip
    s = make_solver(case, cpu)
    advance(s, 0.005)
    return s


def pack_corner(s, extent, seed):
    """Move 60 particles (15 cells' worth) within ``extent`` cells of the bottom-left
    corner, as a FLIP run can gather them."""
    x = s.flip_particles.x.numpy()
    rng = np.random.default_rng(seed)
    moved = rng.choice(s.flip_particles.count, 60, replace=False)
    x[moved, 0] = rng.uniform(0.0, extent * s.dx, 60)
    x[moved, 2] = rng.uniform(0.0, extent * s.dx, 60)
    s.flip_particles.x.assign(x)


def corner_count(s):
    x = s.particles()["position"]
    return ((x[:, 0] < s.dx) & (x[:, 2] < s.dx)).sum()


def test_one_correction_moves_no_particle_more_than_half_a_cell(cpu):
    s = still_tank(cpu)
    pack_corner(s, 1.0, 3)
    before = s.particles()["position"].copy()
    s._correct_density()
    moved = np.linalg.norm(s.particles()["position"] - before, axis=1)
    assert moved.max() > 0.2 * s.dx  # the cluster is being spread ...
    assert moved.max() <= 0.5 * s.dx * np.sqrt(2) + 1e-6, moved.max() / s.dx  # ... half a cell per face at most


def test_the_cluster_spreads_out(cpu):
    s = still_tank(cpu)
    pack_corner(s, 1.0, 3)
    advance(s, 0.3)
    assert corner_count(s) <= 8, f"{corner_count(s)} particles still in the corner cell (4 fill it)"
    x = s.particles()["position"]
    assert len(np.unique(np.round(x[:, [0, 2]], 7), axis=0)) == len(x)  # none share a place


def test_a_cluster_on_a_corner_point_is_water_and_spreads(cpu):
    s = still_tank(cpu)
    pack_corner(s, 0.05, 4)  # the mean position alone puts the cell centre outside the water
    s.step(0.005)
    assert s.levelset.phi.numpy()[0, 0, 0] < 0.0
    advance(s, 0.3)
    assert corner_count(s) <= 8, f"{corner_count(s)} particles still in the corner cell (4 fill it)"


def test_particles_past_a_wall_come_back_apart(cpu):
    import warp as wp

    from gridwaves.grid.density import displace_particles

    s = still_tank(cpu)
    # particles that overshot the left wall by different amounts, and the bottom-left
    # corner (past the wall and the bed)
    over = np.linspace(0.05, 0.9, 8) * s.dx
    x = np.zeros((16, 3), np.float32)
    x[:8, 0], x[:8, 2] = -over, 0.03
    x[8:, 0], x[8:, 2] = -over, -over[::-1]
    x[:, 1] = 0.5 * s.dx
    pts = wp.array(x, dtype=wp.vec3, device=cpu)
    zero = [wp.zeros_like(c) for c in s._scratch]
    wp.launch(displace_particles, 16, [s.grid, *zero, s.nodes, s.box_lo, s.box_hi, pts], device=cpu)
    back = pts.numpy()
    # mirrored at the wall, each as far inside as it was outside (a clamp put them all on
    # the wall, and those in the corner on one point)
    np.testing.assert_allclose(back[:8, 0], 2 * s.box_lo[0] + over, rtol=1e-5)
    assert (back[:, 0] > 0).all() and (back[:, 2] > 0).all()
    assert len(np.unique(np.round(back[8:, [0, 2]], 7), axis=0)) == 8
