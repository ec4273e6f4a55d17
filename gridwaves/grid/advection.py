"""The particles' step through the grid velocity: G2P, midpoint RK2 advection, the
blow-up checks and the largest speed, in one pass over the particles.

G2P (``transfer.particle_velocity``) samples u(x) at the particle, which is also the
first RK2 stage: x* = x + dt/2 u(x),  x_new = x + dt u(x*). Particles ending inside a
solid are pushed out along the solid distance gradient and all are kept in the box.
The same pass counts particles with a non-finite state, a speed past the case's
bound, or a step that carried them more than two cells outside the box (a blow-up,
since the CFL limit allows less than one), remembers one offender for the error
message, and takes the largest particle speed (for the next step's dt) and the highest
particle (for the stored height, extent.py) as block maxima, one atomic each per block.
"""

from __future__ import annotations

import warp as wp

from .boundaries import push_out_of_solids
from .layout import Grid, sample_velocity
from .transfer import particle_velocity

wp.set_module_options({"enable_backward": False})

NONFINITE = 0
TOO_FAST = 1
LEFT_DOMAIN = 2


# Capped: uncapped it takes 102 registers a thread, two blocks of 256 an SM, too few to
# hide the latency of its scattered trilinear loads; at 80 it runs three (as G2P alone
# did) and spills a little, to L1.
@wp.kernel(cuda_max_registers=80)
def advance_particles(
    g: Grid,
    chunk: int,
    count: int,
    dt: float,
    flip_ratio: float,
    apic: int,
    u: wp.array3d(dtype=float),
    v: wp.array3d(dtype=float),
    w: wp.array3d(dtype=float),
    u_old: wp.array3d(dtype=float),
    v_old: wp.array3d(dtype=float),
    w_old: wp.array3d(dtype=float),
    nodes: wp.array3d(dtype=float),
    lo: wp.vec3,
    hi: wp.vec3,
    max_speed: float,
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    cu: wp.array(dtype=wp.vec3),
    cv: wp.array(dtype=wp.vec3),
    cw: wp.array(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    offender: wp.array(dtype=wp.int32),
    speed: wp.array(dtype=float),
):
    """One block per chunk of particles (``reduce.chunks``); speed[0] = max(speed[0], the largest
    |v|), speed[1] = max(speed[1], the highest particle's z)."""
    blk, lane = wp.tid()
    stop = wp.min(blk * chunk + chunk, count)
    top = float(0.0)
    highest = float(0.0)
    p = blk * chunk + lane
    while p < stop:
        xp = x[p]
        pic = sample_velocity(u, v, w, g, xp)
        vp = particle_velocity(g, flip_ratio, apic, u, v, w, u_old, v_old, w_old, p, xp, vel[p], pic, cu, cv, cw)
        vel[p] = vp
        top = wp.max(top, wp.length(vp))
        new = xp + dt * sample_velocity(u, v, w, g, xp + 0.5 * dt * pic)
        if not (wp.isfinite(new) and wp.isfinite(vp)):
            wp.atomic_add(flags, NONFINITE, 1)
            wp.atomic_max(offender, NONFINITE, p)
        else:
            if wp.length(vp) > max_speed:
                wp.atomic_add(flags, TOO_FAST, 1)
                wp.atomic_max(offender, TOO_FAST, p)
            slack = 2.0 * g.dx
            if (new[0] < lo[0] - slack or new[0] > hi[0] + slack or new[2] < lo[2] - slack
                    or new[2] > hi[2] + slack or new[1] < lo[1] - slack or new[1] > hi[1] + slack):  # fmt: skip
                wp.atomic_add(flags, LEFT_DOMAIN, 1)
                wp.atomic_max(offender, LEFT_DOMAIN, p)
            moved = push_out_of_solids(g, nodes, new, lo, hi)
            x[p] = moved
            highest = wp.max(highest, moved[2])
        p += wp.block_dim()
    m = wp.tile_max(wp.tile(top))
    h = wp.tile_max(wp.tile(highest))
    if lane == 0:
        wp.atomic_max(speed, 0, m[0])
        wp.atomic_max(speed, 1, h[0])
