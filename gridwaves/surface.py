"""Free-surface elevation from a signed indicator field, the same for both backends.

Each backend hands over an indicator sampled at the cell centres of the case's grid:
negative in water, positive in air, crossing zero at the free surface (the grid
backend's level set; the SPH backend's 0.5 - colour field). Along each vertical
column this module finds every crossing of the surface and reports

- ``eta``: height of the highest crossing above the still-water level (m), NaN where
  the column is dry;
- ``h``: water column height, highest crossing minus bed elevation (m), 0 where dry;
- ``crossings``: how many times the column crosses the surface: 1 for an ordinary
  surface, 3 or more under an overturning crest (water, air tube, lip, air) or a drop.

Cells inside solids are skipped: the bed and blocks are not free surfaces.
"""

from __future__ import annotations

import numpy as np


def surface_from_indicator(indicator, z_centres, solid, bed, level):
    """Surface quantities of every column.

    Args:
        indicator: (..., nz) array, negative in water; the last axis is z.
        z_centres: (nz,) cell-centre heights (m).
        solid: boolean array like ``indicator``, True inside solids; or None.
        bed: bed elevation (m) per column, broadcastable to ``indicator.shape[:-1]``.
        level: still-water level (m).

    Returns:
        (eta, h, crossings) with the column shape ``indicator.shape[:-1]``.
    """
    phi = np.asarray(indicator, dtype=np.float64)
    z = np.asarray(z_centres, dtype=np.float64)
    wet = phi < 0.0
    if solid is not None:
        # A solid cell takes the phase of the fluid cell above it, so that the bed
        # never counts as a crossing and a block's top does not either.
        solid = np.asarray(solid, dtype=bool)
        wet = wet.copy()
        for k in range(phi.shape[-1] - 2, -1, -1):
            wet[..., k] = np.where(solid[..., k], wet[..., k + 1], wet[..., k])
    change = wet[..., 1:] != wet[..., :-1]
    crossings = np.count_nonzero(change, axis=-1).astype(np.int16)

    # highest crossing: last k where the phase changes between k and k + 1
    nz = phi.shape[-1]
    idx = np.where(change, np.arange(nz - 1), -1).max(axis=-1)
    has = idx >= 0
    k = np.clip(idx, 0, nz - 2)
    p0 = np.take_along_axis(phi, k[..., None], axis=-1)[..., 0]
    p1 = np.take_along_axis(phi, (k + 1)[..., None], axis=-1)[..., 0]
    denom = p0 - p1
    frac = np.where(np.abs(denom) > 1e-30, p0 / np.where(denom == 0, 1.0, denom), 0.5)
    dz = z[1] - z[0] if nz > 1 else 0.0
    top = z[k] + np.clip(frac, 0.0, 1.0) * dz
    full = wet[..., -1]  # water up to the top cell
    top = np.where(full, z[-1] + 0.5 * dz, top)
    wet_column = has | full
    bed = np.broadcast_to(np.asarray(bed, dtype=np.float64), top.shape)
    eta = np.where(wet_column, top - level, np.nan)
    h = np.where(wet_column, np.maximum(top - bed, 0.0), 0.0)
    return eta.astype(np.float32), h.astype(np.float32), crossings
