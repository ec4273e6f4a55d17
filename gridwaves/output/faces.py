"""Velocities on the faces of the grid's cells (the MAC, or Arakawa C, layout).

A face normal to axis a lies between cells i - 1 and i along a; there are n + 1 of them
along a, the first and last on the walls. ``mask_dry_faces`` leaves the faces with
water on at least one side (a wall face beside the water keeps its zero normal
velocity). A solver without faces of its own (SPH) gives its cell-centre velocity
interpolated to the faces: the mean of the two centres beside a face where both are
defined, else the one that is.
"""

from __future__ import annotations

import numpy as np


def _pad(a, axis, value):
    width = [(0, 0)] * a.ndim
    width[axis] = (1, 1)
    return np.pad(a, width, constant_values=value)


def _sides(a, axis):
    """The cells before and after each face along ``axis``: two arrays of the faces' shape."""
    p = _pad(a, axis, np.nan if a.dtype.kind == "f" else False)
    n = p.shape[axis]
    return np.take(p, range(n - 1), axis=axis), np.take(p, range(1, n), axis=axis)


def faces_from_centres(centre, axis):
    """A cell-centre component (nx, ny, nz), NaN where undefined, at the faces normal to ``axis``."""
    before, after = _sides(np.asarray(centre, dtype=np.float32), axis)
    with np.errstate(invalid="ignore"):
        both = 0.5 * (before + after)
    return np.where(np.isnan(before), after, np.where(np.isnan(after), before, both)).astype(np.float32)


def mask_dry_faces(face, water, axis):
    """``face`` (faces normal to ``axis``) with NaN where neither cell beside it is water (``water``: bool cells)."""
    before, after = _sides(np.asarray(water, dtype=bool), axis)
    return np.where(before | after, face, np.nan).astype(np.float32)
