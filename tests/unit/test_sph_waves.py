"""The wave force in the SPH acceleration kernel is the shared model: on the solver's own
particles, displaced from their rest height, it equals gridwaves.waves.evaluate."""

from pathlib import Path

import numpy as np
import pytest

from gridwaves.case import load_case
from gridwaves.device import init_warp
from gridwaves.sph.seeding import seed_fluid
from gridwaves.sph.solver import SphSolver
from gridwaves.waves import evaluate, load_waves
from tests.conftest import set_sph_clock

wp = init_warp()
CASES = Path(__file__).resolve().parents[2] / "cases"


@pytest.mark.parametrize("t", [0.2, 0.9])
def test_particle_wave_acceleration_matches_reference(t):
    # viscosity off and a uniform velocity: the acceleration is gravity plus the wave force
    case = load_case(CASES / "plunging_2d.toml", ["domain.cell_size=0.02", "sph.viscosity=0.0", "water.viscosity=0.0",
                                                  "domain.length=3.0", "sponge.0.width=0.5"])  # fmt: skip
    s = SphSolver(case, "cpu")
    f = s.fluid
    rng = np.random.default_rng(7)
    x = f.x.numpy()
    x[:, 2] += rng.uniform(-0.03, 0.06, len(x))  # away from the rest height z0
    f.x.assign(x)
    f.v.fill_(wp.vec3(0.0, 0.0, 0.0))
    s._update_neighbourhoods()
    s.time = t
    set_sph_clock(s, 1e-3)
    s._accelerate()
    a = f.accel.numpy().astype(np.float64)
    x = f.x.numpy().astype(np.float64)
    z0 = f.z0.numpy().astype(np.float64)
    ax, ay, az = evaluate(s.waves, x[:, 0], x[:, 1], x[:, 2], z0, t)
    inner = x[:, 0] < case.spec.domain.length - case.spec.sponge[0].width  # no sponge (v = 0 anyway)
    np.testing.assert_allclose(a[inner, 0], ax[inner], atol=2e-5)
    np.testing.assert_allclose(a[inner, 2], az[inner] - case.spec.domain.gravity, atol=2e-5)
    assert np.all(a[:, 1] == 0.0)  # 2D: nothing across
    assert np.abs(ax).max() > 0.3 and np.abs(az).max() > 1.0  # the force is really there
    # z0 is each particle's initial height
    seeded, _, _ = seed_fluid(case, s.spacing)
    np.testing.assert_allclose(z0, seeded[f.ident.numpy(), 2], atol=1e-6)


def test_set_waves_takes_effect_in_captured_steps(cpu):
    case = load_case(CASES / "plunging_2d.toml", ["domain.cell_size=0.02", "domain.length=3.0", "sponge.0.width=0.5"])
    waves = load_waves(case)

    def run(capture, *replacements):
        s = SphSolver(case, cpu, capture=capture)
        for w in replacements:
            s.set_waves(w)
        s.time = 0.5  # the wave's height curve has reached 1
        for _ in range(5):
            s.step(2e-3)
        return s.particles()["position"]

    replaced = run(True, (), waves)  # captured twice over: the graph must hold the last table
    assert np.abs(replaced - run(False)).max() < 1e-6
    assert np.abs(replaced - run(True, ())).max() > 1e-5  # and the wave does move the water
