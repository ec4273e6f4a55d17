"""The grid faces and the particles feel the same wave force (grid backend)."""

import numpy as np

from gridwaves.waves import evaluate
from tests.conftest import case_with


def test_face_force_matches_the_force_on_particles(cpu):
    import warp as wp

    from gridwaves.body_force import clock_values, sponge_table
    from gridwaves.grid import make_solver
    from gridwaves.grid.forces import add_body_forces
    from gridwaves.grid.layout import sample_velocity

    case = case_with("plunging_2d.toml", "domain.length=3.0", "wave.0.x_break=2.9", "wave.0.curves={}")
    s = make_solver(case, cpu)
    # displace the particles vertically by a smooth field so that dz = z - z0 varies
    x = s.flip_particles.x.numpy()
    n = s.flip_particles.count
    x[:n, 2] += 0.02 * np.sin(2 * np.pi * x[:n, 0] / 1.5) * (x[:n, 2] / 0.2)
    s.flip_particles.x.assign(x)
    s.flip_particles.v.zero_()
    s.flip_particles.sort_by_cell()
    s._particles_to_faces()
    t = 0.6
    # the face accelerations alone: zero velocity, no gravity, no sponges, dt = 1
    clock = wp.array(clock_values(1.0, t), dtype=float, device=cpu)
    no_sponges = sponge_table(case_with("plunging_2d.toml", "sponge=[]"), cpu)
    for c in (0, 2):
        s.vel[c].zero_()
        wp.launch(add_body_forces, dim=s.vel[c].shape,
                  inputs=[s.grid, c, clock, wp.vec3(0.0), s.wave_table, no_sponges, s.mass[c], s.rest[c], s.vel[c]],
                  device=cpu)  # fmt: skip
    pos = s.flip_particles.x.numpy()[:n]
    z0 = s.flip_particles.z0.numpy()[:n]
    ax, _, az = evaluate(s.waves, pos[:, 0], pos[:, 1], pos[:, 2], z0, t)
    grid_acc = np.array(_sample_faces_at(s, pos))
    inside = (pos[:, 2] < 0.17) & (pos[:, 0] > 0.1) & (pos[:, 0] < 2.7)  # away from the surface and the break
    scale_x = np.abs(ax[inside]).max()
    scale_z = np.abs(az[inside]).max()
    assert scale_x > 0.1 and scale_z > 1.0
    err_x = np.abs(grid_acc[inside, 0] - ax[inside]).max() / scale_x
    err_z = np.abs(grid_acc[inside, 2] - az[inside]).max() / scale_z
    # trilinear interpolation error of fields resolved by about 20 cells per width
    assert err_x < 0.03 and err_z < 0.03, (err_x, err_z)


def _sample_faces_at(s, pos):
    import warp as wp

    from gridwaves.grid.layout import Grid, sample_velocity

    @wp.kernel
    def probe(g: Grid, u: wp.array3d(dtype=float), v: wp.array3d(dtype=float), w: wp.array3d(dtype=float),
              p: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):  # fmt: skip
        i = wp.tid()
        out[i] = sample_velocity(u, v, w, g, p[i])

    pts = wp.array(pos, dtype=wp.vec3, device=s.device)
    out = wp.zeros(len(pos), dtype=wp.vec3, device=s.device)
    wp.launch(probe, dim=len(pos), inputs=[s.grid, s.vel[0], s.vel[1], s.vel[2], pts, out], device=s.device)
    return out.numpy()
