"""Solid boundaries on the MAC grid: the bed, the case's blocks and the tank walls.

The solids enter the pressure solve through fractional face weights (Batty, Bertails
and Bridson 2007, "A fast variational framework for accurate solid-fluid coupling"):
each face carries the fraction of its area that lies outside the solids, so a sloped
bed or a block that cuts cells is neither a staircase that water sticks to nor a gap
that water leaks through. The tank walls are faces of weight 0. After projection the
velocity on closed faces is set to the fluid velocity with its component normal to
the solid removed (free slip), and particles that end inside a solid are pushed out
along the gradient of the solid signed distance.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..geometry import solid_distance
from .layout import Grid, axis_offset, sample, sample_gradient, sample_velocity

wp.set_module_options({"enable_backward": False})

SUBSAMPLES = 8  # per side of a 3D face when measuring its open fraction
# distances within this fraction of a cell are 0: a solid face on a node plane at a decimal
# coordinate (2.0 m with 0.02 m cells) comes out as +-1e-16 m, which would open the faces on it
# on one side of a block and close them on the other
ON_THE_NODE = 1e-6


def node_solid_distance(case, shape, dx, dim):
    """Signed distance to the solids (m) at the grid nodes, (nx+1, ny+1, nz+1), float32;
    exactly 0 on a solid's surface."""
    nx, ny, nz = shape
    xs = np.arange(nx + 1) * dx
    ys = np.arange(ny + 1) * dx
    zs = np.arange(nz + 1) * dx
    out = np.empty((nx + 1, ny + 1, nz + 1), dtype=np.float32)
    if dim == 2:
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        out[:] = _snapped(solid_distance(case, X, 0.0, Z), dx)[:, None, :]
        return out
    Y, Z = np.meshgrid(ys, zs, indexing="ij")
    for i, x in enumerate(xs):  # a slab at a time keeps host memory small on big grids
        out[i] = _snapped(solid_distance(case, np.full_like(Y, x), Y, Z), dx)
    return out


def _snapped(distance, dx):
    return np.where(np.abs(distance) < ON_THE_NODE * dx, 0.0, distance)


@wp.func
def open_fraction_1d(a: float, b: float):
    """Fraction of a segment outside the solid, for a signed distance linear along it."""
    if a > 0.0 and b > 0.0:
        return 1.0
    if a <= 0.0 and b <= 0.0:
        return 0.0
    return wp.max(a, b) / (wp.abs(a) + wp.abs(b))


@wp.func
def open_fraction_2d(p00: float, p10: float, p01: float, p11: float):
    """Fraction of a square face outside the solid, the distance bilinear over it (sampled)."""
    n = SUBSAMPLES
    count = int(0)
    for a in range(n):
        s = (float(a) + 0.5) / float(n)
        for b in range(n):
            t = (float(b) + 0.5) / float(n)
            v = (1.0 - s) * ((1.0 - t) * p00 + t * p01) + s * ((1.0 - t) * p10 + t * p11)
            if v > 0.0:
                count += 1
    return float(count) / float(n * n)


@wp.kernel
def face_weights_kernel(g: Grid, c: int, nodes: wp.array3d(dtype=float), weight: wp.array3d(dtype=float)):
    i, j, k = wp.tid()
    idx = wp.vec3i(i, j, k)
    n = wp.vec3i(g.nx, g.ny, g.nz)
    # faces on the tank walls are closed
    if idx[c] == 0 or idx[c] == n[c]:
        weight[i, j, k] = 0.0
        return
    if g.dim == 2:
        if c == 1:
            weight[i, j, k] = 0.0
        elif c == 0:
            weight[i, j, k] = open_fraction_1d(nodes[i, 0, k], nodes[i, 0, k + 1])
        else:
            weight[i, j, k] = open_fraction_1d(nodes[i, 0, k], nodes[i + 1, 0, k])
        return
    if c == 0:
        w = open_fraction_2d(nodes[i, j, k], nodes[i, j + 1, k], nodes[i, j, k + 1], nodes[i, j + 1, k + 1])
    elif c == 1:
        w = open_fraction_2d(nodes[i, j, k], nodes[i + 1, j, k], nodes[i, j, k + 1], nodes[i + 1, j, k + 1])
    else:
        w = open_fraction_2d(nodes[i, j, k], nodes[i + 1, j, k], nodes[i, j + 1, k], nodes[i + 1, j + 1, k])
    weight[i, j, k] = w


@wp.kernel
def constrain_velocity_kernel(
    g: Grid,
    c: int,
    weight: wp.array3d(dtype=float),
    nodes: wp.array3d(dtype=float),
    u: wp.array3d(dtype=float),
    v: wp.array3d(dtype=float),
    w: wp.array3d(dtype=float),
    out: wp.array3d(dtype=float),
):
    """On closed faces (weight 0) keep only the velocity tangent to the solid (free slip)."""
    i, j, k = wp.tid()
    idx = wp.vec3i(i, j, k)
    n = wp.vec3i(g.nx, g.ny, g.nz)
    o = axis_offset(c)
    comp = out[i, j, k]
    if weight[i, j, k] > 0.0:
        return
    if idx[c] == 0 or idx[c] == n[c]:
        out[i, j, k] = 0.0  # tank wall: no flow through it
        return
    p = wp.vec3((float(i) + o[0]) * g.dx, (float(j) + o[1]) * g.dx, (float(k) + o[2]) * g.dx)
    vel = sample_velocity(u, v, w, g, p)
    normal = sample_gradient(nodes, g, 4, p)
    ln = wp.length(normal)
    if ln > 0.0:
        normal = normal / ln
        vel = vel - wp.dot(vel, normal) * normal
        comp = vel[c]
    else:
        comp = 0.0
    out[i, j, k] = comp


@wp.func
def reflect_into(p: float, lo: float, hi: float):
    """p mirrored back into [lo, hi] at the wall it crossed. Particles that overshoot a wall
    land as far apart as they arrived; a clamp stacks them on the wall, and in a corner on
    one point, where the velocity and the density correction's displacement vanish, so
    nothing separates them again (docs/grid_solver.md, "Packed cells, walls and bounded
    moves")."""
    if p < lo:
        p = 2.0 * lo - p
    if p > hi:
        p = 2.0 * hi - p
    return wp.clamp(p, lo, hi)


@wp.func
def push_out_of_solids(g: Grid, nodes: wp.array3d(dtype=float), p: wp.vec3, lo: wp.vec3, hi: wp.vec3):
    """Move p out of the solids along the distance gradient and back into the box [lo, hi]."""
    margin = 0.05 * g.dx
    d = sample(nodes, g, 4, p)
    if d < margin:
        n = sample_gradient(nodes, g, 4, p)
        ln = wp.length(n)
        if ln > 1.0e-6:
            p = p + (margin - d) * (n / ln)
    return wp.vec3(reflect_into(p[0], lo[0], hi[0]), reflect_into(p[1], lo[1], hi[1]), reflect_into(p[2], lo[2], hi[2]))


def upload_solids(case, grid: Grid, device):
    """Node distances and the face weights (wu, wv, ww) on the device."""
    nodes_np = node_solid_distance(case, (grid.nx, grid.ny, grid.nz), grid.dx, grid.dim)
    nodes = wp.array(nodes_np, dtype=float, device=device)
    shapes = [(grid.nx + 1, grid.ny, grid.nz), (grid.nx, grid.ny + 1, grid.nz), (grid.nx, grid.ny, grid.nz + 1)]
    weights = []
    for c, shape in enumerate(shapes):
        wgt = wp.zeros(shape, dtype=float, device=device)
        wp.launch(face_weights_kernel, dim=shape, inputs=[grid, c, nodes, wgt], device=device)
        weights.append(wgt)
    return nodes, weights
