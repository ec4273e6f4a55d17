"""Force and moment of the water on each body of a case: its blocks, then its mesh obstacles.

The bodies are named ``block0``, ``block1``, ..., ``obstacle0``, ... in that order (the
bed and a 3D bathymetry grid are not bodies). A backend computes the loads of each step
(its ``obstacle_loads()``, ``gridwaves.solvers.Solver``) from the pressures it solved for:

- grid: the step's pressure at the water cells beside each face of the body's cells
  (the cells whose centres lie inside it), extrapolated linearly to the face from the
  two water cells along its normal, times the face's area;
- sph: the pressure forces of the fluid particles on the body's boundary samples (the
  samples inside it), the reaction of the boundary term of the solver's own pressure
  acceleration.

Both give the force F (N; per metre of width in 2D) and the moment M = sum (x - c) x F
(N m; per metre in 2D) about the body's centre c: the centre of a block, of a mesh's
bounding box. Viscous stresses are left out: at the scale of these tanks they are a
small fraction of the pressure load.
"""

from __future__ import annotations

import numpy as np


def body_names(case):
    """The bodies' names, in the order of their loads."""
    return [f"block{i}" for i in range(len(case.spec.block))] + [f"obstacle{i}" for i in range(len(case.spec.obstacle))]


def _mesh_obstacles(case):
    from .obstacles import mesh_solids

    return [m for m in mesh_solids(case) if m.kind == "obstacle"]


def body_centres(case):
    """(n, 3) centres of the bodies (m), y = 0 in 2D: the moments' reference points."""
    two_d = case.spec.domain.dimensions == 2
    out = []
    for box in case.spec.block:
        c = 0.5 * (np.asarray(box.min, dtype=float) + np.asarray(box.max, dtype=float))
        out.append([c[0], 0.0, c[1]] if two_d else c)
    for solid in _mesh_obstacles(case):
        verts, _ = solid.triangles()
        c = 0.5 * (verts.min(axis=0) + verts.max(axis=0)).astype(float)
        out.append([c[0], 0.0, c[2]] if two_d else c)
    return np.array(out, dtype=float).reshape(-1, 3)


def body_labels(case, points):
    """For each point (n, 3) in m (y = 0 in 2D), the index of the body it lies inside, or -1 (int32)."""
    from .geometry import box_distance
    from .obstacles import obstacle_distance

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    nd = case.spec.domain.dimensions
    coords = [pts[:, 0], pts[:, 2]] if nd == 2 else [pts[:, 0], pts[:, 1], pts[:, 2]]
    label = np.full(len(pts), -1, dtype=np.int32)
    inside = [box_distance(box, coords) < 0 for box in case.spec.block]
    inside += [obstacle_distance(m, pts[:, 0], pts[:, 1], pts[:, 2], nd) < 0 for m in _mesh_obstacles(case)]
    for k in reversed(range(len(inside))):  # the first body a point lies in takes it
        label[inside[k]] = k
    return label


def body_bounds(case):
    """(n, 2, 3) lowest and highest corners (m) of each body's bounding box, y = 0 in 2D."""
    two_d = case.spec.domain.dimensions == 2
    out = []
    for box in case.spec.block:
        lo, hi = np.asarray(box.min, dtype=float), np.asarray(box.max, dtype=float)
        out.append([[lo[0], 0.0, lo[1]], [hi[0], 0.0, hi[1]]] if two_d else [lo, hi])
    for solid in _mesh_obstacles(case):
        verts, _ = solid.triangles()
        lo, hi = verts.min(axis=0).astype(float), verts.max(axis=0).astype(float)
        out.append([[lo[0], 0.0, lo[2]], [hi[0], 0.0, hi[2]]] if two_d else [lo, hi])
    return np.array(out, dtype=float).reshape(-1, 2, 3)
