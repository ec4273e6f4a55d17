"""The grid backend's particles keep their ids: through the sort by cell, the narrow band's
removal and refill (new particles take ids never used before), checkpoints and the run."""

import numpy as np

from tests.unit.test_grid_narrow_band import band_pool, keep_particles


def by_id(solver):
    p = solver.particles()
    assert len(np.unique(p["id"])) == len(p["id"])
    return dict(zip(p["id"].tolist(), p["position"].tolist()))


def test_ids_follow_the_particles_through_sort_removal_and_refill(cpu):
    solver = band_pool(cpu, cells=16, band=2)
    pt = solver.flip_particles
    seeded = by_id(solver)
    first = pt.next_ident  # the solver's first resample has already removed those seeded below the band
    assert max(seeded) < first
    x = solver.state()["particle_x"]
    column = np.all(np.floor(x[:, :2] / solver.dx).astype(int) == 5, axis=1)
    keep_particles(solver, ~column)  # empty one column of band cells; keep_particles sorts them by cell
    kept = by_id(solver)
    assert set(kept) < set(seeded) and all(kept[i] == seeded[i] for i in kept)
    solver.band.resample(pt, solver.levelset.phi, solver.nodes, solver.vel, 1)
    pt.sort_by_cell()
    refilled = by_id(solver)
    new = set(refilled) - set(kept)
    assert new and min(new) == first and pt.next_ident == first + len(new)
    assert all(refilled[i] == kept[i] for i in kept)
    # a checkpoint keeps them and the next id
    state = solver.state()
    solver.restore(state)
    assert by_id(solver) == refilled and pt.next_ident == first + len(new)


def test_ids_stay_with_their_particles_over_steps(cpu):
    solver = band_pool(cpu, cells=16, band=2)
    before = by_id(solver)
    for _ in range(3):
        solver.step(0.005)
    after = by_id(solver)
    common = sorted(set(before) & set(after))
    assert len(common) > 0.9 * len(after)
    moved = np.linalg.norm(np.array([after[i] for i in common]) - np.array([before[i] for i in common]), axis=1)
    assert moved.max() < 0.5 * solver.dx  # a still pool: each id is still on its particle
