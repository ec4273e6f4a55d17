"""The fluid particles' state on the device, and its reordering by cell.

All per-particle arrays live here so that sorting by cell (every step) permutes every
quantity that outlives a step: position, velocity, rest height z0, the particle's
original index, the density solve's pressure (the next warm start) and the frame's
pressure integral. The divergence solve's pressure is kept between steps for the output
but not permuted: that solve zeroes it after every sort. Everything else (density,
factor, accelerations, solver scratch) is recomputed from those each step.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .gather import padded

wp.set_module_options({"enable_backward": False})


@wp.kernel
def gather_state(
    order: wp.array(dtype=int),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    z0: wp.array(dtype=float),
    ident: wp.array(dtype=int),
    kappa: wp.array(dtype=float),
    pressure_sum: wp.array(dtype=float),
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
    z0_out: wp.array(dtype=float),
    ident_out: wp.array(dtype=int),
    kappa_out: wp.array(dtype=float),
    pressure_sum_out: wp.array(dtype=float),
    xp_out: wp.array(dtype=wp.vec4),
):
    i = wp.tid()
    src = order[i]
    p = x[src]
    x_out[i] = p
    xp_out[i] = padded(p)
    v_out[i] = v[src]
    z0_out[i] = z0[src]
    ident_out[i] = ident[src]
    kappa_out[i] = kappa[src]
    pressure_sum_out[i] = pressure_sum[src]


class Fluid:
    """Device arrays of ``count`` fluid particles.

    Attributes:
        x, v: position (m) and velocity (m/s), vec3 (y = 0 in 2D).
        xp: the positions of the last reorder padded to vec4, which the neighbour loops
            gather with one load each (gather.load_xyz); x and xp agree from a reorder
            to the next drift.
        z0: rest height, the initial z (m), for the wave force.
        ident: index of the particle at t = 0 (output order).
        kappa, kappa_div: pressures of the density and divergence solves, as
            kappa = rho0 p / rho^2 (m^2 s^-2); kappa is the next step's warm start.
        pressure_sum: the integral of the particle's pressure over the steps of the
            current frame (Pa s), for the frame's mean pressure.
        density: rho / rho0; factor: DFSPH factor alpha (m^2); compression:
            max(rho / rho0 - 1, 0); expansion: what the divergence solve adds back to
            its prediction, computed with the density (density.py); accel: scratch
            accelerations (m s^-2).
    """

    SORTED = ("x", "v", "z0", "ident", "kappa", "pressure_sum")
    SAVED = SORTED + ("kappa_div",)  # what a state holds (solver.state())

    def __init__(self, positions, velocities, kappa, device):
        n = len(positions)
        self.count = n
        self.device = device
        self.x = wp.array(np.asarray(positions, dtype=np.float32), dtype=wp.vec3, device=device)
        self.v = wp.array(np.asarray(velocities, dtype=np.float32), dtype=wp.vec3, device=device)
        self.z0 = wp.array(np.asarray(positions, dtype=np.float32)[:, 2].copy(), dtype=float, device=device)
        self.ident = wp.array(np.arange(n, dtype=np.int32), dtype=int, device=device)
        self.kappa = wp.array(np.asarray(kappa, dtype=np.float32), dtype=float, device=device)
        self.kappa_div = wp.zeros(n, dtype=float, device=device)
        self.pressure_sum = wp.zeros(n, dtype=float, device=device)
        self.density = wp.zeros(n, dtype=float, device=device)
        self.factor = wp.zeros(n, dtype=float, device=device)
        self.compression = wp.zeros(n, dtype=float, device=device)
        self.expansion = wp.zeros(n, dtype=float, device=device)
        self.accel = wp.zeros(n, dtype=wp.vec3, device=device)
        self.xp = wp.zeros(n, dtype=wp.vec4, device=device)
        self._scratch = {name: wp.empty_like(getattr(self, name)) for name in self.SORTED}

    def reorder(self, order: wp.array):
        """Permute the sorted quantities: particle i takes the state of particle order[i],
        and its position is padded into ``xp``.
        The permuted state is written to the second set of arrays, which then becomes the
        state (``swap``): a captured step keeps the addresses it was recorded with, so the
        solver records one graph from each set (solver.py)."""
        state = [getattr(self, name) for name in self.SORTED]
        scratch = [self._scratch[name] for name in self.SORTED]
        wp.launch(gather_state, dim=self.count, inputs=[order, *state, *scratch, self.xp], device=self.device)
        self.swap()

    def swap(self):
        """Exchange the sorted quantities with their second set of arrays."""
        for name in self.SORTED:
            current = getattr(self, name)
            setattr(self, name, self._scratch[name])
            self._scratch[name] = current
