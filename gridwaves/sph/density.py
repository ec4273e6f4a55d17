"""Density, the DFSPH factor and the predicted density of both pressure solvers.

Everything is written with volumes: a fluid particle has the lattice volume V0 and mass
rho0 V0, a boundary sample the corrected volume V_b (boundary.py), and densities are
kept as ratios rho_hat = rho / rho0 so that the rest density only enters the output.

    rho_hat_i = V0 (W(0) + sum_j W_ij) + sum_b V_b W_ib                        (1)

    alpha_i = 1 / ( |sum_j V0 grad W_ij + sum_b V_b grad W_ib|^2
                    + sum_j |V0 grad W_ij|^2 )                                 (2)

(2) is the DFSPH factor (Bender and Koschier 2017, "Divergence-free SPH for
incompressible and viscous fluids", IEEE TVCG 23(3), Eq. 9, with volumes as in
SPlisHSPlasH); it is also 1 / |a_ii| of IISPH's diagonal in the same units, so both
solvers share it. The rate of change of rho_hat from velocities v (boundaries at rest) is

    D rho_hat_i / Dt = sum_j V0 (v_i - v_j) . grad W_ij + sum_b V_b v_i . grad W_ib     (3)

``divergence_at`` evaluates (3) for any per-particle vector field; IISPH applies it to
pressure accelerations as well.
"""

from __future__ import annotations

import warp as wp

from .boundary import BoundarySamples
from .integration import CLOCK_CORRECTION, CLOCK_DT
from .kernels import SphKernel, kernel_grad, kernel_w
from .neighbours import NeighbourLists

wp.set_module_options({"enable_backward": False})

FACTOR_EPSILON = 1.0e-6  # relative to the factor's lattice value: below it a particle has no neighbours


@wp.func
def divergence_at(
    i: int,
    lists: NeighbourLists,
    x: wp.array(dtype=wp.vec3),
    field: wp.array(dtype=wp.vec3),
    fluid_volume: float,
    boundary: BoundarySamples,
    kern: SphKernel,
):
    """Eq. (3) for ``field`` at particle i (s^-1 for velocities)."""
    xi = x[i]
    fi = field[i]
    fluid = float(0.0)
    for k in range(lists.fluid_count[i]):
        j = lists.fluid[k, i]
        fluid += wp.dot(fi - field[j], kernel_grad(xi - x[j], kern))
    total = fluid_volume * fluid
    for k in range(lists.boundary_count[i]):
        b = lists.boundary[k, i]
        total += boundary.volume[b] * wp.dot(fi, kernel_grad(xi - boundary.x[b], kern))
    return total


@wp.kernel
def compute_density(
    x: wp.array(dtype=wp.vec3),
    lists: NeighbourLists,
    fluid_volume: float,
    boundary: BoundarySamples,
    kern: SphKernel,
    factor_floor: float,
    density: wp.array(dtype=float),
    factor: wp.array(dtype=float),
    compression: wp.array(dtype=float),
):
    """Eqs. (1) and (2); ``compression`` = max(rho_hat - 1, 0), whose mean is the
    density error of the state."""
    i = wp.tid()
    xi = x[i]
    w_fluid = kernel_w(wp.vec3(0.0), kern)
    grad_sum = wp.vec3(0.0)
    grad_sq = float(0.0)
    for k in range(lists.fluid_count[i]):
        r = xi - x[lists.fluid[k, i]]
        w_fluid += kernel_w(r, kern)
        g = fluid_volume * kernel_grad(r, kern)
        grad_sum += g
        grad_sq += wp.dot(g, g)
    rho = fluid_volume * w_fluid
    for k in range(lists.boundary_count[i]):
        b = lists.boundary[k, i]
        r = xi - boundary.x[b]
        vb = boundary.volume[b]
        rho += vb * kernel_w(r, kern)
        grad_sum += vb * kernel_grad(r, kern)
    denom = wp.dot(grad_sum, grad_sum) + grad_sq
    alpha = float(0.0)
    if denom > factor_floor:
        alpha = 1.0 / denom
    density[i] = rho
    factor[i] = alpha
    compression[i] = wp.max(rho - 1.0, 0.0)


@wp.kernel
def predict_source(
    x: wp.array(dtype=wp.vec3),
    lists: NeighbourLists,
    fluid_volume: float,
    boundary: BoundarySamples,
    kern: SphKernel,
    v: wp.array(dtype=wp.vec3),
    density: wp.array(dtype=float),
    clock: wp.array(dtype=float),
    density_weight: float,
    min_neighbours: int,
    source: wp.array(dtype=float),
):
    """The compression the velocities v alone would cause over one step dt, the source
    term of the pressure solves (Bender and Koschier 2017, Eqs. 8 and 12):

        w = 1 (constant density):   s_i = c (rho_hat_i - 1) + dt D rho_hat_i / Dt
        w = 0 (divergence-free):    s_i = max(dt D rho_hat_i / Dt, 0)

    c = ``clock[CLOCK_CORRECTION]`` is 1 for a full step and dt / dt_full for a step the
    driver shortened to land on an output time: removing the existing compression within
    a step of a few microseconds would take velocities of metres per second.

    In the divergence solve particles with fewer than ``min_neighbours`` neighbours get
    s_i = 0, as in SPlisHSPlasH: at a free surface the deficient neighbourhood shows a
    spurious divergence.
    """
    i = wp.tid()
    s = clock[CLOCK_DT] * divergence_at(i, lists, x, v, fluid_volume, boundary, kern)
    if density_weight > 0.0:
        s += density_weight * clock[CLOCK_CORRECTION] * (density[i] - 1.0)
    else:
        s = wp.max(s, 0.0)
    if lists.fluid_count[i] + lists.boundary_count[i] < min_neighbours:
        s = 0.0
    source[i] = s
