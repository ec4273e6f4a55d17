"""What the grid solver hands to the output: fields at cell centres and gauge columns."""

from __future__ import annotations

import numpy as np
import warp as wp

from .layout import Grid, sample

wp.set_module_options({"enable_backward": False})


@wp.kernel
def sample_columns(g: Grid, phi: wp.array3d(dtype=float), xy: wp.array(dtype=wp.vec2), out: wp.array2d(dtype=float)):
    """phi along the vertical line through each point, at the cell-centre heights."""
    n, k = wp.tid()
    y = xy[n][1]
    if g.dim == 2:
        y = 0.5 * g.dx
    out[n, k] = sample(phi, g, 3, wp.vec3(xy[n][0], y, (float(k) + 0.5) * g.dx))


def cell_centre_velocity(u, v, w, dim):
    """Face velocities averaged to cell centres, each (nx, ny, nz)."""
    uc = 0.5 * (u[:-1] + u[1:])
    wc = 0.5 * (w[:, :, :-1] + w[:, :, 1:])
    vc = 0.5 * (v[:, :-1] + v[:, 1:]) if dim == 3 else np.zeros_like(uc)
    return uc, vc, wc


def water_fraction(phi, dx):
    """Smeared Heaviside of -phi: the water fraction of each cell (0 to 1)."""
    return np.clip(0.5 - phi / dx, 0.0, 1.0)
