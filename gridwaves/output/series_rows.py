"""The series' samples (``gridwaves.output.series``) of the steps since the last frame, on the solver's device.

After every step, small kernels write one row of every series into a device buffer:
eta at the gauges, velocity and pressure at the probes, the bodies' force and moment.
The buffer holds the rows of the steps between two frames (it doubles when a frame has
more steps) and is copied to the host in one piece when the writer takes the rows (each
frame, and a checkpoint); a step never waits for the host. The solvers hand their
fields over through the ``on_device`` forms of the protocol's methods
(``gridwaves.solvers.Solver``).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..loads import body_names
from . import names as N
from .series import StepPressure, probe_points, series_variables

wp.set_module_options({"enable_backward": False})

FIRST_ROWS = 16  # the buffer's rows before the first frame shows how many it needs


@wp.kernel
def probe_values(field: wp.array3d(dtype=float), points: wp.array(dtype=wp.vec3), cell: float, dim: int,
                 rows: wp.array2d(dtype=float), row: int, first: int):  # fmt: skip
    """rows[row, first + n] = the cell-centre field at points[n], linear between the 2^dim
    centres around it over the finite ones only (NaN with none), as ``series.sample_at``."""
    n = wp.tid()
    pos = points[n] / cell - wp.vec3(0.5, 0.5, 0.5)
    base = wp.vec3i(int(wp.floor(pos[0])), int(wp.floor(pos[1])), int(wp.floor(pos[2])))
    frac = pos - wp.vec3(float(base[0]), float(base[1]), float(base[2]))
    corners = 4
    if dim == 3:
        corners = 8
    total = float(0.0)
    weight = float(0.0)
    for corner in range(corners):
        up_x = corner & 1
        up_y = (corner >> 1) & 1
        up_z = (corner >> 2) & 1
        if dim == 2:  # the corners are (x, z) pairs on the one plane of cells
            up_z = up_y
            up_y = 0
        i = base[0] + up_x
        j = base[1] + up_y
        k = base[2] + up_z
        w = wp.where(up_x == 1, frac[0], 1.0 - frac[0]) * wp.where(up_z == 1, frac[2], 1.0 - frac[2])
        if dim == 2:
            j = 0
        else:
            w = w * wp.where(up_y == 1, frac[1], 1.0 - frac[1])
        inside = i >= 0 and i < field.shape[0] and j >= 0 and j < field.shape[1] and k >= 0 and k < field.shape[2]
        if inside and w > 0.0:
            value = field[i, j, k]
            if wp.isfinite(value):
                total += w * value
                weight += w
    rows[row, first + n] = wp.where(weight > 0.0, total / wp.max(weight, 1.0e-30), wp.nan)


@wp.kernel
def column_values(values: wp.array(dtype=float), rows: wp.array2d(dtype=float), row: int, first: int):
    n = wp.tid()
    rows[row, first + n] = values[n]


@wp.kernel
def load_values(loads: wp.array(dtype=wp.vec3), bodies: int, rows: wp.array2d(dtype=float), row: int, first: int):
    """The force_x ... force_z, then moment_x ... moment_z columns (``bodies`` each) from
    loads[2 o] (force on body o) and loads[2 o + 1] (its moment)."""
    o, c = wp.tid()
    rows[row, first + c * bodies + o] = loads[2 * o][c]
    rows[row, first + (3 + c) * bodies + o] = loads[2 * o + 1][c]


class SeriesRows:
    """One row of every series per step, kept on ``device`` until ``drain()``.

    Args:
        case: the ``Case`` being run (its gauges, probes, bodies and ``output.fields``).
        device: the solver's Warp device.
    """

    def __init__(self, case, device):
        self.case = case
        self.device = device
        self.names = series_variables(case)
        out = case.spec.output
        count = {N.GAUGE_ETA: len(out.gauges), N.PROBE_PRESSURE: len(out.probes)}
        count.update({name: len(out.probes) for name in N.PROBE_VELOCITY})
        count.update({name: len(body_names(case)) for name in N.FORCE + N.MOMENT})
        self.columns = {}  # name: (first column, values)
        width = 0
        for name in self.names:
            self.columns[name] = (width, count[name])
            width += count[name]
        self.points = None
        if out.probes:
            self.points = wp.array(probe_points(case).astype(np.float32), dtype=wp.vec3, device=device)
        self._rows = wp.zeros((FIRST_ROWS, width), dtype=float, device=device)
        self._clock = []  # (time, frame_started) of each row
        self._step_pressure = StepPressure()

    def record(self, sim):
        """Add the row of the simulation's state now (after every step, and at t = 0)."""
        if len(self._clock) == self._rows.shape[0]:
            grown = wp.zeros((2 * self._rows.shape[0], self._rows.shape[1]), dtype=float, device=self.device)
            wp.copy(grown, self._rows, count=self._rows.size)
            self._rows = grown
        row = len(self._clock)
        self._clock.append((sim.time, sim.frame_started))
        if N.GAUGE_ETA in self.columns:
            first, n = self.columns[N.GAUGE_ETA]
            self._launch(column_values, n, [sim.gauge_eta(on_device=True)], row, first)
        if self.points is not None:
            fields = dict(zip(N.PROBE_VELOCITY, sim.solver.velocity(on_device=True)))
            if N.PROBE_PRESSURE in self.columns:
                fields[N.PROBE_PRESSURE] = sim.solver.pressure(on_device=True)  # the frame's mean: see drain()
            dom = self.case.spec.domain
            for name, field in fields.items():
                first, n = self.columns[name]
                self._launch(probe_values, n, [field, self.points, float(dom.cell_size), dom.dimensions], row, first)
        if N.FORCE[0] in self.columns:
            first, n = self.columns[N.FORCE[0]]
            self._launch(load_values, (n, 3), [sim.solver.obstacle_loads(on_device=True), n], row, first)

    def _launch(self, kernel, dim, inputs, row, first):
        inputs = [self._on_device(a) for a in inputs]
        wp.launch(kernel, dim=dim, inputs=[*inputs, self._rows, row, first], device=self.device)

    def _on_device(self, a):
        """A solver's NumPy array (a solver without a device: ``gridwaves.synthetic``) uploaded;
        loads (bodies, 2, 3) as the (2 bodies,) vec3 of the device form."""
        if not isinstance(a, np.ndarray):
            return a
        if a.ndim == 3 and a.shape[1:] == (2, 3):
            return wp.array(a.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=self.device)
        return wp.array(np.ascontiguousarray(a, dtype=np.float32), dtype=float, device=self.device)

    def drain(self):
        """The rows since the last drain, copied to the host at once, as [(time, {name: values})];
        the buffer is empty after. Probe pressures become each step's (``StepPressure``)."""
        count = len(self._clock)
        if count == 0:
            return []
        host = self._rows[:count].numpy().astype(float)
        out = []
        for (time, started), row in zip(self._clock, host):
            values = {name: row[first : first + n] for name, (first, n) in self.columns.items()}
            if N.PROBE_PRESSURE in values:
                values[N.PROBE_PRESSURE] = self._step_pressure(time, started, values[N.PROBE_PRESSURE])
            out.append((time, values))
        self._clock = []
        return out

    def discard(self):
        """Drop the rows since the last drain (a retry goes back to the last frame)."""
        self._clock = []
