"""Body forces on the grid faces: gravity, the wave force, and the sponges.

The wave force is the project's one Warp function, ``wave_acceleration``, evaluated at
each face with the rest height z0 gathered from the particles around it (P2G), so the
face feels the force its particles would. Sponges relax the velocity towards rest,
du/dt = -sigma(x) u, with sigma rising quadratically from 0 at a zone's inner edge to
its rate at the wall; the relaxation is integrated implicitly, u / (1 + sigma dt),
which is stable for any rate.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..waves.forcing import WaveTable, wave_acceleration
from .layout import Grid, face_position

wp.set_module_options({"enable_backward": False})

SPONGE_SIDES = {"x_min": 0, "x_max": 1, "y_min": 2, "y_max": 3}


def pack_sponges(case):
    """(side code, width, rate) per sponge as a vec3 array; one dummy row when there are none."""
    rows = [(SPONGE_SIDES[s.side], s.width, s.rate) for s in case.spec.sponge]
    return np.array(rows or [(0.0, 0.0, 0.0)], dtype=np.float32), len(rows)


@wp.func
def sponge_rate(sponges: wp.array(dtype=wp.vec3), count: int, p: wp.vec3, length: float, width: float):
    sigma = float(0.0)
    for s in range(count):
        side = int(sponges[s][0])
        thick = sponges[s][1]
        rate = sponges[s][2]
        depth = float(0.0)  # how far into the zone, 0 at its inner edge
        if side == 0:
            depth = thick - p[0]
        elif side == 1:
            depth = p[0] - (length - thick)
        elif side == 2:
            depth = thick - p[1]
        else:
            depth = p[1] - (width - thick)
        if depth > 0.0:
            r = wp.min(depth / thick, 1.0)
            sigma += rate * r * r
    return sigma


@wp.kernel
def add_body_forces(
    g: Grid,
    c: int,
    clock: wp.array(dtype=float),
    gravity: float,
    waves: WaveTable,
    sponges: wp.array(dtype=wp.vec3),
    sponge_count: int,
    length: float,
    width: float,
    mass: wp.array3d(dtype=float),
    rest: wp.array3d(dtype=float),
    vel: wp.array3d(dtype=float),
):
    i, j, k = wp.tid()
    if mass[i, j, k] <= 0.0:
        return
    t = clock[0]  # time and step on the device, so a recorded step replays with new values
    dt = clock[1]
    p = face_position(g, c, i, j, k)
    a = wave_acceleration(waves, p[0], p[1], p[2], rest[i, j, k], t)[c]
    if c == 2:
        a -= gravity
    sigma = sponge_rate(sponges, sponge_count, p, length, width)
    vel[i, j, k] = (vel[i, j, k] + dt * a) / (1.0 + dt * sigma)
