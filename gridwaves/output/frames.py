"""A simulation's NetCDF output: frames on a time schedule, gauge and probe samples after every step.

``FileOutput`` is what ``Simulation.add_output`` attaches. It reads the simulation's
fields (which the simulation reads from the solver once per state, however many
outputs and callbacks ask) and hands them to ``NetCDFWriter``, with the diagnostics of
the steps since its previous frame.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..schedules import Seconds
from .netcdf import NetCDFWriter
from .series import SeriesSampler, series_variables


def collect_frame(sim, fields):
    """The arrays of one output frame, in solver order, from a ``Simulation``."""
    frame = {}
    if {"eta", "h", "phi"} & set(fields):
        frame["eta"], frame["h"], frame["surface_crossings"] = sim.surface_fields()
        if "phi" in fields:
            frame["phi"] = sim.indicator()
    if "velocity" in fields:
        frame["u"], frame["v"], frame["w"] = sim.velocity()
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
        series: sample the case's gauges and probes after every step (``gridwaves.output.series``).
    """

    def __init__(self, sim, path, fields, interval, resume=None, command=None, series=True):
        self.path = Path(path)
        self.fields = tuple(fields)
        self.interval = interval
        self.schedule = Seconds(interval)
        self._command = command
        self._series = series
        self.sampler = SeriesSampler(sim.case) if series and series_variables(sim.case) else None
        self.writer = self._writer(sim, resume)
        self.frames_written = 0 if resume is None else resume["frame"]
        self.last_time = math.nan
        self._dts, self._iterations = [], []

    def _writer(self, sim, resume=None):
        import warp as wp

        from ..device import device_description

        device = sim.device if isinstance(sim.device, str) else device_description(sim.device)
        return NetCDFWriter(self.path, sim.case, sim.backend, device, self.fields, warp_version=wp.config.version,
                            command=self._command, resume=resume, series=self._series)  # fmt: skip

    def restart(self, sim):
        """The same output begun again at t = 0 (the file is replaced)."""
        return FileOutput(sim, self.path, self.fields, self.interval, command=self._command, series=self._series)

    def after_step(self, sim, dt, stats):
        self._dts.append(dt)
        if "iterations" in stats:
            self._iterations.append(stats["iterations"])
        self.sample_series(sim)

    def sample_series(self, sim):
        """Buffer the gauges' and probes' values now (after every step, and at t = 0)."""
        if self.sampler is not None:
            self.writer.sample_series(sim.time, self.sampler(sim))

    def write(self, sim):
        """Append the simulation's current state as a frame."""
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
        self.writer.write_frame(sim.time, collect_frame(sim, self.fields), diagnostics, particles)
        self._dts, self._iterations = [], []
        self.frames_written += 1
        self.last_time = sim.time

    def state(self):
        """Where the file stands and the step statistics since its last frame (JSON-ready)."""
        return {"position": self.writer.position(), "frames_written": self.frames_written,
                "last_time": self.last_time, "dts": list(self._dts), "iterations": list(self._iterations)}  # fmt: skip

    def load_stats(self, state):
        """Take the counters of a ``state()`` (the file position is the writer's own, from ``resume``)."""
        self.frames_written = state["frames_written"]
        self.last_time = state["last_time"]
        self._dts, self._iterations = list(state["dts"]), list(state["iterations"])

    def restore(self, state, note):
        """Go back to a ``state()`` (a retry); ``note`` goes into the file's history."""
        self.writer.rewind(state["position"], note)
        self.load_stats(state)
