"""A solver's fields over the box's whole height, from the lower part of it that the solver stores.

A solver may store only the cells up to some height (the grid solver stores the water's
reach: gridwaves/grid/extent.py); above it is air. Readers that sample by position (the
surface's columns, the probes) take the stored part as it is; the fields written to a file
or meshed cover the box, so the simulation extends them upwards, each cell above the
stored part a copy of the stored part's top cell (air: the indicator's clamp, NaN
velocity and pressure, the faces' values there).
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})


def extend(values, size):
    """``values`` extended along its last axis to ``size`` entries (NumPy)."""
    extra = size - values.shape[-1]
    if extra <= 0:
        return values
    return np.concatenate([values, np.repeat(values[..., -1:], extra, axis=-1)], axis=-1)


@wp.kernel
def extend_columns(src: wp.array3d(dtype=float), dst: wp.array3d(dtype=float)):
    i, j, k = wp.tid()
    dst[i, j, k] = src[i, j, wp.min(k, src.shape[2] - 1)]


class BoxFields:
    """Device buffers of the box's height for fields stored lower, reused from call to call."""

    def __init__(self):
        self._buffers = {}

    def extend(self, name, field, size):
        """``field`` (a Warp array) extended to ``size`` along its last axis, on its device: the
        field itself when it already has that size, else a buffer of ``name`` (overwritten by
        the next call with that name)."""
        if field.shape[2] >= size:
            return field
        shape = (field.shape[0], field.shape[1], size)
        out = self._buffers.get(name)
        if out is None or out.shape != shape or out.device != field.device:
            out = self._buffers[name] = wp.zeros(shape, dtype=float, device=field.device)
        wp.launch(extend_columns, dim=shape, inputs=[field, out], device=field.device)
        return out
