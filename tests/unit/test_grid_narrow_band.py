"""The narrow band's level set and resampling (grid backend): the water below the band's
particles stays water, and emptied band cells are refilled."""

import numpy as np

from tests.conftest import case_with


def band_pool(cpu, cells=32, band=4):
    from gridwaves.grid.solver import FlipSolver

    # bench_3d: a still pool 0.35 m deep in a 1 m box, its wave not yet started
    case = case_with("bench_3d.toml", f"domain.cell_size={1.0 / cells}", 'grid.narrow_band="on"',
                     f"grid.band_cells={band}", "wave.0.start_time=10.0")  # fmt: skip
    return FlipSolver(case, cpu)


def keep_particles(solver, keep):
    state = solver.state()
    for name in ("particle_x", "particle_v", "particle_z0", "particle_id"):
        state[name] = state[name][keep]
    solver.restore(state)
    solver.flip_particles.sort_by_cell()


def rebuild_level_set(solver):
    solver.levelset.build(solver.flip_particles, solver.radius, solver.per_cell,
                          solver._merge_deep_level_set)  # fmt: skip
    return solver.levelset.phi.numpy()


def test_water_below_a_thinned_band_floor_stays_water(cpu):
    # Upwelling lifts the band's particles faster than emptied cells are refilled: here
    # only the top two of four band cells keep theirs. The deep water and the thinned
    # floor are still water (the particles' level set alone would put a second surface
    # under the remaining particles, and the deep water would be eaten from it).
    solver = band_pool(cpu)
    level, dx = 0.35, solver.dx
    x = solver.state()["particle_x"]
    keep_particles(solver, x[:, 2] > level - 2.0 * dx)
    phi = rebuild_level_set(solver)
    zc = (np.arange(solver.grid.nz) + 0.5) * dx
    below = zc < level - dx
    assert (phi[:, :, below] < 0.0).all(), f"{int((phi[:, :, below] >= 0).sum())} cells below the surface read as air"
    above = zc > level + dx
    assert (phi[:, :, above] > 0.0).all()


def test_a_hole_in_the_deep_water_does_not_grow(cpu):
    # An air hole at the bed, below the band, where no particle is: only the grid carries
    # the water around it. Were the grid's level set shrunk there too, as at the surface,
    # the hole's rim would turn to air every step (blocks_3d at 4 cm, band 2, lost 45 % of
    # its water by 2.2 s so, from holes at the bed)
    solver = band_pool(cpu)
    dx, level = solver.dx, 0.35
    phi = solver.levelset.phi.numpy()
    hole = (slice(14, 17), slice(14, 17), slice(0, 2))
    phi[hole] = 0.5 * dx
    solver.levelset.phi.assign(phi)
    zc = (np.arange(solver.grid.nz) + 0.5) * dx
    deep = zc < level - solver.band.deep - dx
    before = int((phi[:, :, deep] >= 0.0).sum())
    for _ in range(6):
        solver.step(0.002)
    after = int((solver.levelset.phi.numpy()[:, :, deep] >= 0.0).sum())
    assert after <= before, f"the hole grew from {before} to {after} cells"


def test_emptied_band_cells_are_refilled_and_thinned_ones_left_alone(cpu):
    # New particles add water wherever they go: an emptied cell of the band's lower half
    # holds water the grid carries and gets its share; a cell the flow merely thinned keeps
    # what it has, and so does an emptied cell of the upper half (the density correction
    # evens them out without adding any)
    solver = band_pool(cpu)
    dx, level, band = solver.dx, 0.35, solver.band
    x = solver.state()["particle_x"]
    cell = np.floor(x / dx).astype(int)
    emptied = (cell[:, 0] == 5) & (cell[:, 1] == 5)
    thinned = (cell[:, 0] == 9) & (cell[:, 1] == 9)
    key = cell[:, 2]
    rank = np.zeros(len(x), int)
    for k in np.unique(key[thinned]):  # keep 3 of the 8 particles of each thinned cell
        where = np.flatnonzero(thinned & (key == k))
        rank[where] = np.arange(len(where))
    keep_particles(solver, ~emptied & ~(thinned & (rank >= 3)))
    before = solver.flip_particles.count
    band.resample(solver.flip_particles, solver.levelset.phi, solver.nodes, solver.vel, 1)
    after = solver.flip_particles.count
    zc = (np.arange(solver.grid.nz) + 0.5) * dx
    water_band_cells = int(((zc < level - 0.5 * band.deep) & (zc >= level - band.deep)).sum())
    assert after - before == 8 * water_band_cells, (after - before, water_band_cells)
    new = np.floor(solver.flip_particles.x.numpy()[before:after] / dx).astype(int)
    assert (new[:, 0] == 5).all() and (new[:, 1] == 5).all()


def test_crowded_band_cells_are_thinned_to_the_band_share(cpu):
    # FLIP's clustering empties cells, which the refill fills, and crowds others: unless the
    # band gives back what it holds under its surface cells beyond its particles per cell
    # there at the start, its count ratchets up. Here 16 of those cells hold twice theirs.
    solver = band_pool(cpu)
    band, dx = solver.band, solver.dx
    pt = solver.flip_particles
    before = pt.count
    band.resample(pt, solver.levelset.phi, solver.nodes, solver.vel, 1)
    assert pt.count == before, "a band at its share lost or gained particles"
    state = solver.state()
    x = state["particle_x"]
    cell = np.floor(x / dx).astype(int)
    crowded = (cell[:, 0] >= 10) & (cell[:, 0] < 14) & (cell[:, 1] >= 10) & (cell[:, 1] < 12) & (cell[:, 2] >= 8)
    crowded &= cell[:, 2] <= 9  # 2 and 3 cells below the surface (0.35 m, in cell 11)
    extra = int(crowded.sum())
    assert extra == 16 * 8
    copies = {key: state[key][crowded] for key in ("particle_x", "particle_v", "particle_z0")}
    copies["particle_x"] = copies["particle_x"] + np.float32(0.1 * dx) * np.sign(0.5 - (x[crowded] / dx) % 1.0)
    for key, values in copies.items():
        state[key] = np.concatenate([state[key], values])
    state["particle_id"] = np.concatenate([state["particle_id"], state["particle_next_id"] + np.arange(extra)])
    state["particle_next_id"] += extra
    solver.restore(state)
    band.resample(pt, solver.levelset.phi, solver.nodes, solver.vel, 1)
    removed = before + extra - pt.count
    assert abs(removed - extra) < 0.25 * extra, (removed, extra)
    left = np.floor(pt.x.numpy()[: pt.count] / dx).astype(int)
    in_crowded = (left[:, 0] >= 10) & (left[:, 0] < 14) & (left[:, 1] >= 10) & (left[:, 1] < 12)
    in_crowded &= (left[:, 2] >= 8) & (left[:, 2] <= 9)
    assert pt.count - int(in_crowded.sum()) == before - extra, "particles outside the crowded cells were removed"


def test_memory_estimate_counts_the_band_not_the_depth():
    # with the band, twice the depth of water adds no particles (the cells are the box's);
    # with full particles it adds one particle set per cell of the added water
    from gridwaves.grid import BYTES_PER_PARTICLE, estimate_memory

    def estimate(level, band):
        return estimate_memory(case_with("bench_3d.toml", "domain.cell_size=0.03125", f"water.level={level}",
                                         f'grid.narrow_band="{band}"'))  # fmt: skip

    added_cells = 32 * 32 * round(0.35 / 0.03125)
    assert estimate(0.7, "on") == estimate(0.35, "on")
    assert estimate(0.7, "off") - estimate(0.35, "off") >= 0.9 * added_cells * 8 * BYTES_PER_PARTICLE
    assert estimate(0.35, "on") < estimate(0.35, "off")


def largest_drift(solver, until, every=0.1):
    """The largest relative drift of the water volume from the start, read every ``every`` s."""
    from tests.conftest import advance

    v0 = solver.diagnostics()["water_volume"]
    worst = 0.0
    for t in np.arange(every, until + 1e-9, every):
        advance(solver, t)
        worst = max(worst, abs(solver.diagnostics()["water_volume"] / v0 - 1.0))
    return worst


def test_the_band_keeps_the_volume_of_a_plunging_breaker_in_2d(cpu):
    # the shipped plunging breaker at 2 cm cells, 10 per depth, a band of 4, through its
    # breaking (3 s) and 3 s of the churned water after it. Measured: 0.10 % (full
    # particles 0.38 %); a band that does not keep its particles per cell gained 1.3 %, and
    # one whose density correction adds the volume target on top of its density terms 0.31 %
    from gridwaves.grid.solver import FlipSolver

    solver = FlipSolver(case_with("plunging_2d.toml", "domain.cell_size=0.02", 'grid.narrow_band="on"'), cpu)
    drift = largest_drift(solver, 6.0)
    assert drift < 0.002, f"volume drift {100 * drift:.2f} %"


def test_the_band_keeps_the_volume_of_the_oblique_wave_in_3d(cpu):
    # the benchmark tank at 32 cells per side (11 per depth, a band of 4): the oblique wave
    # runs into the walls and back (full particles drift by 0.30 %, main's band by 0.39 %)
    from gridwaves.grid.solver import FlipSolver

    solver = FlipSolver(case_with("bench_3d.toml", "domain.cell_size=0.03125", 'grid.narrow_band="on"'), cpu)
    drift = largest_drift(solver, 1.0)
    assert drift < 0.002, f"volume drift {100 * drift:.2f} %"


def test_the_band_keeps_the_volume_of_waves_breaking_against_blocks_in_3d(cpu):
    # blocks_3d at 5 cm cells (5 per depth), a band of 2, through 2.5 s: the deep water
    # beside the blocks, which only the grid carries, stays water while the waves ramp up,
    # and the waves that break against the blocks keep their water. Measured: 0.09 %; with
    # the volume target added on top of the density terms (their own sum not taken out)
    # the band lost 0.49 % by 2.4 s, still falling, and 0.90 % by 3 s at 4 cm
    from gridwaves.grid.solver import FlipSolver

    case = case_with("blocks_3d.toml", "domain.cell_size=0.05", 'grid.narrow_band="on"', "grid.band_cells=2")
    drift = largest_drift(FlipSolver(case, cpu), 2.5)
    assert drift < 0.0025, f"volume drift {100 * drift:.2f} %"
