"""Transfers and absorbing zones of the grid backend, measured on small flows."""

import numpy as np
import pytest

from tests.conftest import advance, case_with, highest_crest, run_to_file


def rotating_block(cpu, transfer, flip_ratio):
    """A square of water spinning rigidly at 2 rad/s, almost without gravity, far from the walls."""
    from gridwaves.grid import make_solver

    case = case_with("dam_break_2d.toml", "domain.length=0.6", "domain.height=0.6", "domain.cell_size=0.01",
                     "domain.gravity=1e-6", "column=[{min=[0.2, 0.2], max=[0.4, 0.4]}]",
                     f'grid.transfer="{transfer}"', f"grid.flip_ratio={flip_ratio}")  # fmt: skip
    s = make_solver(case, cpu)
    n = s.flip_particles.count
    x = s.flip_particles.x.numpy()[:n]
    r = x - np.array([0.3, x[0, 1], 0.3])
    v = np.zeros_like(x)
    v[:, 0], v[:, 2] = -2.0 * r[:, 2], 2.0 * r[:, 0]
    s.flip_particles.v.assign(np.pad(v, ((0, s.flip_particles.capacity - n), (0, 0))).astype(np.float32))
    return s


def angular_momentum(s):
    p = s.particles()
    r = p["position"] - p["position"].mean(axis=0)
    return float(np.sum(r[:, 2] * p["velocity"][:, 0] - r[:, 0] * p["velocity"][:, 2]))


@pytest.mark.parametrize("transfer, ratio, kept_at_least, kept_at_most", [
    ("apic", 0.0, 0.95, 1.02),   # APIC conserves angular momentum (Jiang et al. 2015)
    ("flip", 0.0, 0.0, 0.90),    # pure PIC dissipates it
])  # fmt: skip
def test_angular_momentum_of_a_spinning_block(cpu, transfer, ratio, kept_at_least, kept_at_most):
    s = rotating_block(cpu, transfer, ratio)
    # one step first: the grid has to take up the particles' initial spin
    s.step(0.002)
    start = angular_momentum(s)
    advance(s, 0.3, max_dt=0.002)
    kept = angular_momentum(s) / start
    assert kept_at_least <= kept <= kept_at_most, kept


def energy_left(cpu, sponge):
    """Kinetic energy after 4 s, over its value at 0.1 s, of a solitary wave run into the right wall."""
    from gridwaves.grid import make_solver

    over = ["domain.length=5.0", "domain.cell_size=0.025"]
    if sponge:
        over.append('sponge=[{side="x_max", width=2.5, rate=8.0}]')
    s = make_solver(case_with("solitary_2d.toml", *over), cpu)
    advance(s, 0.1)
    start = s.diagnostics()["kinetic_energy"]
    advance(s, 4.0)
    return s.diagnostics()["kinetic_energy"] / start


def test_sponge_takes_the_energy_a_wall_gives_back(cpu):
    # A solitary wave carries water as well as energy; in a closed incompressible tank no
    # body force can remove the water, so the absorption shows in the energy. A sponge
    # must be long against the wave (here about 2.5 m against a 2 m hump) to absorb it.
    wall = energy_left(cpu, sponge=False)
    sponge = energy_left(cpu, sponge=True)
    assert wall > 0.7, wall  # the wall returns the wave with its energy
    assert sponge < 0.15 * wall, (sponge, wall)


def test_narrow_band_carries_a_solitary_wave_like_full_particles(cpu, tmp_path):
    d, H = 0.2, 0.04
    runs = {}
    for mode in ("off", "on"):
        ds, solver = run_to_file(case_with("solitary_2d.toml", f'grid.narrow_band="{mode}"'), "grid",
                                 tmp_path / f"{mode}.nc", cpu)  # fmt: skip
        runs[mode] = (ds, solver)
        t, crest, _ = highest_crest(ds)
        moving = (crest > 1.0 + d) & (crest < 1.0 + 11 * d)  # over ten depths, as the solitary test
        speed = np.polyfit(t[moving], crest[moving], 1)[0]
        assert abs(speed / np.sqrt(9.81 * (d + H)) - 1.0) < 0.03, (mode, speed)
    full, band = runs["off"][0], runs["on"][0]
    assert runs["on"][1].flip_particles.count < 0.5 * runs["off"][1].flip_particles.count
    # pointwise differences at the steep front measure phase more than shape: compare the
    # whole surface over the run, within a twentieth of the wave height
    rms = np.sqrt(np.nanmean((full.eta.values - band.eta.values) ** 2))
    assert rms < 0.05 * H, rms


def test_narrow_band_carries_a_forced_swell_like_full_particles(cpu, tmp_path):
    # The paper's swell (figure 5) at 2 cm cells, 10 per depth, a band of 4: the force acts
    # the whole way, so the deep water's flow feeds the crest. Between 1 and 2.5 s the
    # crest runs freely towards the wall. A band whose floor faces took the mean of the
    # particles above them alone carried the faster flow of the band down to its floor
    # and raised the crest by 6 % (eta 1.6 mm RMS from full FLIP; full FLIP seeded anew:
    # 0.8 % and 0.4 mm).
    runs = {}
    for mode in ("off", "on"):
        case = case_with("swell_2d.toml", "domain.cell_size=0.02", "time.duration=2.5", f'grid.narrow_band="{mode}"')
        runs[mode] = run_to_file(case, "grid", tmp_path / f"{mode}.nc", cpu)[0]
    t, _, crest_full = highest_crest(runs["off"])
    _, _, crest_band = highest_crest(runs["on"])
    free = (t >= 1.0) & (t <= 2.5)
    assert abs(crest_band[free].mean() / crest_full[free].mean() - 1.0) < 0.025, (crest_band[free], crest_full[free])
    diff = runs["on"].eta.values - runs["off"].eta.values
    rms = np.sqrt(np.nanmean(diff.reshape(len(diff), -1) ** 2, axis=1))
    assert rms.mean() < 1.0e-3, rms
