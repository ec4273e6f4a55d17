"""Particle-grid transfers: P2G by gathering from sorted particles, and G2P.

P2G (particles to grid) uses the trilinear tent kernel. One thread per cell gathers
the three faces on the cell's low sides (u at i, v at j, w at k) from the cell-sorted
particles of the 3 x 3 x 3 cells around it (3 x 3 in 2D), reading each particle once for
all three; each face sums only the cells its kernel reaches (2 x 3 x 3), in the same
fixed order, so no atomics are needed and the result is the same on every run. With
all particles (no narrow band) the same pass applies the body force (``forces.forced``)
and keeps the face velocity before it for the FLIP increment. Besides momentum it
gathers the particles' vertical displacements dz = z - z0 and stores the face's rest
height as z_face - mean(dz): averaging the displacement, a smooth field, rather than z0
itself keeps the face's dz equal to its particles' even where they are unevenly spread,
so the wave force on a face is the force its particles feel.

G2P (grid to particles) blends FLIP and PIC, v = r (v_p + du(x_p)) + (1 - r) u(x_p),
with r the case's flip_ratio (Zhu and Bridson 2005), or, for APIC (Jiang et al.
2015), takes v = u(x_p) and the affine velocity C_p^a = sum_i u^a_i grad w_ip of each
component, which P2G adds back as v^a + C_p^a . (x_i - x_p).
"""

from __future__ import annotations

import warp as wp

from ..waves.forcing import WaveTable
from .forces import forced
from .layout import Grid, cell_key, face_position, sample_gradient, sample_velocity
from .tiles import Tiling, tile_index

wp.set_module_options({"enable_backward": False})


@wp.struct
class Faces:
    """One velocity component's face arrays that P2G writes."""

    vel: wp.array3d(dtype=float)  # the velocity (after the body force, if applied)
    mass: wp.array3d(dtype=float)  # the sum of the particles' weights
    rest: wp.array3d(dtype=float)  # the rest height z0 of the face's water
    vel_old: wp.array3d(dtype=float)  # the gathered velocity, before the force
    valid: wp.array3d(dtype=wp.int8)  # 1 where the face has mass


def faces(vel, mass, rest, vel_old, valid) -> Faces:
    f = Faces()
    f.vel, f.mass, f.rest, f.vel_old, f.valid = vel, mass, rest, vel_old, valid
    return f


@wp.func
def tent(g: Grid, d: wp.vec3):
    """The trilinear (bilinear in 2D) weight at offset d (in cells)."""
    wgt = wp.max(0.0, 1.0 - wp.abs(d[0])) * wp.max(0.0, 1.0 - wp.abs(d[2]))
    if g.dim == 3:
        wgt *= wp.max(0.0, 1.0 - wp.abs(d[1]))
    return wgt


@wp.func
def face_weight(g: Grid, here: bool, xp: wp.vec3, xf: wp.vec3):
    """The tent weight of a particle at xp for the face at xf (0 for a face not gathered here)."""
    if here:
        return tent(g, (xp - xf) * g.inv_dx)
    return 0.0


@wp.func
def add_particle(g: Grid, wgt: float, apic: int, xp: wp.vec3, xf: wp.vec3, val: float, dz: float,
                 affine: wp.array(dtype=wp.vec3), p: int, sums: wp.vec3):  # fmt: skip
    """sums + particle p's (weight, weight * velocity, weight * dz) for the face at xf."""
    if wgt > 0.0:
        if apic == 1:
            val += wp.dot(affine[p], xf - xp)
        return sums + wp.vec3(wgt, wgt * val, wgt * dz)
    return sums


@wp.func
def store_face(g: Grid, c: int, i: int, j: int, k: int, sums: wp.vec3, xf: wp.vec3, with_forces: int,
               clock: wp.array(dtype=float), gravity: wp.vec3, waves: WaveTable, sponges: wp.array(dtype=wp.vec4),
               out: Faces):  # fmt: skip
    """Write face (i, j, k) from its sums (weight, weight * velocity, weight * dz)."""
    sw = sums[0]
    vel = float(0.0)
    rest = xf[2]
    if sw > 0.0:
        vel = sums[1] / sw
        rest = xf[2] - sums[2] / sw
    out.mass[i, j, k] = sw
    out.rest[i, j, k] = rest
    if with_forces == 0:
        out.vel[i, j, k] = vel
        return
    out.vel_old[i, j, k] = vel
    if sw > 0.0:
        out.vel[i, j, k] = forced(g, c, i, j, k, clock, gravity, waves, sponges, rest, vel)
        out.valid[i, j, k] = wp.int8(1)
    else:
        out.vel[i, j, k] = vel  # set from vel_old once that is extrapolated (keep_extrapolated)
        out.valid[i, j, k] = wp.int8(0)


# Capped: the body force in its epilogue would take it to 92 registers a thread (the
# gather alone needs 55); at 64 the force spills a little, once per face.
@wp.kernel(cuda_max_registers=64)
def particles_to_faces(
    g: Grid,
    apic: int,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    z0: wp.array(dtype=float),
    affine_u: wp.array(dtype=wp.vec3),
    affine_v: wp.array(dtype=wp.vec3),
    affine_w: wp.array(dtype=wp.vec3),
    cell_start: wp.array(dtype=wp.int32),
    cell_end: wp.array(dtype=wp.int32),
    with_forces: int,
    clock: wp.array(dtype=float),
    gravity: wp.vec3,
    waves: WaveTable,
    sponges: wp.array(dtype=wp.vec4),
    t: Tiling,
    reached: wp.array(dtype=wp.int32),
    out_u: Faces,
    out_v: Faces,
    out_w: Faces,
):
    """Over (nx+1, ny+1, nz+1) cells (ny = 1 in 2D): the low u, v and w faces of cell (i, j, k).
    In a tile that no particle reaches (``reached``), the faces are stored empty at once."""
    i, j, k = wp.tid()
    has_u = j < g.ny and k < g.nz
    has_v = g.dim == 3 and i < g.nx and k < g.nz
    has_w = i < g.nx and j < g.ny
    xu = face_position(g, 0, i, j, k)
    xv = face_position(g, 1, i, j, k)
    xw = face_position(g, 2, i, j, k)
    su = wp.vec3(0.0)
    sv = wp.vec3(0.0)
    sw = wp.vec3(0.0)
    jlo = wp.max(j - 1, 0)
    jhi = wp.min(j + 1, g.ny - 1)
    if g.dim == 2:
        jlo = 0
        jhi = 0
    ilo = wp.max(i - 1, 0)
    ihi = wp.min(i + 1, g.nx - 1)
    if reached[tile_index(t, i, j, k)] == 0:
        ihi = ilo - 1  # no particle within reach: no cell's range is read, the faces are stored empty
    for ci in range(ilo, ihi + 1):
        for cj in range(jlo, jhi + 1):
            for ck in range(wp.max(k - 1, 0), wp.min(k + 1, g.nz - 1) + 1):
                key = cell_key(g, wp.vec3i(ci, cj, ck))
                # a face's kernel reaches one cell past it along its own axis only, so
                # the cell past all three (past both in 2D) is no face's
                u_here = has_u and ci <= i
                v_here = has_v and cj <= j
                w_here = has_w and ck <= k
                if not (u_here or v_here or w_here):
                    continue
                for p in range(cell_start[key], cell_end[key]):
                    xp = x[p]
                    wu = face_weight(g, u_here, xp, xu)
                    wv = face_weight(g, v_here, xp, xv)
                    ww = face_weight(g, w_here, xp, xw)
                    # nearly half the particles reached weigh nothing on all three faces
                    # (47 % on still water): their velocity and rest height are not read
                    if wu > 0.0 or wv > 0.0 or ww > 0.0:
                        vp = v[p]
                        dz = xp[2] - z0[p]
                        su = add_particle(g, wu, apic, xp, xu, vp[0], dz, affine_u, p, su)
                        sv = add_particle(g, wv, apic, xp, xv, vp[1], dz, affine_v, p, sv)
                        sw = add_particle(g, ww, apic, xp, xw, vp[2], dz, affine_w, p, sw)
    if has_u:
        store_face(g, 0, i, j, k, su, xu, with_forces, clock, gravity, waves, sponges, out_u)
    if has_v:
        store_face(g, 1, i, j, k, sv, xv, with_forces, clock, gravity, waves, sponges, out_v)
    if has_w:
        store_face(g, 2, i, j, k, sw, xw, with_forces, clock, gravity, waves, sponges, out_w)


@wp.kernel
def keep_extrapolated(mass: wp.array3d(dtype=float), vel_old: wp.array3d(dtype=float),
                      vel: wp.array3d(dtype=float)):  # fmt: skip
    """vel = vel_old on the faces without mass (the body force leaves them alone)."""
    i, j, k = wp.tid()
    if mass[i, j, k] <= 0.0:
        vel[i, j, k] = vel_old[i, j, k]


@wp.func
def particle_velocity(g: Grid, flip_ratio: float, apic: int, u: wp.array3d(dtype=float), v: wp.array3d(dtype=float),
                      w: wp.array3d(dtype=float), u_old: wp.array3d(dtype=float), v_old: wp.array3d(dtype=float),
                      w_old: wp.array3d(dtype=float), p: int, xp: wp.vec3, vp: wp.vec3, pic: wp.vec3,
                      cu: wp.array(dtype=wp.vec3), cv: wp.array(dtype=wp.vec3), cw: wp.array(dtype=wp.vec3)):  # fmt: skip
    """G2P for particle p at xp with velocity vp, given pic = u(xp): its new velocity
    (for APIC, its affine velocities are stored too)."""
    if apic == 1:
        cu[p] = sample_gradient(u, g, 0, xp)
        cw[p] = sample_gradient(w, g, 2, xp)
        if g.dim == 3:
            cv[p] = sample_gradient(v, g, 1, xp)
        return pic
    old = sample_velocity(u_old, v_old, w_old, g, xp)
    return flip_ratio * (vp + pic - old) + (1.0 - flip_ratio) * pic
