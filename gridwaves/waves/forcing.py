"""The wave force model as one Warp function, ``wave_acceleration``, for every backend.

Both backends reach it through their shared body force (gridwaves.body_force), with a
``WaveTable`` built by ``upload_waves`` from the same resolved ``Wave`` objects that
the NumPy twin (``reference.py``) reads. The equations are written out there.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from ..case import CURVE_PARAMETERS
from .model import Wave

wp.set_module_options({"enable_backward": False})

UNLIMITED = 1.0e30

# The device record of one wave is generated from the ``Wave`` dataclass, so that a new
# parameter is a field there (and in the schema) and nothing else: every field of Wave
# becomes a float of the record, except those below, which reach the device in the
# forms of DERIVED or as polylines.
HOST_ONLY = ("direction", "origin", "crest_width", "crest_profile", "curves", "name")
DERIVED = {
    "cos_direction": lambda w: math.cos(math.radians(w.direction)),
    "sin_direction": lambda w: math.sin(math.radians(w.direction)),
    "x0": lambda w: w.origin[0],
    "y0": lambda w: w.origin[1],
    "half_width": lambda w: 0.5 * w.crest_width if math.isfinite(w.crest_width) else UNLIMITED,
}
PLAIN = tuple(f.name for f in dataclasses.fields(Wave) if f.name not in HOST_ONLY)
# each polyline is a run of WaveTable.points: <name>_first and <name>_count in the record
POLYLINES = (*CURVE_PARAMETERS, "crest_profile")


def _record_type():
    fields = {name: float for name in (*PLAIN, *DERIVED)}
    for name in POLYLINES:
        fields[f"{name}_first"] = int
        fields[f"{name}_count"] = int
    doc = "One wave on the device: " + ", ".join(fields) + "."
    return wp.struct(type("WaveRecord", (), {"__annotations__": fields, "__doc__": doc, "__module__": __name__}))


WaveRecord = _record_type()


@wp.struct
class WaveTable:
    """Every wave of a case, packed for the device."""

    count: int
    waves: wp.array(dtype=WaveRecord)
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
def one_wave(w: WaveRecord, points: wp.array(dtype=wp.vec2), x: float, y: float, z: float, z0: float, t: float):
    """Acceleration of one wave alone (m s-2)."""
    tau = t - w.start_time
    if tau < 0.0:
        return wp.vec3(0.0)
    ct = w.cos_direction
    st = w.sin_direction
    rx = x - w.x0
    ry = y - w.y0
    xp = rx * ct + ry * st
    s = -rx * st + ry * ct

    height = w.height * polyline_at(points, w.height_first, w.height_count, tau, 1.0)
    height *= polyline_at(points, w.crest_profile_first, w.crest_profile_count, s, 1.0)
    depth = w.depth * polyline_at(points, w.depth_first, w.depth_count, tau, 1.0)
    if height <= 0.0 or depth <= 0.0:
        return wp.vec3(0.0)

    half = w.half_width
    edge = w.crest_edge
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
    along = wp.sqrt(w.gravity * depth) * sech(a * dz) * wp.tanh(a * dz)
    along *= w.lambda_x * polyline_at(points, w.lambda_x_first, w.lambda_x_count, tau, 1.0) * window

    c = w.celerity
    travelled = polyline_integral(points, w.celerity_first, w.celerity_count, tau)
    crest = w.x_shoal + c * travelled
    heading = float(1.0)
    if c < 0.0:
        heading = -1.0
    az = float(0.0)
    if (xp - w.x_break) * heading < 0.0:
        sc = sech(a * (xp - crest))
        az = height * sc * sc * w.lambda_z * polyline_at(points, w.lambda_z_first, w.lambda_z_count, tau, 1.0)
        az *= window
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
        a = one_wave(waves.waves[j], waves.points, x, y, z, z0, t)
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
    """(records, points): a WaveRecord per wave (one blank one when there are none) and
    the (x, y) points of their polylines."""
    records, points = [], []
    for w in waves:
        record = WaveRecord()
        for name in PLAIN:
            setattr(record, name, float(getattr(w, name)))
        for name, value in DERIVED.items():
            setattr(record, name, float(value(w)))
        for name in POLYLINES:
            line = w.crest_profile if name == "crest_profile" else w.curves.get(name)
            setattr(record, f"{name}_first", len(points))
            setattr(record, f"{name}_count", len(line) if line else 0)
            points.extend(line or ())
        records.append(record)
    return records or [WaveRecord()], np.asarray(points or [(0.0, 0.0)], dtype=np.float32)


def upload_waves(waves, device=None) -> WaveTable:
    """A WaveTable on ``device`` holding ``waves`` (an empty sequence gives no force)."""
    records, points = pack_waves(waves)
    table = WaveTable()
    table.count = len(waves)
    table.waves = wp.array(records, dtype=WaveRecord, device=device)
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
