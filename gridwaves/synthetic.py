"""Output files from a prescribed free surface: the real writer and time loop, no solver.

``PrescribedSolver`` implements the solver interface (``gridwaves.solvers.Solver``) from
a function of time and position that gives the free-surface indicator (negative in
water), so ``write_run`` produces a file exactly as ``gridwaves run`` would, with a
surface whose crest speed, breaking point or front position is known. The tests of
the writer and of ``gridwaves.analysis`` use it, and it gives the postprocess scripts
something to read before a solver has run.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from .loads import body_names
from .simulation import Simulation


def cell_centres(case):
    """(x, y, z) cell-centre coordinates of the case's grid (m); y = [0] in 2D."""
    dom = case.spec.domain
    nx, ny, nz = dom.shape
    h = dom.cell_size
    y = (np.arange(ny) + 0.5) * h if dom.dimensions == 3 else np.zeros(1)
    return (np.arange(nx) + 0.5) * h, y, (np.arange(nz) + 0.5) * h


class PrescribedSolver:
    """A stand-in solver whose water is given by ``indicator(t, x, y, z)``.

    Args:
        case: the ``Case`` whose grid the fields are sampled on.
        indicator: function of time (s) and broadcastable x, y, z arrays (m) returning
            the indicator, negative in water.
        dt: the step it asks for (s); default the case's time.max_dt.
        step_delay: wall-clock seconds each step sleeps, to imitate a slow solver.
    """

    waves = ()

    def __init__(self, case, indicator, dt=None, step_delay=0.0):
        self.case = case
        self.time = 0.0
        self.step_index = 0
        self._indicator = indicator
        self._dt = dt or case.spec.time.max_dt
        self._delay = step_delay
        x, y, z = cell_centres(case)
        self._x, self._y, self._z = x[:, None, None], y[None, :, None], z[None, None, :]
        h = case.spec.domain.cell_size
        self._cell_volume = h**case.spec.domain.dimensions

    def stable_dt(self):
        return self._dt

    def step(self, dt):
        if self._delay:
            _time.sleep(self._delay)
        self.time += dt
        self.step_index += 1
        return {"iterations": 1}

    def health(self):
        return None

    def state(self):
        """Time and step count are the whole state: the surface is a function of time."""
        return {"time": self.time, "step_index": self.step_index}

    def restore(self, state):
        self.time, self.step_index = float(state["time"]), int(state["step_index"])

    def set_waves(self, waves):
        """The surface is prescribed: there are no waves to change."""

    def indicator(self):
        shape = (self._x.size, self._y.size, self._z.size)
        return np.broadcast_to(self._indicator(self.time, self._x, self._y, self._z), shape).astype(np.float32)

    # on_device is taken and ignored: there is no device, and NumPy is what the series upload

    def indicator_columns(self, xy, on_device=False):
        return np.asarray(self._indicator(self.time, xy[:, :1], xy[:, 1:2], self._z[0, 0][None, :]), dtype=float)

    def velocity(self, on_device=False):
        """At rest in the water, NaN in the air, as a solver reports it."""
        still = np.where(self.indicator() < 0, 0.0, np.nan).astype(np.float32)
        return still, still.copy(), still.copy()

    def pressure(self, on_device=False):
        return np.zeros(self.indicator().shape, dtype=np.float32)

    def start_frame(self):
        """Nothing to average: the pressure is zero."""

    def obstacle_loads(self, on_device=False):
        """No pressure, so no load."""
        return np.zeros((len(body_names(self.case)), 2, 3))

    def particles(self):
        """One particle at the centre of every wet cell, its id the cell's index."""
        wet = self.indicator() < 0
        cells = np.nonzero(wet)
        position = np.stack([self._x[:, 0, 0][cells[0]], self._y[0, :, 0][cells[1]], self._z[0, 0][cells[2]]], axis=1)
        return {"position": position, "velocity": np.zeros_like(position), "id": np.flatnonzero(wet)}

    def diagnostics(self):
        wet = int(np.count_nonzero(self.indicator() < 0))
        return dict(water_volume=wet * self._cell_volume, kinetic_energy=0.0, max_speed=0.0, particle_count=wet)


def write_run(path, case, indicator, backend="grid", dt=None, on_frame=(), step_delay=0.0, checkpoint=None,
              checkpoint_every=0, resume=None):  # fmt: skip
    """Run ``PrescribedSolver`` through ``gridwaves.Simulation`` into ``path``.

    Args:
        on_frame: callables ``f(sim)`` (or one) called every frame, as ``add_callback`` does.
        checkpoint: the checkpoint file, as ``gridwaves run`` keeps it: written every
            ``checkpoint_every`` frames (0: never) and when a frame cannot be written.
        resume: a loaded checkpoint (``gridwaves.checkpoint.load_checkpoint``) to continue
            ``path`` from.

    Returns:
        The path written.
    """
    from .run import Checkpoints
    from .schedules import Frames

    sim = Simulation(case, backend, solver=PrescribedSolver(case, indicator, dt, step_delay))
    output = sim.add_output(path, resume=None if resume is None else resume["meta"]["writer"],
                            command="gridwaves.synthetic.write_run")  # fmt: skip
    if resume is not None:
        sim.resume(resume)
    for fn in (on_frame,) if callable(on_frame) else on_frame:
        sim.add_callback(fn, every="frame")
    if checkpoint is None:
        sim.run(load=False)
        return path
    checkpoints = Checkpoints(checkpoint, output)
    if checkpoint_every:
        sim.add_callback(checkpoints, every=Frames(checkpoint_every))
    checkpoints.run(sim)
    return path


def solitary_surface(level, height, depth, speed, x0, direction=0.0, origin=(0.0, 0.0)):
    """Indicator of a solitary wave whose crest runs at ``speed``.

    eta = height sech^2(A (x' - x0 - speed t)) with A = sqrt(3 height / (4 depth^3)),
    x' the distance along ``direction`` (degrees) from ``origin``.
    """
    a = math.sqrt(3.0 * height / (4.0 * depth**3))
    c, s = math.cos(math.radians(direction)), math.sin(math.radians(direction))

    def indicator(t, x, y, z):
        along = (x - origin[0]) * c + (y - origin[1]) * s
        return z - level - height / np.cosh(a * (along - x0 - speed * t)) ** 2

    return indicator
