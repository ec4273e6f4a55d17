"""Fluid particles at t = 0, from the same case geometry as the grid backend.

Particles sit on the lattice ((i + 1/2) s, (j + 1/2) s, (k + 1/2) s) of spacing s, the
lattice the domain walls continue (boundary.py), wherever ``geometry.initial_water`` holds
water (still water with the solitary humps, the column boxes) and at least s/2 from the
bed and blocks: s/2 is where the first lattice row lies above a lattice-aligned solid, and
a particle closer to a sloped surface than that would start compressed against it.
Velocities come from ``geometry.initial_velocity`` (zero, or the solitary waves' flow).

The still water starts hydrostatic, p = rho0 g (level + eta(x) - z) below its surface
(eta the solitary humps), so that the first step does not have to build the whole pressure
field from zero. Water in a column box above that surface starts without pressure: the
dam is removed at t = 0, and a hydrostatic start there would push its free side out (it
made the Martin and Moyce front run 14 % ahead at T = 0.41).
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import initial_velocity, initial_water, solid_distance, solitary_profile


def lattice_axis(extent, spacing):
    """Lattice coordinates (i + 1/2) s inside [0, extent] (m)."""
    return (np.arange(int(math.floor(extent / spacing + 1e-6))) + 0.5) * spacing


def seed_fluid(case, spacing):
    """Initial fluid particles.

    Returns:
        (positions, velocities, depths): positions and velocities (n, 3) float64 in m and
        m/s, y = 0 in 2D; depths (n,) in m below the still-water surface, 0 above it.
    """
    dom = case.spec.domain
    xs = lattice_axis(dom.length, spacing)
    zs = lattice_axis(dom.height, spacing)
    ys = lattice_axis(dom.width, spacing) if dom.dimensions == 3 else np.zeros(1)
    pos, vel, depth = [], [], []
    for y in ys:  # one x-z slab at a time keeps 3D memory small
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        Y = np.full_like(X, y)
        water = initial_water(case, X, Y, Z) & (solid_distance(case, X, Y, Z) >= (0.5 - 1e-3) * spacing)
        X, Y, Z = X[water], Y[water], Z[water]
        depth.append(still_water_depth(case, X, Z))
        pos.append(np.stack([X, Y, Z], axis=1))
        vel.append(np.stack(initial_velocity(case, X, Y, Z), axis=1))
    return np.concatenate(pos), np.concatenate(vel), np.concatenate(depth)


def still_water_depth(case, x, z):
    """Depth (m) below the still-water surface level + eta(x), 0 above it or without still water."""
    level = case.spec.water.level
    if level <= 0.0:
        return np.zeros_like(z)
    return np.maximum(level + solitary_profile(case, x)[0] - z, 0.0)
