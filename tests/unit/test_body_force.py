"""Both backends apply one body force: the grid's face kernel and the SPH particle
kernel give the same gravity, wave and sponge acceleration at the same points (sponge
corners included); overlapping sponges relax at the case's rate, not at their sum; the
time step bounds the waves as they combine."""

import numpy as np
import pytest
import warp as wp

from gridwaves.body_force import clock_values, gravity_vector, peak_wave_acceleration, sponge_table
from gridwaves.case import load_case
from gridwaves.grid.forces import add_body_forces
from gridwaves.grid.layout import make_grid
from gridwaves.sph.forces import nonpressure_acceleration
from gridwaves.sph.kernels import make_kernel
from gridwaves.sph.neighbours import NeighbourLists
from gridwaves.waves import load_waves
from gridwaves.waves.forcing import upload_waves
from tests.conftest import CASES

DT = 2.0e-3  # s
T = 0.6  # s, the crest is inside the domain
SPONGES = ['sponge=[{side="x_max", width=0.3, rate=10.0}, {side="y_max", width=0.3, rate=10.0}, '
           '{side="y_min", width=0.15, rate=4.0}]']  # fmt: skip
BOX = ["domain.length=1.0", "domain.width=0.6", "domain.height=0.4", "domain.cell_size=0.05", "water.level=0.2",
       "output.gauges=[]", "wave=[]", "sponge=[]"]  # fmt: skip
WAVE = ['wave=[{height=0.12, depth=0.2, celerity=1.0, x_shoal=0.2, direction=20.0, lambda_z=30.0}, '
        '{height=0.05, depth=0.2, celerity=-0.8, x_shoal=0.9, direction=180.0, lambda_x=2.0}]']  # fmt: skip


def box_case(*extra):
    return load_case(CASES / "oblique_3d.toml", BOX + list(extra))


def grid_acceleration(case, cpu, c, vel, rest):
    """(points, acceleration) of component c on every face, from the grid's kernel: the
    velocity change over one step divided by the step."""
    dom = case.spec.domain
    g = make_grid(dom.shape, dom.cell_size, 3)
    shape = vel.shape
    ones = wp.array(np.ones(shape, dtype=np.float32), dtype=float, device=cpu)
    v = wp.array(vel, dtype=float, device=cpu)
    wp.launch(add_body_forces, dim=shape, device=cpu,
              inputs=[g, c, wp.array(clock_values(DT, T), dtype=float, device=cpu), gravity_vector(case),
                      upload_waves(load_waves(case), cpu), sponge_table(case, cpu), ones,
                      wp.array(rest, dtype=float, device=cpu), v])  # fmt: skip
    offset = np.full(3, 0.5)
    offset[c] = 0.0
    idx = np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1).reshape(-1, 3)
    points = (idx + offset) * dom.cell_size
    return points, ((v.numpy() - vel) / DT).reshape(-1)


def sph_acceleration(case, cpu, points, velocity, rest):
    """The SPH kernel's acceleration at particles at ``points`` with no neighbours (so
    viscosity and smoothing vanish and the body force is what is left)."""
    n = len(points)
    lists = NeighbourLists()
    lists.fluid = wp.zeros((1, n), dtype=int, device=cpu)
    lists.fluid_count = wp.zeros(n, dtype=int, device=cpu)
    lists.boundary = wp.zeros((1, n), dtype=int, device=cpu)
    lists.boundary_count = wp.zeros(n, dtype=int, device=cpu)
    lists.overflow = wp.zeros(1, dtype=int, device=cpu)
    xp = np.concatenate([points, np.zeros((n, 1))], axis=1).astype(np.float32)
    out = wp.zeros(n, dtype=wp.vec3, device=cpu)
    clock = wp.array(clock_values(DT, T, 1.0, 1.0), dtype=float, device=cpu)
    wp.launch(nonpressure_acceleration, dim=n, device=cpu,
              inputs=[wp.array(xp, dtype=wp.vec4, device=cpu), wp.array(velocity, dtype=wp.vec3, device=cpu),
                      wp.array(rest, dtype=float, device=cpu), lists, 1.0, make_kernel(0.025, 3),
                      upload_waves(load_waves(case), cpu), clock, gravity_vector(case), wp.vec3(1.0, 1.0, 1.0),
                      0.0, 0.0, sponge_table(case, cpu), out])  # fmt: skip
    return out.numpy()


@pytest.mark.parametrize("c", [0, 1, 2])
def test_grid_faces_and_sph_particles_feel_the_same_body_force(cpu, c):
    case = box_case(*SPONGES, *WAVE)
    nx, ny, nz = case.spec.domain.shape
    shape = [nx, ny, nz]
    shape[c] += 1
    rng = np.random.default_rng(c)
    vel = rng.uniform(-1.0, 1.0, shape).astype(np.float32)
    rest = rng.uniform(0.0, 0.2, shape).astype(np.float32)
    points, a_grid = grid_acceleration(case, cpu, c, vel, rest)
    velocity = rng.uniform(-1.0, 1.0, (len(points), 3)).astype(np.float32)
    velocity[:, c] = vel.reshape(-1)
    a_sph = sph_acceleration(case, cpu, points.astype(np.float32), velocity, rest.reshape(-1))[:, c]
    # the grid's is a velocity difference over the step: float32 rounding of v / dt
    np.testing.assert_allclose(a_grid, a_sph, rtol=1e-4, atol=2e-4)
    # the comparison covers the waves and every sponge, corners included
    L, W = case.spec.domain.length, case.spec.domain.width
    in_x_max, in_y_max, in_y_min = points[:, 0] > L - 0.3, points[:, 1] > W - 0.3, points[:, 1] < 0.15
    assert np.any(in_x_max & in_y_max) and np.any(in_x_max & in_y_min)
    still = sph_acceleration(box_case(), cpu, points.astype(np.float32), np.zeros_like(velocity),
                             rest.reshape(-1))[:, c]  # fmt: skip
    assert np.max(np.abs(a_sph - still)) > 1.0  # the waves and sponges add something


def test_overlapping_sponges_relax_at_the_rate_of_the_wall_not_at_their_sum(cpu):
    # two sponges of the same rate meeting in the x_max/y_max corner; no waves
    case = box_case(*SPONGES)
    L, W = case.spec.domain.length, case.spec.domain.width
    depth = 0.1  # m into each zone
    points = np.array([[L - depth, W - depth, 0.1],  # the corner: in both zones
                       [L - depth, 0.3, 0.1],  # x_max alone
                       [0.5, W - depth, 0.1]], dtype=np.float32)  # y_max alone  # fmt: skip
    velocity = np.tile(np.float32([0.5, 0.5, 0.0]), (3, 1))
    a = sph_acceleration(case, cpu, points, velocity, np.full(3, 0.1, dtype=np.float32))
    np.testing.assert_array_equal(a[0, :2], a[1, :2])
    np.testing.assert_array_equal(a[0, :2], a[2, :2])
    assert a[0, 0] < -1.0  # and it does relax


def test_the_time_step_bounds_the_waves_as_they_combine():
    waves = load_waves(box_case(*WAVE))
    (one, two) = waves
    # one wave pushes hardest, the other lifts hardest: the combined force can do both
    assert one.peak_az > two.peak_az and two.peak_ax > one.peak_ax
    assert peak_wave_acceleration(waves) == pytest.approx(two.peak_ax + one.peak_az)
    assert peak_wave_acceleration(waves[:1]) == pytest.approx(one.peak_ax + one.peak_az)
    assert peak_wave_acceleration(()) == 0.0
