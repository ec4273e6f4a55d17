"""The body force of both backends: gravity, the waves and the sponges, one rule each.

The grid solver applies it on cell faces (``gridwaves.grid.forces``), the SPH solver on
particles (``gridwaves.sph.forces``); both call the Warp functions here with the same
inputs: a position, the rest height z0 of the fluid there, the velocity, and the time
and step from the device clock.

- Gravity is (0, 0, -g).
- The waves are ``gridwaves.waves.forcing.wave_acceleration``: every wave of the case,
  combined per component by largest magnitude (docs/wave_model.md).
- A sponge relaxes the velocity to rest, dv/dt = -sigma v, with sigma rising
  quadratically from 0 at the zone's inner edge to the sponge's ``rate`` at its wall.
  Where zones overlap (a corner, or two zones on one wall) the largest sigma applies:
  ``rate`` is the case's rate at the wall, so a corner relaxes at that rate, not at the
  sum, which would also steepen sigma there and reflect more of what it should absorb.
  The relaxation is taken implicitly over the step, a = (a_body - sigma v) / (1 + sigma dt),
  so v + a dt = (v + a_body dt) / (1 + sigma dt) is stable for any rate.

The device clock is one array both backends' kernels read: ``clock[CLOCK_DT]`` the step,
``clock[CLOCK_TIME]`` the time at its start, then slots of the backend's own from
``CLOCK_SHARED`` on. It lives on the device so that a recorded step replays with new
values.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .waves.forcing import WaveTable, wave_acceleration

wp.set_module_options({"enable_backward": False})

CLOCK_DT = wp.constant(0)
CLOCK_TIME = wp.constant(1)
CLOCK_SHARED = 2  # the first slot a backend may use for its own values

# side: (axis, wall at the low end (0) or the high end (1) of that axis)
SPONGE_WALLS = {"x_min": (0, 0), "x_max": (0, 1), "y_min": (1, 0), "y_max": (1, 1)}


def clock_values(dt, time, *own):
    """The host values of the device clock: [dt, time, backend slots...] as float32."""
    return np.array([dt, time, *own], dtype=np.float32)


def gravity_vector(case):
    """Gravity (m s-2) as a Warp vector, acting along -z."""
    return wp.vec3(0.0, 0.0, -float(case.spec.domain.gravity))


def sponge_table(case, device):
    """The case's sponges as (axis, wall coordinate, width, rate) rows on ``device`` (none: an empty array)."""
    dom = case.spec.domain
    extent = (dom.length, dom.width)
    rows = []
    for s in case.spec.sponge:
        axis, high = SPONGE_WALLS[s.side]
        rows.append((axis, extent[axis] if high else 0.0, s.width, s.rate))
    return wp.array(np.array(rows, dtype=np.float32).reshape(-1, 4), dtype=wp.vec4, device=device)


def peak_wave_acceleration(waves):
    """The largest wave acceleration (m s-2) anywhere, for the time step: the largest
    horizontal peak of any wave plus the largest vertical peak of any wave.

    The waves combine per component by largest magnitude, so no component exceeds the
    largest peak one wave has in it; a sum over the waves would bound a superposition
    the model never makes (and shorten every step of a many-wave scene), and the largest
    (horizontal + vertical) of one wave misses one wave's push under another's lift.
    """
    return max((w.peak_ax for w in waves), default=0.0) + max((w.peak_az for w in waves), default=0.0)


@wp.func
def sponge_rate(p: wp.vec3, sponges: wp.array(dtype=wp.vec4)):
    """The relaxation rate sigma (s-1) at p: the largest of the sponges there."""
    sigma = float(0.0)
    for k in range(sponges.shape[0]):
        s = sponges[k]
        d = wp.abs(p[int(s[0])] - s[1])
        if d < s[2]:
            r = 1.0 - d / s[2]
            sigma = wp.max(sigma, s[3] * r * r)
    return sigma


@wp.func
def body_acceleration(waves: WaveTable, gravity: wp.vec3, p: wp.vec3, z0: float, t: float):
    """Gravity plus the waves (m s-2) at p for fluid of rest height z0 at time t."""
    return gravity + wave_acceleration(waves, p[0], p[1], p[2], z0, t)


@wp.func
def relaxed(a: wp.vec3, v: wp.vec3, sigma: float, dt: float):
    """The acceleration a with a sponge of rate sigma on velocity v, implicit over dt."""
    return (a - sigma * v) / (1.0 + sigma * dt)


@wp.func
def relaxed(a: float, v: float, sigma: float, dt: float):
    """One component of ``relaxed``."""
    return (a - sigma * v) / (1.0 + sigma * dt)
