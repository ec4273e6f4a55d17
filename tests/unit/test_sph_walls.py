"""The solids on the device: the Warp distance agrees with gridwaves.geometry, the boundary
samples lie in the solids, the wall condition keeps particles out."""

import numpy as np
import pytest

from gridwaves.case import Case, validate_raw
from gridwaves.device import init_warp
from gridwaves.sph.boundary import fluid_region_distance, sample_solids
from gridwaves.sph.seeding import seed_fluid
from gridwaves.sph.walls import drift_clear_of_solids, make_solids, solid_distances

wp = init_warp()


def _case(dimensions=2):
    dom = {"dimensions": dimensions, "length": 1.0, "height": 0.4, "cell_size": 0.02}
    prof = [[0.0, 0.05], [0.3, 0.05], [0.6, 0.15], [0.6, 0.2], [1.0, 0.2]]  # a slope and a step
    if dimensions == 3:
        dom["width"] = 0.2
        block = [{"min": [0.1, 0.05, 0.1], "max": [0.2, 0.15, 0.3]}]
    else:
        block = [{"min": [0.1, 0.1], "max": [0.2, 0.3]}]
    raw = {"domain": dom, "water": {"level": 0.3}, "bed": {"profile": prof}, "block": block,
           "time": {"duration": 0.1}, "output": {"interval": 0.1}}  # fmt: skip
    return Case(validate_raw(raw), None, raw)


@pytest.mark.parametrize("dimensions", [2, 3])
def test_distance_twin_matches_geometry(dimensions):
    case = _case(dimensions)
    rng = np.random.default_rng(2)
    dom = case.spec.domain
    p = rng.uniform(0, 1, (2000, 3)) * [dom.length, dom.width, dom.height]
    ref = fluid_region_distance(case, p)
    got = solid_distances(make_solids(case, "cpu"), p, "cpu")
    np.testing.assert_allclose(got, ref, atol=2e-6)


@pytest.mark.parametrize("dimensions", [2, 3])
def test_samples_inside_solids_and_fluid_outside(dimensions):
    case = _case(dimensions)
    s = case.spec.domain.cell_size / 2
    pts, _ = sample_solids(case, s)
    assert np.all(fluid_region_distance(case, pts) < 0.0)
    x, _, depth = seed_fluid(case, s)
    dx = fluid_region_distance(case, x)
    assert np.all(dx >= 0.499 * s) and np.all(x[:, 2] < case.spec.water.level)
    np.testing.assert_allclose(depth, case.spec.water.level - x[:, 2])
    # every fluid particle near a solid has samples within its support
    radius = (2.5 if dimensions == 2 else 2.0) * s
    for p in x[dx < 0.6 * radius][::7]:
        near = pts[np.sum((pts - p) ** 2, axis=1) < radius**2]
        assert len(near) >= 1


def test_clearance_stops_particles_before_walls_and_corners():
    case = _case(2)
    solids = make_solids(case, "cpu")
    dt, clearance = 1e-3, 1e-3
    x = np.array([[0.5, 0.0, 0.13], [0.002, 0.0, 0.38], [0.0015, 0.0, 0.398], [0.4, 0.0, 0.3]], dtype=np.float32)
    v = np.array([[0.0, 0.0, -20.0], [-8.0, 0.0, 3.0], [-3.0, 0.0, 3.0], [1.0, 0.0, 0.0]], dtype=np.float32)
    xa, va = wp.array(x, dtype=wp.vec3), wp.array(v, dtype=wp.vec3)
    counters = wp.zeros(4, dtype=int)
    wp.launch(drift_clear_of_solids, dim=len(x), inputs=[xa, va, solids, wp.array([dt, 0.0], dtype=float),
                                                          clearance, 1e-5, counters])  # fmt: skip
    end = xa.numpy()
    np.testing.assert_allclose(end, x + dt * va.numpy(), atol=1e-7)  # moved with the corrected velocities
    d = solid_distances(solids, end, "cpu")
    assert np.all(d[:3] > 0.0)  # a slope, a wall, a corner
    np.testing.assert_allclose(va.numpy()[3], v[3])  # far from solids: untouched
    assert counters.numpy()[3] == 3
