"""Force and moment of the water on each body, from the step's pressures (``gridwaves.loads``).

The solver's pressure acceleration of fluid particle i has a boundary term (pressure.py,
Eq. 1), -sum_b V_b (kappa_i + kappa_b) grad W_ib; its reaction, m_i V_b (kappa_i + kappa_b)
grad W_ib with m_i = rho0 V0, is the force of particle i on sample b, and a body's load
is the sum over the samples inside it. kappa is the step's total, that of the density
and the divergence solves, and kappa_b its extrapolation to b from the fluid around it,
as the solves make it (Adami, Hu and Adams 2012, carried through gravity; the
divergence solve carries none, and the extrapolation is linear in kappa).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..loads import body_centres, body_labels
from .gather import list_entry, load_vec4, load_xyz
from .kernels import SphKernel, kernel_grad, kernel_w
from .neighbours import NEIGHBOUR_LOOP, NeighbourLists

wp.set_module_options({"enable_backward": False})


@wp.kernel(**NEIGHBOUR_LOOP)
def extrapolate_to_bodies(xp: wp.array(dtype=wp.vec4), lists: NeighbourLists, samples: wp.array(dtype=wp.vec4),
                          label: wp.array(dtype=wp.int32), kern: SphKernel, kappa: wp.array(dtype=float),
                          kappa_div: wp.array(dtype=float), gravity: wp.vec3, weighted: wp.array(dtype=float)):  # fmt: skip
    """weighted_b += W_bi (kappa_i + g . (x_b - x_i)) for the samples b of a body."""
    i = wp.tid()
    xi = load_xyz(xp, i)
    ki = kappa[i] + kappa_div[i]
    for k in range(lists.boundary_count[i]):
        b = list_entry(lists.boundary, k, i)
        if label[b] >= 0:
            xb = load_xyz(samples, b)
            wp.atomic_add(weighted, b, kernel_w(xi - xb, kern) * (ki + wp.dot(gravity, xb - xi)))


@wp.kernel(**NEIGHBOUR_LOOP)
def pressure_on_bodies(xp: wp.array(dtype=wp.vec4), lists: NeighbourLists, samples: wp.array(dtype=wp.vec4),
                       label: wp.array(dtype=wp.int32), kern: SphKernel, kappa: wp.array(dtype=float),
                       kappa_div: wp.array(dtype=float), weighted: wp.array(dtype=float),
                       weight: wp.array(dtype=float), mass: float, centres: wp.array(dtype=wp.vec3),
                       loads: wp.array(dtype=wp.vec3)):  # fmt: skip
    """loads[2 o] += force, loads[2 o + 1] += moment about centres[o], of particle i on body o."""
    i = wp.tid()
    xi = load_xyz(xp, i)
    ki = kappa[i] + kappa_div[i]
    for k in range(lists.boundary_count[i]):
        b = list_entry(lists.boundary, k, i)
        o = label[b]
        if o >= 0:
            kb = float(0.0)
            if weight[b] > 0.0:
                kb = wp.max(weighted[b] / weight[b], 0.0)  # walls push, never pull, as in the solves
            q = load_vec4(samples, b)
            xb = wp.vec3(q[0], q[1], q[2])
            f = (mass * q[3] * (ki + kb)) * kernel_grad(xi - xb, kern)
            wp.atomic_add(loads, 2 * o, f)
            wp.atomic_add(loads, 2 * o + 1, wp.cross(xb - centres[o], f))


class BodyLoads:
    """The boundary samples of each body and the loads on them (``SphSolver.obstacle_loads``).

    Args:
        case: the ``Case``.
        samples: the solver's ``BoundarySamples``.
        device: Warp device.
    """

    def __init__(self, case, samples, device):
        self.device = device
        self.samples = samples
        self.count = len(body_centres(case))
        self.label = wp.array(body_labels(case, samples.x.numpy()), dtype=wp.int32, device=device)
        self.centres = wp.array(body_centres(case).astype(np.float32), dtype=wp.vec3, device=device)
        self.weighted = wp.zeros(samples.x.shape[0], dtype=float, device=device)
        self.loads = wp.zeros(2 * max(self.count, 1), dtype=wp.vec3, device=device)

    def measure(self, fluid, lists, weight, kern, gravity, mass, on_device=False):
        """(bodies, 2, 3): force (N) and moment (N m) on each body, with the neighbour lists and
        the wall weights sum_f W_bf of the fluid's current positions. With ``on_device``, the
        Warp array (2 bodies,) of vec3 on the device: force and moment of body o at 2 o and
        2 o + 1, reused by the next call."""
        if self.count == 0:
            return np.zeros((0, 2, 3))
        self.weighted.zero_()
        self.loads.zero_()
        args = [fluid.xp, lists, self.samples.xv, self.label, kern, fluid.kappa, fluid.kappa_div]
        wp.launch(extrapolate_to_bodies, dim=fluid.count, inputs=[*args, gravity, self.weighted], device=self.device)
        wp.launch(pressure_on_bodies, dim=fluid.count,
                  inputs=[*args, self.weighted, weight, float(mass), self.centres, self.loads], device=self.device)  # fmt: skip
        return self.loads if on_device else self.loads.numpy().astype(float).reshape(self.count, 2, 3)
