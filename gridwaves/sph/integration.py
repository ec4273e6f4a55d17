"""Time integration (symplectic Euler, as DFSPH and IISPH prescribe) and the per-step
state check that ``health()`` and ``stable_dt()`` read.

The step length dt lives on the device, in the body force's clock (gridwaves.body_force),
with the time and the step's two solver weights (solver.py), so that a captured graph
replays with each step's own values.
"""

from __future__ import annotations

import warp as wp

from ..body_force import CLOCK_DT, CLOCK_SHARED

wp.set_module_options({"enable_backward": False})

# the SPH step's own slots of the body force's clock
CLOCK_CORRECTION = CLOCK_SHARED  # share of the existing compression this step removes
CLOCK_WARM = CLOCK_SHARED + 1  # factor on the previous step's pressures for the warm start
CLOCK_SIZE = CLOCK_SHARED + 2

# slots of the int32 ``counters`` array written by measure_state
NONFINITE = 0  # particles with a NaN or Inf position or velocity
OUTSIDE = 1  # particles outside the domain box
BAD_PARTICLE = 2  # the highest index of a particle counted in one of the above
WALL_CONTACTS = 3  # particles the kinematic wall condition corrected (walls.py)
N_COUNTERS = 4

# slots of the float64 ``report`` a step ends with, so that the host reads the step in one
# copy rather than one per array, each waiting for the device
REPORT_SPEED = 0  # largest particle speed (m/s)
REPORT_COMPRESSION = 1  # sum of max(rho_hat - 1, 0)
REPORT_OVERFLOW = 2  # a neighbour list was full
REPORT_COUNTERS = 3  # the N_COUNTERS counters above
REPORT_ITERATIONS = REPORT_COUNTERS + N_COUNTERS  # the pressure solves' counters (pressure.py)


@wp.kernel
def kick(v: wp.array(dtype=wp.vec3), accel: wp.array(dtype=wp.vec3), clock: wp.array(dtype=float)):
    """v += dt a."""
    i = wp.tid()
    v[i] = v[i] + clock[CLOCK_DT] * accel[i]


@wp.kernel
def measure_state(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    lower: wp.vec3,
    upper: wp.vec3,
    counters: wp.array(dtype=int),
):
    """Count the particles that are not finite or left the domain (the largest speed is a
    block reduction, gridwaves.reduce: one atomic per thread on one address took longer
    than a pressure iteration)."""
    i = wp.tid()
    p = x[i]
    u = v[i]
    finite = wp.isfinite(p[0]) and wp.isfinite(p[1]) and wp.isfinite(p[2]) and wp.isfinite(wp.dot(u, u))
    if not finite:
        wp.atomic_add(counters, NONFINITE, 1)
        wp.atomic_max(counters, BAD_PARTICLE, i)
    elif p[0] < lower[0] or p[1] < lower[1] or p[2] < lower[2] or p[0] > upper[0] or p[1] > upper[1] or p[2] > upper[2]:
        wp.atomic_add(counters, OUTSIDE, 1)
        wp.atomic_max(counters, BAD_PARTICLE, i)


@wp.kernel
def write_report(
    max_speed: wp.array(dtype=float),
    compression_sum: wp.array(dtype=wp.float64),
    overflow: wp.array(dtype=int),
    counters: wp.array(dtype=int),
    iterations: wp.array(dtype=int),
    report: wp.array(dtype=wp.float64),
):
    """Gather what the host reads after a step into ``report`` (the REPORT_ slots)."""
    report[REPORT_SPEED] = wp.float64(max_speed[0])
    report[REPORT_COMPRESSION] = compression_sum[0]
    report[REPORT_OVERFLOW] = wp.float64(overflow[0])
    for k in range(N_COUNTERS):
        report[REPORT_COUNTERS + k] = wp.float64(counters[k])
    for k in range(iterations.shape[0]):
        report[REPORT_ITERATIONS + k] = wp.float64(iterations[k])
