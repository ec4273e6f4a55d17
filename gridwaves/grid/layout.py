"""The staggered (MAC) grid: sizes, face positions and interpolation.

Cells are cubes of side dx indexed (i, j, k) along (x, y, z); arrays are stored
C-ordered with k fastest, so a vertical column is contiguous. Velocity components
live on faces: u on (nx+1, ny, nz) x-faces at (i dx, (j+1/2) dx, (k+1/2) dx), v on
(nx, ny+1, nz) y-faces, w on (nx, ny, nz+1) z-faces; scalars (level set, pressure) at
cell centres; the solid signed distance at the (nx+1, ny+1, nz+1) nodes.

A 2D case is one cell thick in y (ny = 1) with v = 0, and every stencil here skips
the y direction when ``dim == 2``, so a 2D step costs what a 2D solver's would.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.struct
class Grid:
    nx: int
    ny: int
    nz: int
    dim: int
    dx: float
    inv_dx: float


def make_grid(shape, dx, dim) -> Grid:
    g = Grid()
    g.nx, g.ny, g.nz = (int(n) for n in shape)
    g.dim = int(dim)
    g.dx = float(dx)
    g.inv_dx = 1.0 / float(dx)
    return g


@wp.func
def axis_offset(c: int):
    """Offset (in cells) of component c's sample points from the cell corner."""
    if c == 0:
        return wp.vec3(0.0, 0.5, 0.5)
    if c == 1:
        return wp.vec3(0.5, 0.0, 0.5)
    if c == 2:
        return wp.vec3(0.5, 0.5, 0.0)
    if c == 3:  # cell centres
        return wp.vec3(0.5, 0.5, 0.5)
    return wp.vec3(0.0, 0.0, 0.0)  # nodes


@wp.func
def unit(c: int):
    if c == 0:
        return wp.vec3i(1, 0, 0)
    if c == 1:
        return wp.vec3i(0, 1, 0)
    return wp.vec3i(0, 0, 1)


@wp.func
def face_position(g: Grid, c: int, i: int, j: int, k: int):
    o = axis_offset(c)
    p = wp.vec3((float(i) + o[0]) * g.dx, (float(j) + o[1]) * g.dx, (float(k) + o[2]) * g.dx)
    if g.dim == 2:
        p = wp.vec3(p[0], 0.5 * g.dx, p[2])
    return p


@wp.func
def _lower(q: float, n: int):
    """Lower index and weight of a linear stencil along one axis of an array of n samples."""
    if n == 1:
        return 0, float(0.0)
    i0 = wp.clamp(int(wp.floor(q)), 0, n - 2)
    return i0, wp.clamp(q - float(i0), 0.0, 1.0)


@wp.func
def sample(field: wp.array3d(dtype=float), g: Grid, c: int, p: wp.vec3):
    """Trilinear (bilinear in 2D) interpolation of a field stored at component c's points
    (0, 1, 2: u, v, w faces; 3: cell centres; 4: nodes) at position p (m)."""
    o = axis_offset(c)
    q = p * g.inv_dx - o
    i0, fx = _lower(q[0], field.shape[0])
    k0, fz = _lower(q[2], field.shape[2])
    j0 = int(0)
    fy = float(0.0)
    if g.dim == 3:
        j0, fy = _lower(q[1], field.shape[1])
    i1 = wp.min(i0 + 1, field.shape[0] - 1)
    k1 = wp.min(k0 + 1, field.shape[2] - 1)
    a = (1.0 - fx) * ((1.0 - fz) * field[i0, j0, k0] + fz * field[i0, j0, k1]) + fx * (
        (1.0 - fz) * field[i1, j0, k0] + fz * field[i1, j0, k1]
    )
    if g.dim == 2:
        return a
    j1 = wp.min(j0 + 1, field.shape[1] - 1)
    b = (1.0 - fx) * ((1.0 - fz) * field[i0, j1, k0] + fz * field[i0, j1, k1]) + fx * (
        (1.0 - fz) * field[i1, j1, k0] + fz * field[i1, j1, k1]
    )
    return (1.0 - fy) * a + fy * b


@wp.func
def sample_gradient(field: wp.array3d(dtype=float), g: Grid, c: int, p: wp.vec3):
    """Gradient (per m) of the trilinear interpolant of ``sample`` at p."""
    o = axis_offset(c)
    q = p * g.inv_dx - o
    i0, fx = _lower(q[0], field.shape[0])
    k0, fz = _lower(q[2], field.shape[2])
    j0 = int(0)
    fy = float(0.0)
    ny = 1
    if g.dim == 3:
        j0, fy = _lower(q[1], field.shape[1])
        ny = 2
    i1 = wp.min(i0 + 1, field.shape[0] - 1)
    k1 = wp.min(k0 + 1, field.shape[2] - 1)
    grad = wp.vec3(0.0)
    for dj in range(ny):
        j = wp.min(j0 + dj, field.shape[1] - 1)
        wy = 1.0
        sy = 0.0
        if g.dim == 3:
            wy = wp.where(dj == 0, 1.0 - fy, fy)
            sy = wp.where(dj == 0, -1.0, 1.0)
        f00 = field[i0, j, k0]
        f01 = field[i0, j, k1]
        f10 = field[i1, j, k0]
        f11 = field[i1, j, k1]
        gx = (1.0 - fz) * (f10 - f00) + fz * (f11 - f01)
        gz = (1.0 - fx) * (f01 - f00) + fx * (f11 - f10)
        val = (1.0 - fx) * ((1.0 - fz) * f00 + fz * f01) + fx * ((1.0 - fz) * f10 + fz * f11)
        grad += wp.vec3(wy * gx, sy * val, wy * gz)
    return grad * g.inv_dx


@wp.func
def sample_velocity(u: wp.array3d(dtype=float), v: wp.array3d(dtype=float), w: wp.array3d(dtype=float),
                    g: Grid, p: wp.vec3):  # fmt: skip
    vy = float(0.0)
    if g.dim == 3:
        vy = sample(v, g, 1, p)
    return wp.vec3(sample(u, g, 0, p), vy, sample(w, g, 2, p))


@wp.func
def cell_of(g: Grid, p: wp.vec3):
    """Integer cell (i, j, k) holding position p, clamped into the grid."""
    i = wp.clamp(int(wp.floor(p[0] * g.inv_dx)), 0, g.nx - 1)
    j = wp.clamp(int(wp.floor(p[1] * g.inv_dx)), 0, g.ny - 1)
    k = wp.clamp(int(wp.floor(p[2] * g.inv_dx)), 0, g.nz - 1)
    return wp.vec3i(i, j, k)


@wp.func
def cell_key(g: Grid, c: wp.vec3i):
    return (c[0] * g.ny + c[1]) * g.nz + c[2]
