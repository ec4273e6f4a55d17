"""Grid output: SPH estimates at the cell centres of the case's grid (or any points).

At a point p, over the fluid particles j within the support R:

    c(p) = sum_j V0 W(p - x_j)                          colour field, 1 in the bulk
    u(p) = sum_j V0 v_j W(p - x_j) / c(p)               Shepard-normalised velocity
    q(p) = sum_j V0 p_j W(p - x_j) / c(p)               Shepard-normalised pressure

The free-surface indicator is 0.5 - c(p): negative in water, positive in air, zero where
the kernel is half covered by fluid, which is at a flat surface (gridwaves.surface
then finds the crossings). The boundary samples are left out of c on purpose, so that
air above a dry bed reads as air. Where c < 1/2 the point is air: velocity is NaN,
pressure 0 (gauge); inside solids both are NaN. Particle pressures are
p_j = (kappa_j + kappa_div_j) rho_j^2 / rho0 (pressure.py), averaged over the steps of the
frame, weighted by their lengths: a step's pressure alternates with its length, so the
last step's alone depends on how the steps fell (docs/sph_solver.md, "Still water").
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..body_force import CLOCK_DT
from .kernels import SphKernel, kernel_w
from .neighbours import CellGrid, cell_of, row_range, search_rows

wp.set_module_options({"enable_backward": False})


@wp.func
def sample_at(
    p: wp.vec3,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_pressure: wp.array(dtype=float),
    grid: CellGrid,
    fluid_volume: float,
    kern: SphKernel,
):
    """(colour, Shepard velocity, Shepard pressure) at p; the last two are zero where c = 0."""
    c = cell_of(grid, p)
    r2 = kern.radius * kern.radius
    colour = float(0.0)
    vel = wp.vec3(0.0)
    pres = float(0.0)
    for row in range(search_rows(grid)):
        first, last = row_range(grid, c, row)
        for j in range(first, last):
            d = p - x[j]
            if wp.dot(d, d) < r2:
                w = kernel_w(d, kern)
                colour += w
                vel += w * v[j]
                pres += w * particle_pressure[j]
    if colour > 0.0:
        vel = vel / colour
        pres = pres / colour
    return fluid_volume * colour, vel, pres


@wp.func
def pressure_of(i: int, density: wp.array(dtype=float), kappa: wp.array(dtype=float),
                kappa_div: wp.array(dtype=float), rest_density: float):  # fmt: skip
    """p = rho0 (kappa + kappa_div) (rho / rho0)^2 (Pa) of particle i, from its last step."""
    r = density[i]
    return rest_density * (kappa[i] + kappa_div[i]) * r * r


@wp.kernel
def accumulate_pressure(
    density: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
    kappa_div: wp.array(dtype=float),
    rest_density: float,
    clock: wp.array(dtype=float),
    pressure_sum: wp.array(dtype=float),
):
    """pressure_sum += dt p: the frame's pressure integral, once per step."""
    i = wp.tid()
    pressure_sum[i] = pressure_sum[i] + clock[CLOCK_DT] * pressure_of(i, density, kappa, kappa_div, rest_density)


@wp.kernel
def particle_pressures(
    density: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
    kappa_div: wp.array(dtype=float),
    rest_density: float,
    pressure_sum: wp.array(dtype=float),
    elapsed: float,
    out: wp.array(dtype=float),
):
    """The mean pressure over the frame's ``elapsed`` seconds of steps (Pa); before the
    frame's first step, the pressure of the last one."""
    i = wp.tid()
    if elapsed > 0.0:
        out[i] = pressure_sum[i] / elapsed
    else:
        out[i] = pressure_of(i, density, kappa, kappa_div, rest_density)


@wp.kernel
def sample_cells(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_pressure: wp.array(dtype=float),
    grid: CellGrid,
    fluid_volume: float,
    kern: SphKernel,
    cell_size: float,
    plane: wp.vec3,
    colour: wp.array3d(dtype=float),
    velocity: wp.array3d(dtype=wp.vec3),
    pressure: wp.array3d(dtype=float),
):
    """At the cell centres ((i + 1/2) h, (j + 1/2) h, (k + 1/2) h); ``plane`` = (1, 0, 1)
    puts 2D centres on y = 0."""
    i, j, k = wp.tid()
    p = wp.cw_mul(wp.vec3(float(i) + 0.5, float(j) + 0.5, float(k) + 0.5), plane) * cell_size
    c, u, q = sample_at(p, x, v, particle_pressure, grid, fluid_volume, kern)
    colour[i, j, k] = c
    velocity[i, j, k] = u
    pressure[i, j, k] = q


@wp.kernel
def sample_points(
    points: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_pressure: wp.array(dtype=float),
    grid: CellGrid,
    fluid_volume: float,
    kern: SphKernel,
    indicator: wp.array(dtype=float),
):
    """0.5 - colour at the points: the free-surface indicator, negative in water."""
    i = wp.tid()
    c, u, q = sample_at(points[i], x, v, particle_pressure, grid, fluid_volume, kern)
    indicator[i] = 0.5 - c


@wp.kernel
def water_components(colour: wp.array3d(dtype=float), velocity: wp.array3d(dtype=wp.vec3),
                     pressure: wp.array3d(dtype=float), solid: wp.array3d(dtype=wp.int8), u: wp.array3d(dtype=float),
                     v: wp.array3d(dtype=float), w: wp.array3d(dtype=float), p: wp.array3d(dtype=float)):  # fmt: skip
    """``GridSampler.fields``' masks on the device: velocity NaN in air and solids, pressure 0 in air and NaN in solids."""
    i, j, k = wp.tid()
    c = velocity[i, j, k]
    q = pressure[i, j, k]
    if colour[i, j, k] < 0.5:
        c = wp.vec3(wp.nan, wp.nan, wp.nan)
        q = 0.0
    if solid[i, j, k] != wp.int8(0):
        c = wp.vec3(wp.nan, wp.nan, wp.nan)
        q = wp.nan
    u[i, j, k] = c[0]
    v[i, j, k] = c[1]
    w[i, j, k] = c[2]
    p[i, j, k] = q


class GridSampler:
    """SPH fields at the case's cell centres.

    Args:
        case: the ``Case``.
        solid: (nx, ny, nz) bool, True inside solids.
        device: Warp device.
    """

    def __init__(self, case, solid, device):
        dom = case.spec.domain
        self.device = device
        self.shape = dom.shape
        self.cell_size = dom.cell_size
        self.nz = self.shape[2]
        self.plane = wp.vec3(1.0, 0.0 if dom.dimensions == 2 else 1.0, 1.0)
        self.solid = solid
        self.colour = wp.zeros(self.shape, dtype=float, device=device)
        self.velocity = wp.zeros(self.shape, dtype=wp.vec3, device=device)
        self.pressure = wp.zeros(self.shape, dtype=float, device=device)
        self._masked = None  # device_fields' (u, v, w, p), allocated on first use
        self._columns = None  # column_indicator's (points as bytes, points, indicator) of the last call

    def fields(self, x, v, particle_pressure, grid, fluid_volume, kern):
        """(colour, velocity (nx, ny, nz, 3), pressure) at the cell centres as NumPy arrays,
        with air and solids masked as the module docstring says."""
        self._sample(x, v, particle_pressure, grid, fluid_volume, kern)
        colour = self.colour.numpy()
        velocity = self.velocity.numpy()
        pressure = self.pressure.numpy()
        air = colour < 0.5
        velocity[air | self.solid] = np.nan
        pressure[air] = 0.0
        pressure[self.solid] = np.nan
        return colour, velocity, pressure

    def device_fields(self, x, v, particle_pressure, grid, fluid_volume, kern):
        """(u, v, w, pressure) at the cell centres, masked as ``fields``, as Warp arrays on the
        device (reused by the next call)."""
        if self._masked is None:
            self._masked = [wp.zeros(self.shape, dtype=float, device=self.device) for _ in range(4)]
            self._solid = wp.array(self.solid.astype(np.int8), dtype=wp.int8, device=self.device)
        self._sample(x, v, particle_pressure, grid, fluid_volume, kern)
        wp.launch(water_components, dim=self.shape,
                  inputs=[self.colour, self.velocity, self.pressure, self._solid, *self._masked], device=self.device)  # fmt: skip
        return tuple(self._masked)

    def _sample(self, x, v, particle_pressure, grid, fluid_volume, kern):
        wp.launch(
            sample_cells,
            dim=self.shape,
            inputs=[x, v, particle_pressure, grid, float(fluid_volume), kern, float(self.cell_size), self.plane,
                    self.colour, self.velocity, self.pressure],  # fmt: skip
            device=self.device,
        )

    def column_indicator(self, xy, x, v, particle_pressure, grid, fluid_volume, kern, on_device=False):
        """0.5 - colour along the vertical lines through the points xy (n, 2): (n, nz), NumPy
        or (with ``on_device``) a Warp array on the device, reused by the next call."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self._columns is None or self._columns[0] != xy.tobytes():  # the gauges: the same points every step
            z = (np.arange(self.nz) + 0.5) * self.cell_size
            y = xy[:, 1] if self.plane[1] else np.zeros(len(xy))
            pts = np.stack(np.broadcast_arrays(xy[:, :1], y[:, None], z[None, :]), axis=-1).reshape(-1, 3)
            points = wp.array(pts.astype(np.float32), dtype=wp.vec3, device=self.device)
            self._columns = (xy.tobytes(), points, wp.zeros(len(pts), dtype=float, device=self.device))
        _, points, indicator = self._columns
        wp.launch(sample_points, dim=len(points),
                  inputs=[points, x, v, particle_pressure, grid, float(fluid_volume), kern, indicator],
                  device=self.device)  # fmt: skip
        indicator = indicator.reshape((len(xy), self.nz))
        return indicator if on_device else indicator.numpy().copy()
