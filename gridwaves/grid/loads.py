"""Force and moment of the water on each body, from the step's pressure (``gridwaves.loads``).

Each face between a body's cell (its centre inside the body) and a water cell carries
the water's pressure at the face, p_f = 3/2 p_1 - 1/2 p_2 from the water cells 1 and 2
beside it along its normal (p_1 alone where 2 is not water): exact for a hydrostatic
pressure, where p_1 alone would add half a cell of depth on every face. The face
pushes the body along its normal into the body with p_f times its area.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..loads import body_bounds, body_centres, body_labels
from .layout import Grid, unit

wp.set_module_options({"enable_backward": False})


@wp.func
def _in_grid(g: Grid, c: wp.vec3i):
    return c[0] >= 0 and c[0] < g.nx and c[1] >= 0 and c[1] < g.ny and c[2] >= 0 and c[2] < g.nz


@wp.kernel
def face_loads(g: Grid, label: wp.array3d(dtype=wp.int32), active: wp.array3d(dtype=wp.int8),
               q: wp.array3d(dtype=float), to_pressure: float, centres: wp.array(dtype=wp.vec3),
               loads: wp.array(dtype=wp.vec3)):  # fmt: skip
    """loads[2 o] += the force, loads[2 o + 1] += its moment about centres[o], of the water on
    the faces of body o's cell (i, j, k); p = to_pressure q in water cells."""
    i, j, k = wp.tid()
    o = label[i, j, k]
    if o < 0 or active[i, j, k] != wp.int8(0):  # a cell the pressure solve takes for water is not the body's
        return
    area = g.dx * g.dx
    y = (float(j) + 0.5) * g.dx
    if g.dim == 2:
        area = g.dx  # per metre of width
        y = 0.0
    x = wp.vec3((float(i) + 0.5) * g.dx, y, (float(k) + 0.5) * g.dx)
    cell = wp.vec3i(i, j, k)
    for c in range(3):
        if g.dim == 2 and c == 1:
            continue
        for s in range(2):
            side = 2 * s - 1
            step = unit(c) * side
            n1 = cell + step
            if not _in_grid(g, n1):
                continue
            if active[n1[0], n1[1], n1[2]] == wp.int8(0):
                continue
            p = to_pressure * q[n1[0], n1[1], n1[2]]
            n2 = n1 + step
            if _in_grid(g, n2):  # noqa: SIM102  (Warp evaluates both sides of an "and": n2 may be outside)
                if active[n2[0], n2[1], n2[2]] != wp.int8(0):
                    p = 1.5 * p - 0.5 * to_pressure * q[n2[0], n2[1], n2[2]]
            normal = wp.vec3(float(-step[0]), float(-step[1]), float(-step[2]))  # from the water into the body
            f = (p * area) * normal
            face = x - (0.5 * g.dx) * normal
            wp.atomic_add(loads, 2 * o, f)
            wp.atomic_add(loads, 2 * o + 1, wp.cross(face - centres[o], f))


class BodyLoads:
    """The bodies' cells and the loads on them (``FlipSolver.obstacle_loads``).

    Args:
        case: the ``Case``.
        grid: the solver's ``Grid``.
        device: Warp device.
    """

    def __init__(self, case, grid, device):
        self.grid = grid
        self.device = device
        self.count = len(body_centres(case))
        label = np.full((grid.nx, grid.ny, grid.nz), -1, dtype=np.int32)
        h = grid.dx
        for lo, hi in body_bounds(case):  # only the cells in a body's box can be in it
            first = np.clip(np.floor(lo / h).astype(int), 0, label.shape)
            last = np.clip(np.ceil(hi / h).astype(int) + 1, 0, label.shape)
            if grid.dim == 2:
                first[1], last[1] = 0, 1
            idx = np.stack(np.meshgrid(*(np.arange(a, b) for a, b in zip(first, last)), indexing="ij"), -1)
            idx = idx.reshape(-1, 3)
            centres = (idx + 0.5) * h
            if grid.dim == 2:
                centres[:, 1] = 0.0
            found = body_labels(case, centres)
            mine = found >= 0
            label[idx[mine, 0], idx[mine, 1], idx[mine, 2]] = found[mine]
        self.label = wp.array(label, dtype=wp.int32, device=device)
        self.centres = wp.array(body_centres(case).astype(np.float32), dtype=wp.vec3, device=device)
        self.loads = wp.zeros(2 * max(self.count, 1), dtype=wp.vec3, device=device)

    def measure(self, active, q, to_pressure, on_device=False):
        """(bodies, 2, 3): force (N) and moment (N m) on each body; p = to_pressure q. With
        ``on_device``, the Warp array (2 bodies,) of vec3 on the device: force and moment of
        body o at 2 o and 2 o + 1, reused by the next call."""
        if self.count == 0:
            return np.zeros((0, 2, 3))
        self.loads.zero_()
        g = self.grid
        wp.launch(face_loads, dim=(g.nx, g.ny, g.nz),
                  inputs=[g, self.label, active, q, float(to_pressure), self.centres, self.loads],
                  device=self.device)  # fmt: skip
        return self.loads if on_device else self.loads.numpy().astype(float).reshape(self.count, 2, 3)
