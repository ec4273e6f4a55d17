"""Scene geometry shared by both backends: solids (bed, blocks, mesh obstacles) and the water at t = 0.

Everything here is NumPy on the host and runs once per case; the solvers turn it
into their own device data (face fractions on the grid, boundary particles in SPH).
Signed distances are negative inside a solid. The domain walls are not part of
``solid_distance``: each backend closes its own box.
"""

from __future__ import annotations

import functools
import math

import numpy as np


def bed_polyline(case):
    """The bed profile's points (n, 2), held level far beyond its ends, as the distance to it sees them."""
    prof = np.array(case.spec.bed.profile, dtype=float)
    far = 1.0e3 * (case.spec.domain.length + case.spec.domain.height)
    # Hold the profile beyond its ends, as Bed.elevation does.
    start = [[prof[0, 0] - far, prof[0, 1]]]
    end = [[prof[-1, 0] + far, prof[-1, 1]]]
    return np.concatenate([start, prof, end])


def bed_distance(case, x, z):
    """Signed distance (m) from (x, z) to the bed polyline, negative below the bed."""
    pts = bed_polyline(case)
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    best = np.full(np.broadcast(x, z).shape, np.inf)
    for (x0, z0), (x1, z1) in zip(pts[:-1], pts[1:]):
        dx, dz = x1 - x0, z1 - z0
        length2 = dx * dx + dz * dz
        if length2 == 0.0:
            continue
        u = np.clip(((x - x0) * dx + (z - z0) * dz) / length2, 0.0, 1.0)
        best = np.minimum(best, np.hypot(x - (x0 + u * dx), z - (z0 + u * dz)))
    below = z < case.spec.bed.elevation(x)
    return np.where(below, -best, best)


def bed_elevation_map(case, xs, ys):
    """Bed elevation (m) at the columns (xs, ys), an (ny, nx) array: the profile, or a 3D
    case's bathymetry grid (``[bed] file``, interpolated bilinearly) where it covers them."""
    bed = np.broadcast_to(case.spec.bed.elevation(np.asarray(xs, dtype=float)), (len(ys), len(xs))).copy()
    if case.spec.bed.file is not None and case.spec.domain.dimensions == 3:
        from scipy.interpolate import RegularGridInterpolator

        from .bathymetry import read_bed_grid

        gx, gy, gz = read_bed_grid(case.spec.bed.file, 3, case.spec.bed.variable)
        Y, X = np.meshgrid(ys, xs, indexing="ij")
        inside = (X >= gx[0]) & (X <= gx[-1]) & (Y >= gy[0]) & (Y <= gy[-1])
        grid = RegularGridInterpolator((gy, gx), gz)(np.stack([Y[inside], X[inside]], axis=1))
        bed[inside] = np.maximum(bed[inside], grid)
    return bed


def box_distance(box, coords):
    """Signed distance (m) to an axis-aligned box; ``coords`` is a list of arrays, one per axis."""
    lo = np.asarray(box.min, dtype=float)
    hi = np.asarray(box.max, dtype=float)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    q = [np.abs(c - m) - h for c, m, h in zip(coords, centre, half)]
    outside = np.sqrt(sum(np.maximum(qi, 0.0) ** 2 for qi in q))
    inside = np.minimum(functools.reduce(np.maximum, q), 0.0)  # q may broadcast across shapes
    return outside + inside


def solid_distance(case, x, y, z):
    """Signed distance (m) to the case's solids (bed, blocks, mesh obstacles and a 3D bathymetry
    grid), negative inside."""
    d = bed_distance(case, x, z)
    coords = [x, z] if case.spec.domain.dimensions == 2 else [x, y, z]
    for box in case.spec.block:
        d = np.minimum(d, box_distance(box, coords))
    if case.spec.obstacle or case.spec.bed.file:
        from .obstacles import mesh_solids, obstacle_distance

        for solid in mesh_solids(case):
            d = np.minimum(d, obstacle_distance(solid, x, y, z, case.spec.domain.dimensions))
    return d


def solitary_profile(case, x):
    """Sum of the initial solitary waves: elevation eta (m) and depth-averaged speed u (m/s).

    First-order Boussinesq solitary wave: eta = H sech^2(k (x - x0)),
    k = sqrt(3 H / (4 d^3)), c = sqrt(g (d + H)), u = c eta / (d + eta).
    """
    x = np.asarray(x, dtype=float)
    g = case.spec.domain.gravity
    eta = np.zeros_like(x)
    u = np.zeros_like(x)
    dudx = np.zeros_like(x)
    for s in case.spec.solitary:
        d = case.spec.water.level - float(case.spec.bed.elevation(s.x))
        k = np.sqrt(3.0 * s.height / (4.0 * d**3))
        c = np.sqrt(g * (d + s.height))
        th = np.tanh(k * (x - s.x))
        e = s.height / np.cosh(k * (x - s.x)) ** 2
        eta += e
        u += c * e / (d + e)
        dudx += c * d / (d + e) ** 2 * (-2.0 * k * e * th)
    return eta, u, dudx


def initial_water(case, x, y, z, solids=True):
    """True where a point holds water at t = 0 (still water, solitary humps, columns),
    outside solids (``solids=False``: solids not tested, for a caller that has them)."""
    x, y, z = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, z)))
    spec = case.spec
    surface = spec.water.level + solitary_profile(case, x)[0] if spec.water.level > 0 else np.zeros_like(x)
    water = (z < surface) & (spec.water.level > 0)
    coords = [x, z] if spec.domain.dimensions == 2 else [x, y, z]
    for box in spec.column:
        water |= box_distance(box, coords) < 0.0
    return water & (solid_distance(case, x, y, z) > 0.0) if solids else water


def initial_water_top(case):
    """Height (m) of the highest water at t = 0: the still water with its solitary humps, or
    the top of the highest column of water (at most the box's height)."""
    spec = case.spec
    top = 0.0
    if spec.water.level > 0:
        x = np.linspace(0.0, spec.domain.length, max(2, int(math.ceil(spec.domain.length / spec.domain.cell_size)) + 1))
        top = spec.water.level + max(0.0, float(solitary_profile(case, x)[0].max()))
    for box in spec.column:
        top = max(top, float(box.max[-1]))
    return min(top, spec.domain.height)


def initial_velocity(case, x, y, z):
    """Velocity (u, v, w) in m/s at t = 0: zero, except under the solitary waves, where u
    is depth-uniform and w follows from continuity, w = -(z - z_bed) du/dx."""
    x, y, z = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, z)))
    if not case.spec.solitary:
        zero = np.zeros_like(x)
        return zero, zero.copy(), zero.copy()
    _, u, dudx = solitary_profile(case, x)
    w = -(z - case.spec.bed.elevation(x)) * dudx
    return u, np.zeros_like(x), w


# samples at most in water_volume_estimate: a tenth of a second of NumPy, however fine the grid
MAX_VOLUME_SAMPLES = 2**19


def water_volume_estimate(case, samples_per_cell=2):
    """Water volume at t = 0 (m^3 in 3D, m^2 in 2D) by midpoint sampling on a refined grid
    (coarser than the cells on grids of more than ``MAX_VOLUME_SAMPLES`` samples)."""
    dom = case.spec.domain
    extents = list(dom.extents().values())
    h = max(dom.cell_size / samples_per_cell, (np.prod(extents) / MAX_VOLUME_SAMPLES) ** (1 / dom.dimensions))
    xs = np.arange(h / 2, dom.length, h)
    zs = np.arange(h / 2, dom.height, h)
    if dom.dimensions == 2:
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        return float(np.count_nonzero(initial_water(case, X, 0.0, Z))) * h * h
    ys = np.arange(h / 2, dom.width, h)
    total = 0
    for yv in ys:  # one slab at a time keeps memory small
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        total += np.count_nonzero(initial_water(case, X, yv, Z))
    return float(total) * h**3
