"""What the grid solver hands to the output: fields at cell centres, gauge columns, sums.

Everything is computed on the solver's device; only the finished arrays are copied
to the host, once per frame.
"""

from __future__ import annotations

import warp as wp

from .layout import Grid, sample
from .tiles import Tiling, tile_cell

wp.set_module_options({"enable_backward": False})


@wp.kernel
def sample_columns(g: Grid, phi: wp.array3d(dtype=float), xy: wp.array(dtype=wp.vec2), out: wp.array2d(dtype=float)):
    """phi along the vertical line through each point, at the cell-centre heights."""
    n, k = wp.tid()
    y = xy[n][1]
    if g.dim == 2:
        y = 0.5 * g.dx
    out[n, k] = sample(phi, g, 3, wp.vec3(xy[n][0], y, (float(k) + 0.5) * g.dx))


@wp.func
def centre_velocity(g: Grid, u: wp.array3d(dtype=float), v: wp.array3d(dtype=float), w: wp.array3d(dtype=float),
                    i: int, j: int, k: int):  # fmt: skip
    vy = float(0.0)
    if g.dim == 3:
        vy = 0.5 * (v[i, j, k] + v[i, j + 1, k])
    return wp.vec3(0.5 * (u[i, j, k] + u[i + 1, j, k]), vy, 0.5 * (w[i, j, k] + w[i, j, k + 1]))


@wp.kernel
def water_velocity(g: Grid, u: wp.array3d(dtype=float), v: wp.array3d(dtype=float), w: wp.array3d(dtype=float),
                   phi: wp.array3d(dtype=float), solid: wp.array3d(dtype=wp.int8), uc: wp.array3d(dtype=float),
                   vc: wp.array3d(dtype=float), wc: wp.array3d(dtype=float)):  # fmt: skip
    """Face velocities averaged to the centres of water cells; NaN in air and solids."""
    i, j, k = wp.tid()
    if phi[i, j, k] >= 0.0 or solid[i, j, k] == wp.int8(1):
        uc[i, j, k] = wp.nan
        vc[i, j, k] = wp.nan
        wc[i, j, k] = wp.nan
        return
    c = centre_velocity(g, u, v, w, i, j, k)
    uc[i, j, k] = c[0]
    vc[i, j, k] = c[1]
    wc[i, j, k] = c[2]


@wp.kernel
def water_pressure(active: wp.array3d(dtype=wp.int8), source: wp.array3d(dtype=float), factor: float,
                   divisor: float, out: wp.array3d(dtype=float)):  # fmt: skip
    """source factor / divisor in the cells the pressure solve takes for water; NaN elsewhere."""
    i, j, k = wp.tid()
    out[i, j, k] = wp.where(active[i, j, k] == wp.int8(1), source[i, j, k] * factor / divisor, wp.nan)


@wp.kernel
def water_integrands(g: Grid, t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
                     u: wp.array3d(dtype=float), v: wp.array3d(dtype=float), w: wp.array3d(dtype=float),
                     phi: wp.array3d(dtype=float), solid: wp.array3d(dtype=wp.int8), fraction: wp.array3d(dtype=float),
                     speed2: wp.array3d(dtype=float)):  # fmt: skip
    """Per cell: the water fraction, a smeared Heaviside clamp(1/2 - phi/dx, 0, 1) (0 in
    solids), and that fraction times |u|^2, for the volume and kinetic-energy sums. Over
    the wet tiles only; the caller zeroes both arrays: every other cell is air."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok:
        return
    f = wp.clamp(0.5 - phi[i, j, k] * g.inv_dx, 0.0, 1.0)
    if solid[i, j, k] == wp.int8(1):
        f = 0.0
    fraction[i, j, k] = f
    c = centre_velocity(g, u, v, w, i, j, k)
    speed2[i, j, k] = f * wp.dot(c, c)
