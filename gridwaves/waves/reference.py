"""The wave force model in NumPy: the reference twin of ``forcing.py``.

For one wave in its own frame (x' along the direction of travel, s across it):

    tau  = t - start_time                   (no force before the start)
    H'   = H f_H(tau) P(s)                  crest profile P, time curves f_*
    d'   = d f_d(tau)
    A    = sqrt(3 H' / (4 d'^3))
    x_c  = x_shoal + c * integral_0^tau f_c
    a_x' = sqrt(g d') sech(A dz) tanh(A dz) lambda_x f_lx(tau) W(s),   dz = z - z0
    a_z  = H' sech^2(A (x' - x_c)) lambda_z f_lz(tau) W(s)   before x_break, else 0

with W(s) the lateral window of a crest of limited width (1 inside, a sin^2 taper of
length crest_edge at each end). a_x' points along (cos theta, sin theta). Several
waves combine per component by the value of largest magnitude, sign kept.
Source: the seed paper, Eqs. 4-5 and section 3.3; docs/wave_model.md for the reading.
"""

from __future__ import annotations

import math

import numpy as np

from .model import Wave, polyline_integral, polyline_value


def _sech(u):
    e = np.exp(-np.abs(u))
    return 2.0 * e / (1.0 + e * e)


def _lateral_window(wave: Wave, s):
    if not math.isfinite(wave.crest_width):
        return np.ones_like(s)
    half = 0.5 * wave.crest_width
    a = np.abs(s)
    if wave.crest_edge <= 0.0:
        return (a < half).astype(float)
    r = np.clip((half - a) / wave.crest_edge, 0.0, 1.0)
    return np.sin(0.5 * np.pi * r) ** 2


def _curve(wave: Wave, name, tau):
    pts = wave.curves.get(name)
    return np.ones_like(tau) if pts is None else polyline_value(pts, tau)


def evaluate_one(wave: Wave, x, y, z, z0, t):
    """Acceleration (ax, ay, az) in m s-2 of one wave at points (x, y, z) with rest
    heights z0 at time t. Arrays broadcast; returns three float64 arrays."""
    x, y, z, z0 = (np.asarray(a, dtype=float) for a in (x, y, z, z0))
    shape = np.broadcast(x, y, z, z0).shape
    x, y, z, z0 = (np.broadcast_to(a, shape) for a in (x, y, z, z0))
    zeros = np.zeros(shape)
    tau = float(t) - wave.start_time
    if tau < 0.0:
        return zeros, zeros.copy(), zeros.copy()
    theta = math.radians(wave.direction)
    ct, st = math.cos(theta), math.sin(theta)
    rx, ry = x - wave.origin[0], y - wave.origin[1]
    xp = rx * ct + ry * st
    s = -rx * st + ry * ct
    taus = np.full(shape, tau)

    profile = np.ones(shape) if wave.crest_profile is None else polyline_value(wave.crest_profile, s)
    height = wave.height * _curve(wave, "height", taus) * profile
    depth = wave.depth * _curve(wave, "depth", taus)
    window = _lateral_window(wave, s)
    live = (height > 0.0) & (depth > 0.0)
    a = np.sqrt(np.where(live, 3.0 * height / (4.0 * np.where(live, depth, 1.0) ** 3), 0.0))

    dz = z - z0
    along = (
        np.sqrt(wave.gravity * np.maximum(depth, 0.0))
        * _sech(a * dz)
        * np.tanh(a * dz)
        * wave.lambda_x
        * _curve(wave, "lambda_x", taus)
        * window
    )
    crest = float(wave.crest_position(t))
    direction = 1.0 if wave.celerity >= 0.0 else -1.0
    before_break = (xp - wave.x_break) * direction < 0.0
    az = height * _sech(a * (xp - crest)) ** 2 * wave.lambda_z * _curve(wave, "lambda_z", taus) * window
    az = np.where(before_break & live, az, 0.0)
    along = np.where(live, along, 0.0)
    return along * ct, along * st, az


def combine(parts):
    """Per component, the value of largest magnitude over waves (sign kept; the
    first wave wins a tie). ``parts`` is a list of same-shaped arrays."""
    best = parts[0].copy()
    for p in parts[1:]:
        take = np.abs(p) > np.abs(best)
        best = np.where(take, p, best)
    return best


def evaluate(waves, x, y, z, z0, t):
    """Wave acceleration (ax, ay, az) in m s-2 of a set of waves.

    Args:
        waves: sequence of resolved ``Wave`` (see ``gridwaves.waves.load_waves``).
        x, y, z: positions (m); arrays that broadcast together. 2D cases pass y = 0.
        z0: rest height of the fluid at each point (m): a particle's initial z.
        t: simulated time (s).

    Returns:
        (ax, ay, az), float64 arrays of the broadcast shape; zeros for no waves.
    """
    shape = np.broadcast(*(np.asarray(a) for a in (x, y, z, z0))).shape
    if len(waves) == 0:
        return np.zeros(shape), np.zeros(shape), np.zeros(shape)
    per_wave = [evaluate_one(w, x, y, z, z0, t) for w in waves]
    return tuple(combine([p[k] for p in per_wave]) for k in range(3))


__all__ = ["evaluate", "evaluate_one", "combine", "polyline_integral"]
