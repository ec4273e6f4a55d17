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

from ..geometry import bed_polyline
from ..obstacles import device_mesh, mesh_distance, mesh_solids
from .layout import Grid, axis_offset, sample, sample_gradient, sample_velocity

wp.set_module_options({"enable_backward": False})

SUBSAMPLES = 8  # per side of a 3D face when measuring its open fraction
# distances within this fraction of a cell are 0: a solid face on a node plane at a decimal
# coordinate (2.0 m with 0.02 m cells) comes out as +-1e-16 m, which would open the faces on it
# on one side of a block and close them on the other
ON_THE_NODE = 1e-6


@wp.struct
class NodeSolids:
    """The case's solids for ``node_distances``: the bed polyline (held beyond its ends),
    the blocks' corners (y unused in 2D), in float64 as ``geometry.solid_distance`` has
    them, and the mesh obstacles' ids (with the plane y that cuts each in 2D)."""

    three_d: int
    bed: wp.array(dtype=wp.vec2d)
    block_lo: wp.array(dtype=wp.vec3d)
    block_hi: wp.array(dtype=wp.vec3d)
    meshes: wp.array(dtype=wp.uint64)
    mesh_slice_y: wp.array(dtype=float)


@wp.func
def bed_distance64(bed: wp.array(dtype=wp.vec2d), x: wp.float64, z: wp.float64):
    """Signed distance to the bed polyline, negative below it (``geometry.bed_distance``)."""
    best = wp.float64(1.0e300)
    below_of = bed[0][1]  # the bed's elevation at x, numpy.interp's (the right value at a vertical step)
    n = bed.shape[0]
    for k in range(n - 1):
        a = bed[k]
        b = bed[k + 1]
        ex = b[0] - a[0]
        ez = b[1] - a[1]
        length2 = ex * ex + ez * ez
        if length2 > wp.float64(0.0):
            u = wp.clamp(((x - a[0]) * ex + (z - a[1]) * ez) / length2, wp.float64(0.0), wp.float64(1.0))
            dx = x - (a[0] + u * ex)
            dz = z - (a[1] + u * ez)
            best = wp.min(best, wp.sqrt(dx * dx + dz * dz))
        if x >= a[0] and x <= b[0]:
            below_of = wp.where(b[0] > a[0], (ez / ex) * (x - a[0]) + a[1], b[1])
    if x > bed[n - 1][0]:
        below_of = bed[n - 1][1]
    return wp.where(z < below_of, -best, best)


@wp.func
def box_distance64(lo: wp.vec3d, hi: wp.vec3d, p: wp.vec3d, three_d: int):
    """Signed distance to an axis-aligned box (``geometry.box_distance``); y ignored in 2D."""
    zero = wp.float64(0.0)
    half = wp.float64(0.5)
    qx = wp.abs(p[0] - half * (lo[0] + hi[0])) - half * (hi[0] - lo[0])
    qz = wp.abs(p[2] - half * (lo[2] + hi[2])) - half * (hi[2] - lo[2])
    qy = wp.float64(-1.0e300)
    if three_d == 1:
        qy = wp.abs(p[1] - half * (lo[1] + hi[1])) - half * (hi[1] - lo[1])
    ox = wp.max(qx, zero)
    oy = wp.max(qy, zero)
    oz = wp.max(qz, zero)
    return wp.sqrt(ox * ox + oy * oy + oz * oz) + wp.min(wp.max(wp.max(qx, qy), qz), zero)


@wp.kernel
def node_distances(solids: NodeSolids, dx: wp.float64, snap: wp.float64, out: wp.array3d(dtype=float)):
    """The signed distance to the solids (m) at node (i, j, k), 0 within ``snap`` of one."""
    i, j, k = wp.tid()
    p = wp.vec3d(wp.float64(i) * dx, wp.float64(j) * dx, wp.float64(k) * dx)
    if solids.three_d == 0:
        p = wp.vec3d(p[0], wp.float64(0.0), p[2])
    d = bed_distance64(solids.bed, p[0], p[2])
    for b in range(solids.block_lo.shape[0]):
        d = wp.min(d, box_distance64(solids.block_lo[b], solids.block_hi[b], p, solids.three_d))
    for m in range(solids.meshes.shape[0]):
        q = wp.vec3(float(p[0]), float(p[1]), float(p[2]))
        if solids.three_d == 0:
            q = wp.vec3(q[0], solids.mesh_slice_y[m], q[2])
        d = wp.min(d, wp.float64(mesh_distance(solids.meshes[m], q)))
    if wp.abs(d) < snap:
        d = wp.float64(0.0)
    out[i, j, k] = float(d)


def node_solids(case, device) -> NodeSolids:
    """The case's bed, blocks and mesh obstacles as ``node_distances`` reads them, on ``device``."""
    spec = case.spec
    three_d = spec.domain.dimensions == 3
    solids = NodeSolids()
    solids.three_d = int(three_d)
    solids.bed = wp.array(bed_polyline(case), dtype=wp.vec2d, device=device)
    corners = [[box.min, box.max] if three_d else [(box.min[0], 0.0, box.min[1]), (box.max[0], 0.0, box.max[1])]
               for box in spec.block]  # fmt: skip
    corners = np.array(corners, dtype=np.float64).reshape(-1, 2, 3)
    solids.block_lo = wp.array(corners[:, 0], dtype=wp.vec3d, device=device)
    solids.block_hi = wp.array(corners[:, 1], dtype=wp.vec3d, device=device)
    meshes = mesh_solids(case)
    # device_mesh keeps each wp.Mesh alive for the process, so the ids stay valid
    solids.meshes = wp.array(np.array([device_mesh(m, str(device)).id for m in meshes], dtype=np.uint64),
                             dtype=wp.uint64, device=device)  # fmt: skip
    solids.mesh_slice_y = wp.array(np.array([m.slice_y for m in meshes], dtype=np.float32), dtype=float,
                                   device=device)  # fmt: skip
    return solids


def node_solid_distance(case, grid: Grid, device):
    """Signed distance to the solids (m) at the grid nodes, (nx+1, ny+1, nz+1), on ``device``;
    exactly 0 on a solid's surface. ``geometry.solid_distance`` at the nodes, computed on the
    device (a 512^3 grid has 135 million nodes)."""
    out = wp.zeros((grid.nx + 1, grid.ny + 1, grid.nz + 1), dtype=float, device=device)
    dx = float(grid.dx)
    wp.launch(node_distances, dim=out.shape, inputs=[node_solids(case, device), wp.float64(dx),
                                                     wp.float64(ON_THE_NODE * dx), out], device=device)  # fmt: skip
    return out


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


@wp.kernel
def solid_cells(g: Grid, nodes: wp.array3d(dtype=float), out: wp.array3d(dtype=wp.int8)):
    """1 where the cell centre lies inside a solid."""
    i, j, k = wp.tid()
    xc = wp.vec3((float(i) + 0.5) * g.dx, (float(j) + 0.5) * g.dx, (float(k) + 0.5) * g.dx)
    if g.dim == 2:
        xc = wp.vec3(xc[0], 0.5 * g.dx, xc[2])
    out[i, j, k] = wp.where(sample(nodes, g, 4, xc) < 0.0, wp.int8(1), wp.int8(0))


@wp.kernel
def closed_cells(g: Grid, wu: wp.array3d(dtype=float), wv: wp.array3d(dtype=float), ww: wp.array3d(dtype=float),
                 out: wp.array3d(dtype=wp.int8)):  # fmt: skip
    """1 where every face of the cell is closed: no water enters it (a cut cell, partly
    open, can hold water)."""
    i, j, k = wp.tid()
    closed = wu[i, j, k] == 0.0 and wu[i + 1, j, k] == 0.0 and ww[i, j, k] == 0.0 and ww[i, j, k + 1] == 0.0
    if g.dim == 3:
        closed = closed and wv[i, j, k] == 0.0 and wv[i, j + 1, k] == 0.0
    out[i, j, k] = wp.where(closed, wp.int8(1), wp.int8(0))


def upload_solids(case, grid: Grid, device):
    """On the device: node distances, the face weights (wu, wv, ww), and two int8 cell masks,
    ``solid`` (1 where the cell centre lies inside a solid) and ``closed`` (1 where all the
    cell's faces are closed)."""
    nodes = node_solid_distance(case, grid, device)
    cells = (grid.nx, grid.ny, grid.nz)
    solid = wp.zeros(cells, dtype=wp.int8, device=device)
    wp.launch(solid_cells, dim=cells, inputs=[grid, nodes, solid], device=device)
    shapes = [(grid.nx + 1, grid.ny, grid.nz), (grid.nx, grid.ny + 1, grid.nz), (grid.nx, grid.ny, grid.nz + 1)]
    weights = []
    for c, shape in enumerate(shapes):
        wgt = wp.zeros(shape, dtype=float, device=device)
        wp.launch(face_weights_kernel, dim=shape, inputs=[grid, c, nodes, wgt], device=device)
        weights.append(wgt)
    closed = wp.zeros(cells, dtype=wp.int8, device=device)
    wp.launch(closed_cells, dim=cells, inputs=[grid, *weights, closed], device=device)
    return nodes, weights, solid, closed
