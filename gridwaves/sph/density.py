"""Density, the DFSPH factor and the rate of change of density that both pressure solvers predict.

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

``divergence_at`` evaluates (3) for any per-particle vector field. The pressure solves
(pressure.py) apply it to the velocities v + dt a(kappa) that trial pressures kappa leave.
The divergence-free solve removes compression only: its source is max(s_i, 0) with
s_i = dt D rho_hat_i / Dt of the velocities before the solve, so it adds back

    expansion_i = max(-s_i, 0) = max(s_i, 0) - s_i                             (4)

to the compression it predicts from v + dt a(kappa).
"""

from __future__ import annotations

import warp as wp

from .boundary import BoundarySamples
from .gather import list_entry, load_vec4, load_xyz
from ..body_force import CLOCK_DT
from .kernels import SphKernel, kernel_grad, kernel_w
from .neighbours import NEIGHBOUR_LOOP, NeighbourLists

wp.set_module_options({"enable_backward": False})

FACTOR_EPSILON = 1.0e-6  # relative to the factor's lattice value: below it a particle has no neighbours


@wp.func
def divergence_at(
    i: int,
    lists: NeighbourLists,
    xp: wp.array(dtype=wp.vec4),
    field: wp.array(dtype=wp.vec4),
    fluid_volume: float,
    boundary: BoundarySamples,
    kern: SphKernel,
):
    """Eq. (3) for ``field`` at particle i (s^-1 for velocities); ``xp`` the padded
    positions, ``field`` padded to vec4 too."""
    xi = load_xyz(xp, i)
    fi = load_xyz(field, i)
    fluid = float(0.0)
    n = lists.fluid_count[i]
    k = int(0)
    while k + 1 < n:  # two neighbours a turn, as in pressure.py
        j0 = list_entry(lists.fluid, k, i)
        j1 = list_entry(lists.fluid, k + 1, i)
        fluid += wp.dot(fi - load_xyz(field, j0), kernel_grad(xi - load_xyz(xp, j0), kern))
        fluid += wp.dot(fi - load_xyz(field, j1), kernel_grad(xi - load_xyz(xp, j1), kern))
        k += 2
    if k < n:
        j = list_entry(lists.fluid, k, i)
        fluid += wp.dot(fi - load_xyz(field, j), kernel_grad(xi - load_xyz(xp, j), kern))
    total = fluid_volume * fluid
    for k in range(lists.boundary_count[i]):
        q = load_vec4(boundary.xv, list_entry(lists.boundary, k, i))
        total += q[3] * wp.dot(fi, kernel_grad(xi - wp.vec3(q[0], q[1], q[2]), kern))
    return total


@wp.kernel(**NEIGHBOUR_LOOP)
def compute_density(
    xp: wp.array(dtype=wp.vec4),
    v: wp.array(dtype=wp.vec3),
    lists: NeighbourLists,
    fluid_volume: float,
    boundary: BoundarySamples,
    kern: SphKernel,
    factor_floor: float,
    clock: wp.array(dtype=float),
    divergence: int,
    density: wp.array(dtype=float),
    factor: wp.array(dtype=float),
    compression: wp.array(dtype=float),
    expansion: wp.array(dtype=float),
    wall_weight: wp.array(dtype=float),
):
    """Eqs. (1) and (2); ``compression`` = max(rho_hat - 1, 0), whose mean is the
    density error of the state. The same loops give what both pressure solves read at
    these positions, so that no solve needs a pass of its own for them: the walls'
    Shepard weights sum_f W_bf (pressure.py; scattered, so zero ``wall_weight`` first)
    and, with ``divergence`` = 1 (DFSPH, which has a divergence-free solve), the
    ``expansion`` (4) of the velocities v; 0 otherwise."""
    i = wp.tid()
    xi = load_xyz(xp, i)
    vi = v[i]
    w_fluid = kernel_w(wp.vec3(0.0), kern)
    grad_sum = wp.vec3(0.0)
    grad_sq = float(0.0)
    div_fluid = float(0.0)
    # Warp's own indexing here: gather.list_entry and gather.load_vec3 made this kernel
    # spill registers and run slower
    for k in range(lists.fluid_count[i]):
        j = lists.fluid[k, i]
        r = xi - load_xyz(xp, j)
        w_fluid += kernel_w(r, kern)
        grad = kernel_grad(r, kern)
        g = fluid_volume * grad
        grad_sum += g
        grad_sq += wp.dot(g, g)
        if divergence == 1:
            div_fluid += wp.dot(vi - v[j], grad)
    rho = fluid_volume * w_fluid
    div = fluid_volume * div_fluid
    for k in range(lists.boundary_count[i]):
        b = lists.boundary[k, i]
        q = load_vec4(boundary.xv, b)
        r = xi - wp.vec3(q[0], q[1], q[2])
        vb = q[3]
        w = kernel_w(r, kern)
        grad = kernel_grad(r, kern)
        rho += vb * w
        grad_sum += vb * grad
        if divergence == 1:
            div += vb * wp.dot(vi, grad)
        wp.atomic_add(wall_weight, b, w)
    denom = wp.dot(grad_sum, grad_sum) + grad_sq
    alpha = float(0.0)
    if denom > factor_floor:
        alpha = 1.0 / denom
    density[i] = rho
    factor[i] = alpha
    compression[i] = wp.max(rho - 1.0, 0.0)
    expansion[i] = wp.max(-clock[CLOCK_DT] * div, 0.0)
