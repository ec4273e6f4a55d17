"""Time integration (symplectic Euler, as DFSPH and IISPH prescribe) and the per-step
state check that ``health()`` and ``stable_dt()`` read.

The step length dt lives on the device, ``clock[CLOCK_DT]``, with the time at
``clock[CLOCK_TIME]`` and the step's two solver weights (solver.py), so that a captured
graph replays with each step's own values.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

CLOCK_DT = 0
CLOCK_TIME = 1
CLOCK_CORRECTION = 2  # share of the existing compression this step removes
CLOCK_WARM = 3  # factor on the previous step's pressures for the warm start
CLOCK_SIZE = 4

# slots of the int32 ``counters`` array written by measure_state
NONFINITE = 0  # particles with a NaN or Inf position or velocity
OUTSIDE = 1  # particles outside the domain box
BAD_PARTICLE = 2  # the highest index of a particle counted in one of the above
WALL_CONTACTS = 3  # particles the kinematic wall condition corrected (walls.py)
N_COUNTERS = 4


@wp.kernel
def kick(v: wp.array(dtype=wp.vec3), accel: wp.array(dtype=wp.vec3), clock: wp.array(dtype=float)):
    """v += dt a."""
    i = wp.tid()
    v[i] = v[i] + clock[CLOCK_DT] * accel[i]


@wp.kernel
def drift(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), clock: wp.array(dtype=float)):
    """x += dt v, with the velocity after the pressure solve."""
    i = wp.tid()
    x[i] = x[i] + clock[CLOCK_DT] * v[i]


@wp.kernel
def measure_state(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    lower: wp.vec3,
    upper: wp.vec3,
    max_speed2: wp.array(dtype=float),
    counters: wp.array(dtype=int),
):
    """Largest squared speed, and the particles that are not finite or left the domain."""
    i = wp.tid()
    p = x[i]
    u = v[i]
    s2 = wp.dot(u, u)
    # test before the atomic so that only new maxima contend for the one address
    if s2 > max_speed2[0]:
        wp.atomic_max(max_speed2, 0, s2)
    finite = wp.isfinite(p[0]) and wp.isfinite(p[1]) and wp.isfinite(p[2]) and wp.isfinite(s2)
    if not finite:
        wp.atomic_add(counters, NONFINITE, 1)
        wp.atomic_max(counters, BAD_PARTICLE, i)
    elif p[0] < lower[0] or p[1] < lower[1] or p[2] < lower[2] or p[0] > upper[0] or p[1] > upper[1] or p[2] > upper[2]:
        wp.atomic_add(counters, OUTSIDE, 1)
        wp.atomic_max(counters, BAD_PARTICLE, i)
