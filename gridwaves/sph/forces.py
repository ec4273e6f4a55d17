"""Non-pressure accelerations: gravity, the wave force, viscosity and the sponges.

    a_i = g + P wave_acceleration(x_i, z0_i, t)                         body forces
        + (c_xsph / dt) sum_j V0 (v_j - v_i) W_ij                       XSPH smoothing
        + 2 (d + 2) nu sum_j V0 (v_ij . x_ij) / (|x_ij|^2 + 0.01 R^2) grad W_ij    (Morris)

- The wave force is the one shared Warp function (gridwaves.waves.forcing), evaluated at
  the particle with its own rest height z0 (its initial z), as the seed paper does; P
  drops its y component in 2D.
- XSPH (Monaghan 1989; as SPlisHSPlasH's Viscosity_XSPH, an acceleration over one step)
  with the case's ``sph.viscosity`` factor damps particle noise; it acts between fluid
  particles only, so walls are free-slip.
- The physical viscosity nu (``water.viscosity``) enters through the Laplacian of Morris,
  Fox and Zhu (1997), d the dimension.
- A sponge relaxes the velocity to rest, dv/dt = -sigma v, with sigma rising
  quadratically from 0 at the zone's inner edge to ``rate`` at the wall. It is taken
  implicitly over the step, a = (a_other - sigma v) / (1 + sigma dt), so any rate is stable.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..waves.forcing import WaveTable, wave_acceleration
from .gather import list_entry, load_vec3, load_xyz
from .integration import CLOCK_DT, CLOCK_TIME
from .kernels import SphKernel, kernel_grad, kernel_w
from .neighbours import NEIGHBOUR_LOOP, NeighbourLists

wp.set_module_options({"enable_backward": False})

MORRIS_EPSILON = 0.01  # regularisation of 1 / |x_ij|^2, in R^2


@wp.func
def sponge_rate(p: wp.vec3, sponges: wp.array(dtype=wp.vec4)):
    """Largest relaxation rate sigma (s^-1) of the sponges at p; each sponge is
    (axis, wall coordinate, width, rate at the wall)."""
    sigma = float(0.0)
    for k in range(sponges.shape[0]):
        s = sponges[k]
        d = wp.abs(p[int(s[0])] - s[1])
        if d < s[2]:
            r = 1.0 - d / s[2]
            sigma = wp.max(sigma, s[3] * r * r)
    return sigma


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
    wave = wave_acceleration(waves, xi[0], xi[1], xi[2], z0[i], clock[CLOCK_TIME])
    a = gravity + wp.cw_mul(wave, plane)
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
    sigma = sponge_rate(xi, sponges)
    accel[i] = (a - sigma * vi) / (1.0 + sigma * dt)


def sponge_table(case, device):
    """The case's sponges as (axis, wall, width, rate) rows on ``device``."""
    dom = case.spec.domain
    walls = {"x_min": (0, 0.0), "x_max": (0, dom.length), "y_min": (1, 0.0), "y_max": (1, dom.width)}
    rows = [(walls[s.side][0], walls[s.side][1], s.width, s.rate) for s in case.spec.sponge]
    return wp.array(np.array(rows, dtype=np.float32).reshape(-1, 4), dtype=wp.vec4, device=device)


def morris_coefficient(case):
    """2 (d + 2) nu (m^2 s^-1)."""
    return 2.0 * (case.spec.domain.dimensions + 2) * case.spec.water.viscosity
