"""Free-surface elevation from a signed indicator field, the same for both backends.

Each backend hands over an indicator sampled at the cell centres of the case's grid:
negative in water, positive in air, crossing zero at the free surface (the grid
backend's level set; the SPH backend's 0.5 - colour field). Along each vertical
column a Warp kernel finds every crossing of the surface and reports

- ``eta``: height of the highest crossing above the still-water level (m), NaN where
  the column is dry;
- ``h``: water column height, highest crossing minus bed elevation (m), 0 where dry;
- ``crossings``: how many times the column crosses the surface: 1 for an ordinary
  surface, 3 or more under an overturning crest (water, air tube, lip, air) or a drop.

Cells inside solids take the phase of the cell above them, so the bed and the top of
a block never count as a free surface. The crossing height is interpolated linearly
between the two cell centres where the indicator changes sign.
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def column_surface(
    phi: wp.array3d(dtype=float),
    solid: wp.array3d(dtype=wp.int8),
    bed: wp.array2d(dtype=float),
    z_first: float,
    dz: float,
    level: float,
    eta: wp.array2d(dtype=float),
    h: wp.array2d(dtype=float),
    crossings: wp.array2d(dtype=wp.int32),
):
    i, j = wp.tid()
    nz = phi.shape[2]
    top = nz - 1
    above = phi[i, j, top] < 0.0 and solid[i, j, top] == wp.int8(0)
    surface = float(0.0)
    found = above  # water up to the top cell: the surface is the domain top
    if above:
        surface = z_first + (float(top) + 0.5) * dz
    count = int(0)
    for n in range(1, nz):
        k = top - n
        wet = phi[i, j, k] < 0.0
        if solid[i, j, k] == wp.int8(1):
            wet = above
        if wet != above:
            count += 1
            if not found:
                p0 = phi[i, j, k]
                p1 = phi[i, j, k + 1]
                frac = float(0.5)
                if p0 != p1:
                    frac = wp.clamp(p0 / (p0 - p1), 0.0, 1.0)
                surface = z_first + (float(k) + frac) * dz
                found = True
        above = wet
    crossings[i, j] = count
    if found:
        eta[i, j] = surface - level
        h[i, j] = wp.max(surface - bed[i, j], 0.0)
    else:
        eta[i, j] = wp.nan
        h[i, j] = 0.0


class Surface:
    """Computes eta, h and crossings of the case's grid, and at the gauges, on a device.

    Args:
        case: the Case.
        device: Warp device holding the indicator (a NumPy indicator is copied there).
    """

    def __init__(self, case, device="cpu"):
        from .device import init_warp
        from .geometry import bed_elevation_map, solid_distance

        init_warp()  # quiet module-load messages: scripts and child processes start here too
        dom = case.spec.domain
        nx, ny, nz = dom.shape
        self.cell = dom.cell_size
        self.level = case.spec.water.level
        self.device = wp.get_device(device)
        self.z = (np.arange(nz) + 0.5) * self.cell
        xs = (np.arange(nx) + 0.5) * self.cell
        ys = (np.arange(ny) + 0.5) * self.cell if dom.dimensions == 3 else np.zeros(1)
        X, Y, Z = np.meshgrid(xs, ys, self.z, indexing="ij")
        solid = (solid_distance(case, X, Y, Z) < 0).astype(np.int8)
        bed = bed_elevation_map(case, xs, ys).T.astype(np.float32)
        self._solid = wp.array(solid, dtype=wp.int8, device=self.device)
        self._bed = wp.array(np.ascontiguousarray(bed), dtype=float, device=self.device)
        self._out = self._outputs((nx, ny))
        gauges = case.spec.output.gauges
        self.gauge_xy = np.array([[g[0], g[1] if len(g) > 1 else 0.0] for g in gauges], dtype=float).reshape(-1, 2)
        n = len(gauges)
        gz = np.broadcast_to(self.z, (n, nz))
        gsolid = solid_distance(case, self.gauge_xy[:, :1], self.gauge_xy[:, 1:], gz) < 0
        self._gauge_solid = wp.array(gsolid.reshape(n, 1, nz).astype(np.int8), dtype=wp.int8, device=self.device)
        gbed = case.spec.bed.elevation(self.gauge_xy[:, 0]).reshape(n, 1).astype(np.float32)
        self._gauge_bed = wp.array(gbed, dtype=float, device=self.device)
        self._gauge_out = self._outputs((n, 1))

    def _outputs(self, shape):
        return (wp.zeros(shape, dtype=float, device=self.device), wp.zeros(shape, dtype=float, device=self.device),
                wp.zeros(shape, dtype=wp.int32, device=self.device))  # fmt: skip

    def _run(self, phi, solid, bed, out, on_device=False):
        if not isinstance(phi, wp.array):
            phi = wp.array(np.ascontiguousarray(phi, dtype=np.float32), dtype=float, device=self.device)
        eta, h, crossings = out
        wp.launch(column_surface, dim=eta.shape,
                  inputs=[phi, solid, bed, 0.5 * self.cell, self.cell, self.level, eta, h, crossings],
                  device=self.device)  # fmt: skip
        if on_device:
            return eta, h, crossings
        # copies: on the CPU device .numpy() is a view of buffers reused for the next call
        return eta.numpy().copy(), h.numpy().copy(), crossings.numpy().astype(np.int16)

    def fields(self, indicator, on_device=False):
        """(eta, h, crossings) per column, (nx, ny) NumPy arrays, from an (nx, ny, nz) indicator;
        with ``on_device``, Warp arrays on the device, reused by the next call."""
        return self._run(indicator, self._solid, self._bed, self._out, on_device)

    def gauges(self, columns, on_device=False):
        """eta at the gauges from their (n, nz) indicator columns (NumPy, or a Warp array on
        the device); with ``on_device``, as a Warp array (n,) there, reused by the next call."""
        n = len(self.gauge_xy)
        if isinstance(columns, wp.array):
            cols = columns.reshape((n, 1, columns.shape[1]))
        else:
            cols = np.asarray(columns, dtype=np.float32).reshape(n, 1, -1)
        eta = self._run(cols, self._gauge_solid, self._gauge_bed, self._gauge_out, on_device)[0]
        return eta.reshape((n,)) if on_device else eta[:, 0]
