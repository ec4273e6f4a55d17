"""Velocity extrapolation into the air, so particles near the surface and the advection
stencil read meaningful velocities.

Faces set by the projection are valid; each pass gives every invalid face with valid
neighbours (same component, 6-neighbourhood; 4 in 2D) the mean of those neighbours
and marks it valid. ``layers`` passes reach that many faces into the air.
"""

from __future__ import annotations

import warp as wp

from .layout import Grid

wp.set_module_options({"enable_backward": False})


@wp.kernel
def extrapolate_layer(g: Grid, src: wp.array3d(dtype=float), valid: wp.array3d(dtype=wp.int8),
                      dst: wp.array3d(dtype=float), valid_out: wp.array3d(dtype=wp.int8)):  # fmt: skip
    i, j, k = wp.tid()
    if valid[i, j, k] == wp.int8(1):
        dst[i, j, k] = src[i, j, k]
        valid_out[i, j, k] = wp.int8(1)
        return
    n0 = src.shape[0]
    n1 = src.shape[1]
    n2 = src.shape[2]
    s = float(0.0)
    count = int(0)
    if i > 0 and valid[i - 1, j, k] == wp.int8(1):
        s += src[i - 1, j, k]
        count += 1
    if i < n0 - 1 and valid[i + 1, j, k] == wp.int8(1):
        s += src[i + 1, j, k]
        count += 1
    if k > 0 and valid[i, j, k - 1] == wp.int8(1):
        s += src[i, j, k - 1]
        count += 1
    if k < n2 - 1 and valid[i, j, k + 1] == wp.int8(1):
        s += src[i, j, k + 1]
        count += 1
    if g.dim == 3:
        if j > 0 and valid[i, j - 1, k] == wp.int8(1):
            s += src[i, j - 1, k]
            count += 1
        if j < n1 - 1 and valid[i, j + 1, k] == wp.int8(1):
            s += src[i, j + 1, k]
            count += 1
    if count > 0:
        dst[i, j, k] = s / float(count)
        valid_out[i, j, k] = wp.int8(1)
    else:
        dst[i, j, k] = src[i, j, k]
        valid_out[i, j, k] = wp.int8(0)


@wp.kernel
def valid_where_mass(mass: wp.array3d(dtype=float), valid: wp.array3d(dtype=wp.int8)):
    i, j, k = wp.tid()
    valid[i, j, k] = wp.where(mass[i, j, k] > 0.0, wp.int8(1), wp.int8(0))


def extrapolate(grid, field, valid, scratch, valid_scratch, layers):
    """Extrapolate ``field`` in place from its ``valid`` faces by ``layers`` passes (valid is updated)."""
    src, dst, vs, vd = field, scratch, valid, valid_scratch
    for _ in range(layers):
        wp.launch(extrapolate_layer, dim=field.shape, inputs=[grid, src, vs, dst, vd], device=field.device)
        src, dst, vs, vd = dst, src, vd, vs
    if src is not field:
        wp.copy(field, src)
        wp.copy(valid, vs)
