"""Velocity extrapolation into the air, so particles near the surface and the advection
stencil read meaningful velocities.

Faces set by the projection are valid; each pass gives every invalid face with valid
neighbours (same component, 6-neighbourhood; 4 in 2D) the mean of those neighbours
and marks it valid. ``layers`` passes reach that many faces into the air.

The passes run over the active tiles only (tiles.py): deep below the surface every face
is valid and stays as it is, and far above it no face is within ``layers`` of a valid
one. A face outside the active tiles is never written, so a pass reads such a
neighbour from the field as it came in.
"""

from __future__ import annotations

import warp as wp

from .layout import Grid
from .tiles import Tiling, tile_cell, tile_index

wp.set_module_options({"enable_backward": False})

LAYERS = 4  # the solver's passes: how many faces into the air the velocity reaches


@wp.func
def neighbour(t: Tiling, flags: wp.array(dtype=wp.int32), src: wp.array3d(dtype=float),
              valid: wp.array3d(dtype=wp.int8), field: wp.array3d(dtype=float),
              field_valid: wp.array3d(dtype=wp.int8), i: int, j: int, k: int):  # fmt: skip
    """(valid, value) of a neighbouring face: this pass's input inside the active tiles,
    the untouched field outside them."""
    if flags[tile_index(t, i, j, k)] == 1:
        return valid[i, j, k] == wp.int8(1), src[i, j, k]
    return field_valid[i, j, k] == wp.int8(1), field[i, j, k]


@wp.func
def extrapolate_face(g: Grid, t: Tiling, flags: wp.array(dtype=wp.int32), src: wp.array3d(dtype=float),
                     valid: wp.array3d(dtype=wp.int8), field: wp.array3d(dtype=float),
                     field_valid: wp.array3d(dtype=wp.int8), dst: wp.array3d(dtype=float),
                     valid_out: wp.array3d(dtype=wp.int8), i: int, j: int, k: int):  # fmt: skip
    if valid[i, j, k] == wp.int8(1):
        dst[i, j, k] = src[i, j, k]
        valid_out[i, j, k] = wp.int8(1)
        return
    n = wp.vec3i(src.shape[0], src.shape[1], src.shape[2])
    s = float(0.0)
    count = int(0)
    for axis in range(3):
        if axis == 1 and g.dim == 2:
            continue
        for side in range(2):
            nb = wp.vec3i(i, j, k)
            nb[axis] = nb[axis] + 2 * side - 1
            if nb[axis] >= 0 and nb[axis] < n[axis]:
                ok, value = neighbour(t, flags, src, valid, field, field_valid, nb[0], nb[1], nb[2])
                if ok:
                    s += value
                    count += 1
    if count > 0:
        dst[i, j, k] = s / float(count)
        valid_out[i, j, k] = wp.int8(1)
    else:
        dst[i, j, k] = src[i, j, k]
        valid_out[i, j, k] = wp.int8(0)


@wp.kernel
def extrapolate_layer(g: Grid, t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
                      flags: wp.array(dtype=wp.int32), c: int, src: wp.array3d(dtype=float),
                      valid: wp.array3d(dtype=wp.int8), field: wp.array3d(dtype=float),
                      field_valid: wp.array3d(dtype=wp.int8), dst: wp.array3d(dtype=float),
                      valid_out: wp.array3d(dtype=wp.int8)):  # fmt: skip
    """One pass over the faces of component c in the active tiles (the cell's low face, and
    on the box's high side its high face too)."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok:
        return
    extrapolate_face(g, t, flags, src, valid, field, field_valid, dst, valid_out, i, j, k)
    top = wp.vec3i(t.nx - 1, t.ny - 1, t.nz - 1)
    if c < 3 and wp.vec3i(i, j, k)[c] == top[c]:
        hi = wp.vec3i(i, j, k)
        hi[c] = hi[c] + 1
        extrapolate_face(g, t, flags, src, valid, field, field_valid, dst, valid_out, hi[0], hi[1], hi[2])


@wp.kernel
def valid_where_mass(mass: wp.array3d(dtype=float), valid: wp.array3d(dtype=wp.int8)):
    i, j, k = wp.tid()
    valid[i, j, k] = wp.where(mass[i, j, k] > 0.0, wp.int8(1), wp.int8(0))


def extrapolate(grid, c, field, valid, scratch, valid_scratch, layers, tiles):
    """Extrapolate component ``c``'s ``field`` in place from its ``valid`` faces by ``layers``
    passes over the active ``tiles`` (valid is updated). ``layers`` is even, so that the last
    pass writes ``field``: ``scratch`` holds nothing outside the active tiles."""
    if layers % 2:
        raise ValueError(f"extrapolation layers must be even, not {layers}")
    src, dst, vs, vd = field, scratch, valid, valid_scratch
    for _ in range(layers):
        wp.launch(extrapolate_layer, dim=tiles.cells(),
                  inputs=[grid, tiles.tiling, tiles.list, tiles.count, tiles.flags, c, src, vs, field, valid, dst, vd],
                  device=field.device)  # fmt: skip
        src, dst, vs, vd = dst, src, vd, vs
