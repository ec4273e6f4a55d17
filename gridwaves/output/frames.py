"""A simulation's NetCDF output: frames on a time schedule, the series (gauges, probes, loads) after every step.

``FileOutput`` is what ``Simulation.add_output`` attaches, once per output of the case
(``[[output]]``). It reads the simulation's fields (which the simulation reads from the
solver once per state, however many outputs and callbacks ask) and hands them to
``NetCDFWriter``, with the diagnostics of the steps since its previous frame. An output
with ``average`` sums its fields over every step (weighted by the step's length, where
they are defined) and writes their means over its interval.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..schedules import Seconds
from .netcdf import NetCDFWriter
from .series import StepPressure, series_variables
from .series_rows import SeriesRows


def collect_frame(sim, fields):
    """The arrays of one output frame, in solver order, from a ``Simulation``."""
    frame = {}
    if {"eta", "h", "phi"} & set(fields):
        frame["eta"], frame["h"], frame["surface_crossings"] = sim.surface_fields()
        if "phi" in fields:
            frame["phi"] = sim.indicator()
    if "velocity" in fields:
        frame["u"], frame["v"], frame["w"] = sim.velocity()
    if "face_velocity" in fields:
        frame["u_face"], frame["v_face"], frame["w_face"] = sim.face_velocity()
    if "pressure" in fields:
        frame["pressure"] = sim.pressure()
    return frame


class FileOutput:
    """Frames of a simulation in one NetCDF file (docs/output_format.md).

    Args:
        sim: the ``Simulation``.
        path: the file; replaced unless ``resume`` is given.
        fields: names from output.fields.
        interval: simulated seconds between frames; steps land on them.
        resume: a writer ``position()`` from a checkpoint, to continue that file.
        command: the command line for the file's ``history``.
        series: sample the case's gauges, probes and loads after every step (``gridwaves.output.series``).
        window: the (x, y, z) index ranges of the cells written (``gridwaves.output.windows``); None: all.
        average: write each frame's means over the steps of its interval.
    """

    def __init__(self, sim, path, fields, interval, resume=None, command=None, series=True, window=None,
                 average=False):  # fmt: skip
        self.path = Path(path)
        self.fields = tuple(fields)
        self.interval = interval
        self.schedule = Seconds(interval)
        self._command = command
        self._series = series
        self.window = window
        self.average = average
        self.sampler = SeriesRows(sim.case, sim.device) if series and series_variables(sim.case) else None
        self._sums = {}  # an averaged output's integrals over its interval so far: name -> (sum of a dt, sum of dt)
        self._since = sim.time
        self._step_pressure = StepPressure()
        self.writer = self._writer(sim, resume)
        self.frames_written = 0 if resume is None else resume["frame"]
        self.last_time = math.nan
        self._dts, self._iterations = [], []

    def _writer(self, sim, resume=None):
        import warp as wp

        from ..device import device_description

        device = sim.device if isinstance(sim.device, str) else device_description(sim.device)
        return NetCDFWriter(self.path, sim.case, sim.backend, device, self.fields, warp_version=wp.config.version,
                            command=self._command, resume=resume, series=self._series, window=self.window,
                            average=self.average)  # fmt: skip

    def restart(self, sim):
        """The same output begun again at t = 0 (the file is replaced)."""
        return FileOutput(sim, self.path, self.fields, self.interval, command=self._command, series=self._series,
                          window=self.window, average=self.average)  # fmt: skip

    def after_step(self, sim, dt, stats):
        self._dts.append(dt)
        if "iterations" in stats:
            self._iterations.append(stats["iterations"])
        self.sample_series(sim)
        if self.average:
            self._accumulate(sim, dt)

    def _accumulate(self, sim, dt):
        if self._since is None:
            self._since = sim.time - dt
        frame = collect_frame(sim, self.fields)
        if "pressure" in frame:
            frame["pressure"] = self._step_pressure(sim.time, sim.frame_started, frame["pressure"])
        for name in self.writer.variables:
            a = self.writer.cut(name, frame[name]).astype(float)
            defined = np.isfinite(a)
            total, weight = self._sums.get(name, (0.0, 0.0))
            self._sums[name] = (total + np.where(defined, a * dt, 0.0), weight + np.where(defined, dt, 0.0))

    def _means(self, sim):
        """The averaged frame: each field's mean over the interval (NaN where never defined);
        the current state where no step was taken (frame 0)."""
        if not self._sums:
            return collect_frame(sim, self.fields), None
        frame = {}
        for name, (total, weight) in self._sums.items():
            with np.errstate(invalid="ignore", divide="ignore"):
                frame[name] = np.where(weight > 0, total / np.where(weight > 0, weight, 1.0), np.nan)
        return frame, self._since

    def sample_series(self, sim):
        """Record the series' values now on the device (after every step, and at t = 0)."""
        if self.sampler is not None:
            self.sampler.record(sim)

    def _hand_series_over(self):
        """Give the writer the series' rows since the last frame (one copy from the device)."""
        if self.sampler is not None:
            for time, values in self.sampler.drain():
                self.writer.sample_series(time, values)

    def write(self, sim):
        """Append the simulation's current state as a frame."""
        self._hand_series_over()  # first: a frame that fails to write keeps them for its checkpoint
        dts, iterations = self._dts, self._iterations
        diagnostics = sim.diagnostics()
        diagnostics.update(
            steps=sim.step_index,
            dt_mean=float(np.mean(dts)) if dts else math.nan,
            dt_min=float(np.min(dts)) if dts else math.nan,
            solver_iterations=float(np.mean(iterations)) if iterations else math.nan,
            solver_iterations_max=float(np.max(iterations)) if iterations else math.nan,
            wall_clock=sim.wall_clock(),
            retries=sim.retries,
        )
        particles = sim.particles() if "particles" in self.fields else None
        if self.average:
            frame, since = self._means(sim)
            self.writer.write_frame(sim.time, frame, diagnostics, since=since, cut_already=since is not None)
        else:
            self.writer.write_frame(sim.time, collect_frame(sim, self.fields), diagnostics, particles)
        self._sums, self._since = {}, sim.time
        self._dts, self._iterations = [], []
        self.frames_written += 1
        self.last_time = sim.time

    def position(self):
        """The writer's ``position()`` (for checkpoints), the series' rows since the last frame in it."""
        self._hand_series_over()
        return self.writer.position()

    def state(self):
        """Where the file stands and the step statistics since its last frame (JSON-ready)."""
        return {"position": self.position(), "frames_written": self.frames_written,
                "last_time": self.last_time, "dts": list(self._dts), "iterations": list(self._iterations)}  # fmt: skip

    def load_stats(self, state):
        """Take the counters of a ``state()`` (the file position is the writer's own, from ``resume``)."""
        self.frames_written = state["frames_written"]
        self.last_time = state["last_time"]
        # an average begins again with the next step: the steps summed before are not in the state
        self._sums, self._since = {}, None
        self._dts, self._iterations = list(state["dts"]), list(state["iterations"])

    def restore(self, state, note):
        """Go back to a ``state()`` (a retry); ``note`` goes into the file's history."""
        if self.sampler is not None:
            self.sampler.discard()
        self.writer.rewind(state["position"], note)
        self.load_stats(state)
