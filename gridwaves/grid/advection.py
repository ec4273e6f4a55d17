"""Particle advection through the grid velocity (midpoint RK2), with the blow-up checks.

x* = x + dt/2 u(x),  x_new = x + dt u(x*); particles ending inside a solid are pushed
out along the solid distance gradient and all are kept in the box. The same pass
counts particles with a non-finite state, a speed past the case's bound, or a step
that carried them more than two cells outside the box (a blow-up, since the CFL
limit allows less than one), and remembers one offender for the error message.
"""

from __future__ import annotations

import warp as wp

from .boundaries import push_out_of_solids
from .layout import Grid, sample_velocity

wp.set_module_options({"enable_backward": False})

NONFINITE = 0
TOO_FAST = 1
LEFT_DOMAIN = 2


@wp.kernel
def advect_particles(
    g: Grid,
    dt: float,
    u: wp.array3d(dtype=float),
    v: wp.array3d(dtype=float),
    w: wp.array3d(dtype=float),
    nodes: wp.array3d(dtype=float),
    lo: wp.vec3,
    hi: wp.vec3,
    max_speed: float,
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    offender: wp.array(dtype=wp.int32),
):
    p = wp.tid()
    xp = x[p]
    mid = xp + 0.5 * dt * sample_velocity(u, v, w, g, xp)
    new = xp + dt * sample_velocity(u, v, w, g, mid)
    vp = vel[p]
    if not (wp.isfinite(new) and wp.isfinite(vp)):
        wp.atomic_add(flags, NONFINITE, 1)
        wp.atomic_max(offender, NONFINITE, p)
        return
    if wp.length(vp) > max_speed:
        wp.atomic_add(flags, TOO_FAST, 1)
        wp.atomic_max(offender, TOO_FAST, p)
    slack = 2.0 * g.dx
    if (new[0] < lo[0] - slack or new[0] > hi[0] + slack or new[2] < lo[2] - slack or new[2] > hi[2] + slack
            or new[1] < lo[1] - slack or new[1] > hi[1] + slack):  # fmt: skip
        wp.atomic_add(flags, LEFT_DOMAIN, 1)
        wp.atomic_max(offender, LEFT_DOMAIN, p)
    x[p] = push_out_of_solids(g, nodes, new, lo, hi)
