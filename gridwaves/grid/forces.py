"""Body forces on the grid faces: gravity, the wave force and the sponges (gridwaves.body_force).

The body force is evaluated at each face with the rest height z0 gathered from the
particles around it (P2G), so the face feels the force its particles would; faces
without fluid mass are left alone. With all particles it is applied as P2G gathers
each face (``transfer.particles_to_faces``); the narrow band fills faces after the
gather, so there it runs as its own pass (``add_body_forces``).
"""

from __future__ import annotations

import warp as wp

from ..body_force import CLOCK_DT, CLOCK_TIME, body_acceleration, relaxed, sponge_rate
from ..waves.forcing import WaveTable
from .layout import Grid, face_position

wp.set_module_options({"enable_backward": False})


@wp.func
def forced(g: Grid, c: int, i: int, j: int, k: int, clock: wp.array(dtype=float), gravity: wp.vec3,
           waves: WaveTable, sponges: wp.array(dtype=wp.vec4), rest: float, vel: float):  # fmt: skip
    """Component c of the velocity on face (i, j, k) after a step of the body force."""
    dt = clock[CLOCK_DT]
    p = face_position(g, c, i, j, k)
    a = body_acceleration(waves, gravity, p, rest, clock[CLOCK_TIME])[c]
    return vel + dt * relaxed(a, vel, sponge_rate(p, sponges), dt)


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
    vel[i, j, k] = forced(g, c, i, j, k, clock, gravity, waves, sponges, rest[i, j, k], vel[i, j, k])
