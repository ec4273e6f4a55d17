"""Non-pressure accelerations: gravity, the wave force, viscosity and the sponges.

    a_i = P body_acceleration(x_i, z0_i, t)                             gravity and waves
        + (c_xsph / dt) sum_j V0 (v_j - v_i) W_ij                       XSPH smoothing
        + 2 (d + 2) nu sum_j V0 (v_ij . x_ij) / (|x_ij|^2 + 0.01 R^2) grad W_ij    (Morris)

- Gravity, the waves and the sponges are the body force both backends share
  (gridwaves.body_force), evaluated at the particle with its own rest height z0 (its
  initial z), as the seed paper does; P drops the y component in 2D.
- XSPH (Monaghan 1989; as SPlisHSPlasH's Viscosity_XSPH, an acceleration over one step)
  with the case's ``sph.viscosity`` factor damps particle noise; it acts between fluid
  particles only, so walls are free-slip.
- The physical viscosity nu (``water.viscosity``) enters through the Laplacian of Morris,
  Fox and Zhu (1997), d the dimension.
- The sponges relax the velocity to rest, implicitly over the step, after every other
  acceleration is summed.
"""

from __future__ import annotations

import warp as wp

from ..body_force import CLOCK_DT, CLOCK_TIME, body_acceleration, relaxed, sponge_rate
from ..waves.forcing import WaveTable
from .gather import list_entry, load_vec3, load_xyz
from .kernels import SphKernel, kernel_grad, kernel_w
from .neighbours import NEIGHBOUR_LOOP, NeighbourLists

wp.set_module_options({"enable_backward": False})

MORRIS_EPSILON = 0.01  # regularisation of 1 / |x_ij|^2, in R^2


@wp.kernel(**NEIGHBOUR_LOOP)
def nonpressure_acceleration(
    xp: wp.array(dtype=wp.vec4),
    v: wp.array(dtype=wp.vec3),
    z0: wp.array(dtype=float),
    lists: NeighbourLists,
    fluid_volume: float,
    kern: SphKernel,
    waves: WaveTable,
    clock: wp.array(dtype=float),
    gravity: wp.vec3,
    plane: wp.vec3,
    xsph: float,
    morris: float,
    sponges: wp.array(dtype=wp.vec4),
    accel: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    dt = clock[CLOCK_DT]
    xi = load_xyz(xp, i)
    vi = v[i]
    # the plane drops y in 2D, where gravity has none
    a = wp.cw_mul(body_acceleration(waves, gravity, xi, z0[i], clock[CLOCK_TIME]), plane)
    smooth = wp.vec3(0.0)
    laplace = wp.vec3(0.0)
    eps = MORRIS_EPSILON * kern.radius * kern.radius
    for k in range(lists.fluid_count[i]):
        j = list_entry(lists.fluid, k, i)
        r = xi - load_xyz(xp, j)
        vij = vi - load_vec3(v, j)
        smooth -= kernel_w(r, kern) * vij
        laplace += (wp.dot(vij, r) / (wp.dot(r, r) + eps)) * kernel_grad(r, kern)
    a += (xsph / dt) * fluid_volume * smooth + morris * fluid_volume * laplace
    accel[i] = relaxed(a, vi, sponge_rate(xi, sponges), dt)


def morris_coefficient(case):
    """2 (d + 2) nu (m^2 s^-1)."""
    return 2.0 * (case.spec.domain.dimensions + 2) * case.spec.water.viscosity
