"""The wave force model as one Warp function, ``wave_acceleration``, for every backend.

The grid solver calls it on cell faces, the SPH solver on particles; both pass a
``WaveTable`` built by ``upload_waves`` from the same resolved ``Wave`` objects that
the NumPy twin (``reference.py``) reads. The equations are written out there.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .model import Wave

wp.set_module_options({"enable_backward": False})

# Columns of WaveTable.params
P_HEIGHT = wp.constant(0)
P_DEPTH = wp.constant(1)
P_CELERITY = wp.constant(2)
P_LAMBDA_X = wp.constant(3)
P_LAMBDA_Z = wp.constant(4)
P_X_SHOAL = wp.constant(5)
P_X_BREAK = wp.constant(6)
P_START = wp.constant(7)
P_COS = wp.constant(8)
P_SIN = wp.constant(9)
P_X0 = wp.constant(10)
P_Y0 = wp.constant(11)
P_HALF_WIDTH = wp.constant(12)
P_EDGE = wp.constant(13)
P_GRAVITY = wp.constant(14)
N_PARAMS = 15

# Columns of WaveTable.curve_first / curve_count: the time curves, then the crest profile
CURVE_NAMES = ("height", "depth", "celerity", "lambda_x", "lambda_z")
C_HEIGHT = wp.constant(0)
C_DEPTH = wp.constant(1)
C_CELERITY = wp.constant(2)
C_LAMBDA_X = wp.constant(3)
C_LAMBDA_Z = wp.constant(4)
C_PROFILE = wp.constant(5)
N_CURVES = 6

UNLIMITED = 1.0e30


@wp.struct
class WaveTable:
    """Every wave of a case, packed for the device."""

    count: int
    params: wp.array2d(dtype=wp.float32)
    curve_first: wp.array2d(dtype=wp.int32)
    curve_count: wp.array2d(dtype=wp.int32)
    points: wp.array(dtype=wp.vec2)


@wp.func
def polyline_at(points: wp.array(dtype=wp.vec2), first: int, count: int, x: float, default: float):
    """Piecewise-linear value at x, held beyond the ends; ``default`` when there is no polyline."""
    if count == 0:
        return default
    p0 = points[first]
    if x <= p0[0]:
        return p0[1]
    for k in range(1, count):
        p1 = points[first + k]
        if x <= p1[0]:
            return p0[1] + (p1[1] - p0[1]) * (x - p0[0]) / (p1[0] - p0[0])
        p0 = p1
    return p0[1]


@wp.func
def polyline_integral(points: wp.array(dtype=wp.vec2), first: int, count: int, x: float):
    """Integral of the polyline from 0 to x >= 0 (x itself when there is no polyline)."""
    if count == 0:
        return x
    total = float(0.0)
    a = float(0.0)
    fa = polyline_at(points, first, count, a, 1.0)
    for k in range(count):
        b = points[first + k][0]
        if b > a:
            b = wp.min(b, x)
            fb = polyline_at(points, first, count, b, 1.0)
            total += 0.5 * (fa + fb) * (b - a)
            a = b
            fa = fb
    if x > a:
        total += fa * (x - a)  # beyond the last point the factor is held
    return total


@wp.func
def sech(u: float):
    e = wp.exp(-wp.abs(u))
    return 2.0 * e / (1.0 + e * e)


@wp.func
def curve_factor(waves: WaveTable, j: int, c: int, x: float):
    return polyline_at(waves.points, waves.curve_first[j, c], waves.curve_count[j, c], x, 1.0)


@wp.func
def one_wave(waves: WaveTable, j: int, x: float, y: float, z: float, z0: float, t: float):
    """Acceleration of wave j alone (m s-2)."""
    tau = t - waves.params[j, P_START]
    if tau < 0.0:
        return wp.vec3(0.0)
    ct = waves.params[j, P_COS]
    st = waves.params[j, P_SIN]
    rx = x - waves.params[j, P_X0]
    ry = y - waves.params[j, P_Y0]
    xp = rx * ct + ry * st
    s = -rx * st + ry * ct

    height = waves.params[j, P_HEIGHT] * curve_factor(waves, j, C_HEIGHT, tau)
    height *= polyline_at(waves.points, waves.curve_first[j, C_PROFILE], waves.curve_count[j, C_PROFILE], s, 1.0)
    depth = waves.params[j, P_DEPTH] * curve_factor(waves, j, C_DEPTH, tau)
    if height <= 0.0 or depth <= 0.0:
        return wp.vec3(0.0)

    half = waves.params[j, P_HALF_WIDTH]
    edge = waves.params[j, P_EDGE]
    window = float(1.0)
    if half < UNLIMITED:
        if edge > 0.0:
            r = wp.clamp((half - wp.abs(s)) / edge, 0.0, 1.0)
            window = wp.sin(0.5 * wp.PI * r)
            window = window * window
        elif wp.abs(s) >= half:
            window = 0.0

    a = wp.sqrt(3.0 * height / (4.0 * depth * depth * depth))
    dz = z - z0
    along = wp.sqrt(waves.params[j, P_GRAVITY] * depth) * sech(a * dz) * wp.tanh(a * dz)
    along *= waves.params[j, P_LAMBDA_X] * curve_factor(waves, j, C_LAMBDA_X, tau) * window

    c = waves.params[j, P_CELERITY]
    travelled = polyline_integral(
        waves.points, waves.curve_first[j, C_CELERITY], waves.curve_count[j, C_CELERITY], tau
    )
    crest = waves.params[j, P_X_SHOAL] + c * travelled
    heading = float(1.0)
    if c < 0.0:
        heading = -1.0
    az = float(0.0)
    if (xp - waves.params[j, P_X_BREAK]) * heading < 0.0:
        sc = sech(a * (xp - crest))
        az = height * sc * sc * waves.params[j, P_LAMBDA_Z] * curve_factor(waves, j, C_LAMBDA_Z, tau) * window
    return wp.vec3(along * ct, along * st, az)


@wp.func
def pick_larger(best: float, candidate: float):
    if wp.abs(candidate) > wp.abs(best):
        return candidate
    return best


@wp.func
def wave_acceleration(waves: WaveTable, x: float, y: float, z: float, z0: float, t: float):
    """Wave acceleration (m s-2) at (x, y, z) for fluid of rest height z0 at time t:
    every wave of the table, combined per component by largest magnitude."""
    acc = wp.vec3(0.0)
    for j in range(waves.count):
        a = one_wave(waves, j, x, y, z, z0, t)
        acc = wp.vec3(pick_larger(acc[0], a[0]), pick_larger(acc[1], a[1]), pick_larger(acc[2], a[2]))
    return acc


@wp.kernel
def wave_acceleration_at_points(
    waves: WaveTable,
    points: wp.array(dtype=wp.vec3),
    rest_height: wp.array(dtype=wp.float32),
    t: float,
    out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    p = points[i]
    out[i] = wave_acceleration(waves, p[0], p[1], p[2], rest_height[i], t)


def pack_waves(waves: list[Wave] | tuple[Wave, ...]):
    """NumPy arrays (params, curve_first, curve_count, points) for a WaveTable."""
    n = max(1, len(waves))
    params = np.zeros((n, N_PARAMS), dtype=np.float32)
    first = np.zeros((n, N_CURVES), dtype=np.int32)
    count = np.zeros((n, N_CURVES), dtype=np.int32)
    points = []
    for j, w in enumerate(waves):
        theta = math.radians(w.direction)
        half = 0.5 * w.crest_width if math.isfinite(w.crest_width) else UNLIMITED
        params[j] = [
            w.height, w.depth, w.celerity, w.lambda_x, w.lambda_z, w.x_shoal,
            np.clip(w.x_break, -UNLIMITED, UNLIMITED), w.start_time, math.cos(theta), math.sin(theta),
            w.origin[0], w.origin[1], half, w.crest_edge, w.gravity,
        ]  # fmt: skip
        lines = [w.curves.get(name) for name in CURVE_NAMES] + [w.crest_profile]
        for c, line in enumerate(lines):
            if line:
                first[j, c] = len(points)
                count[j, c] = len(line)
                points.extend(line)
    if not points:
        points = [(0.0, 0.0)]
    return params, first, count, np.asarray(points, dtype=np.float32)


def upload_waves(waves, device=None) -> WaveTable:
    """A WaveTable on ``device`` holding ``waves`` (an empty sequence gives no force)."""
    params, first, count, points = pack_waves(waves)
    table = WaveTable()
    table.count = len(waves)
    table.params = wp.array(params, dtype=wp.float32, device=device)
    table.curve_first = wp.array(first, dtype=wp.int32, device=device)
    table.curve_count = wp.array(count, dtype=wp.int32, device=device)
    table.points = wp.array(points, dtype=wp.vec2, device=device)
    return table


def evaluate_on_device(waves, x, y, z, z0, t, device=None):
    """The Warp model at points, for checks against the NumPy twin: (ax, ay, az) as float32 arrays."""
    from ..device import init_warp

    init_warp()
    pts = np.stack(np.broadcast_arrays(*(np.asarray(a, dtype=np.float32) for a in (x, y, z))), axis=-1)
    shape = pts.shape[:-1]
    rest = np.broadcast_to(np.asarray(z0, dtype=np.float32), shape)
    table = upload_waves(waves, device)
    p = wp.array(pts.reshape(-1, 3), dtype=wp.vec3, device=device)
    r = wp.array(np.ascontiguousarray(rest).reshape(-1), dtype=wp.float32, device=device)
    out = wp.zeros(p.shape[0], dtype=wp.vec3, device=device)
    wp.launch(wave_acceleration_at_points, dim=p.shape[0], inputs=[table, p, r, float(t), out], device=device)
    a = out.numpy().reshape(*shape, 3)
    return a[..., 0], a[..., 1], a[..., 2]
