"""Body forces on the grid faces: gravity, the wave force and the sponges (gridwaves.body_force).

The body force is evaluated at each face with the rest height z0 gathered from the
particles around it (P2G), so the face feels the force its particles would; faces
without fluid mass are left alone.
"""

from __future__ import annotations

import warp as wp

from ..body_force import CLOCK_DT, CLOCK_TIME, body_acceleration, relaxed, sponge_rate
from ..waves.forcing import WaveTable
from .layout import Grid, face_position

wp.set_module_options({"enable_backward": False})


@wp.kernel
def add_body_forces(
    g: Grid,
    c: int,
    clock: wp.array(dtype=float),
    gravity: wp.vec3,
    waves: WaveTable,
    sponges: wp.array(dtype=wp.vec4),
    mass: wp.array3d(dtype=float),
    rest: wp.array3d(dtype=float),
    vel: wp.array3d(dtype=float),
):
    i, j, k = wp.tid()
    if mass[i, j, k] <= 0.0:
        return
    dt = clock[CLOCK_DT]
    p = face_position(g, c, i, j, k)
    a = body_acceleration(waves, gravity, p, rest[i, j, k], clock[CLOCK_TIME])[c]
    vel[i, j, k] = vel[i, j, k] + dt * relaxed(a, vel[i, j, k], sponge_rate(p, sponges), dt)
