"""Particle-grid transfers: P2G by gathering from sorted particles, and G2P.

P2G (particles to grid) uses the trilinear tent kernel. Each face gathers the
particles of the cells its kernel reaches (2 x 3 x 3 in 3D, 2 x 3 in 2D) from the
cell-sorted particle arrays, so no atomics are needed and the result is the same on
every run. Besides momentum it gathers the particles' vertical displacements
dz = z - z0 and stores the face's rest height as z_face - mean(dz): averaging the
displacement, a smooth field, rather than z0 itself keeps the face's dz equal to its
particles' even where they are unevenly spread, so the wave force on a face is the
force its particles feel.

G2P (grid to particles) blends FLIP and PIC, v = r (v_p + du(x_p)) + (1 - r) u(x_p),
with r the case's flip_ratio (Zhu and Bridson 2005), or, for APIC (Jiang et al.
2015), takes v = u(x_p) and the affine velocity C_p^a = sum_i u^a_i grad w_ip of each
component, which P2G adds back as v^a + C_p^a . (x_i - x_p).
"""

from __future__ import annotations

import warp as wp

from .layout import Grid, axis_offset, cell_key, sample_gradient, sample_velocity

wp.set_module_options({"enable_backward": False})


@wp.kernel
def particles_to_faces(
    g: Grid,
    c: int,
    apic: int,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    z0: wp.array(dtype=float),
    affine: wp.array(dtype=wp.vec3),
    cell_start: wp.array(dtype=wp.int32),
    cell_end: wp.array(dtype=wp.int32),
    vel: wp.array3d(dtype=float),
    mass: wp.array3d(dtype=float),
    rest: wp.array3d(dtype=float),
):
    i, j, k = wp.tid()
    o = axis_offset(c)
    xf = wp.vec3((float(i) + o[0]) * g.dx, (float(j) + o[1]) * g.dx, (float(k) + o[2]) * g.dx)
    if g.dim == 2:
        xf = wp.vec3(xf[0], 0.5 * g.dx, xf[2])
    # cells the kernel reaches: one either side of the face along c, three across
    lo = wp.vec3i(i - 1, j - 1, k - 1)
    hi = wp.vec3i(i + 1, j + 1, k + 1)
    if c == 0:
        hi = wp.vec3i(i, j + 1, k + 1)
    elif c == 1:
        hi = wp.vec3i(i + 1, j, k + 1)
    else:
        hi = wp.vec3i(i + 1, j + 1, k)
    if g.dim == 2:
        lo = wp.vec3i(lo[0], 0, lo[2])
        hi = wp.vec3i(hi[0], 0, hi[2])
    sw = float(0.0)
    sv = float(0.0)
    sz = float(0.0)
    for ci in range(wp.max(lo[0], 0), wp.min(hi[0], g.nx - 1) + 1):
        for cj in range(wp.max(lo[1], 0), wp.min(hi[1], g.ny - 1) + 1):
            for ck in range(wp.max(lo[2], 0), wp.min(hi[2], g.nz - 1) + 1):
                key = cell_key(g, wp.vec3i(ci, cj, ck))
                for p in range(cell_start[key], cell_end[key]):
                    d = (x[p] - xf) * g.inv_dx
                    wgt = wp.max(0.0, 1.0 - wp.abs(d[0])) * wp.max(0.0, 1.0 - wp.abs(d[2]))
                    if g.dim == 3:
                        wgt *= wp.max(0.0, 1.0 - wp.abs(d[1]))
                    if wgt > 0.0:
                        val = v[p][c]
                        if apic == 1:
                            val += wp.dot(affine[p], xf - x[p])
                        sw += wgt
                        sv += wgt * val
                        sz += wgt * (x[p][2] - z0[p])
    mass[i, j, k] = sw
    if sw > 0.0:
        vel[i, j, k] = sv / sw
        rest[i, j, k] = xf[2] - sz / sw
    else:
        vel[i, j, k] = 0.0
        rest[i, j, k] = xf[2]


@wp.kernel
def grid_to_particles(
    g: Grid,
    flip_ratio: float,
    apic: int,
    u: wp.array3d(dtype=float),
    v: wp.array3d(dtype=float),
    w: wp.array3d(dtype=float),
    u_old: wp.array3d(dtype=float),
    v_old: wp.array3d(dtype=float),
    w_old: wp.array3d(dtype=float),
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    cu: wp.array(dtype=wp.vec3),
    cv: wp.array(dtype=wp.vec3),
    cw: wp.array(dtype=wp.vec3),
):
    p = wp.tid()
    xp = x[p]
    pic = sample_velocity(u, v, w, g, xp)
    if apic == 1:
        vel[p] = pic
        cu[p] = sample_gradient(u, g, 0, xp)
        cw[p] = sample_gradient(w, g, 2, xp)
        if g.dim == 3:
            cv[p] = sample_gradient(v, g, 1, xp)
        return
    old = sample_velocity(u_old, v_old, w_old, g, xp)
    vel[p] = flip_ratio * (vel[p] + pic - old) + (1.0 - flip_ratio) * pic

