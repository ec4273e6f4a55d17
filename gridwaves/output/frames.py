"""A simulation's NetCDF output: frames on a time schedule, the series (gauges, probes, loads) after every step.

``FileOutput`` is what ``Simulation.add_output`` attaches, once per output of the case
(``[[output]]``). It reads the simulation's fields (which the simulation reads from the
solver once per state, however many outputs and callbacks ask) and hands them to
``NetCDFWriter``, with the diagnostics of the steps since its previous frame. An output
with ``average`` sums its fields over every step (weighted by the step's length, where
they are defined) and writes their means over its interval.

A frame is taken as host arrays and written on the writer thread
(``gridwaves.output.background``) while the run steps on; on a Warp device its fields are
snapshotted there in file order and copied to the host beside the steps
(``gridwaves.output.host_copies``). ``position()``, and so every checkpoint, waits for the
frames handed over before it, and a checkpoint keeps the frames a failed write left
unwritten (``state()``, ``held_arrays()``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..schedules import Seconds
from .background import Frame, Lane, on_writer, series_from_json, series_to_json
from .netcdf import NetCDFWriter
from .series import StepPressure, series_variables
from .series_rows import SeriesRows


def collect_frame(sim, fields, on_device=False):
    """The arrays of one output frame, in solver order, from a ``Simulation``; with
    ``on_device``, Warp arrays on the device where the solver holds them there."""
    frame = {}
    if {"eta", "h", "phi"} & set(fields):
        frame["eta"], frame["h"], frame["surface_crossings"] = sim.surface_fields(on_device)
        if "phi" in fields:
            frame["phi"] = sim.indicator(on_device)
    if "velocity" in fields:
        frame["u"], frame["v"], frame["w"] = sim.velocity(on_device)
    if "face_velocity" in fields:
        frame["u_face"], frame["v_face"], frame["w_face"] = sim.face_velocity()
    if "pressure" in fields:
        frame["pressure"] = sim.pressure(on_device)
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
        self.schedule = Seconds(interval)
        self._command = command
        self._series = series
        self.window = window
        self.average = average
        self.sampler = SeriesRows(sim.case, sim.device) if series and series_variables(sim.case) else None
        self._sums = {}  # an averaged output's integrals over its interval so far: name -> (sum of a dt, sum of dt)
        self._since = sim.time
        self._step_pressure = StepPressure()
        self.writer = on_writer(self._writer, sim, resume)  # every NetCDF call is made on the writer thread
        self._lane = Lane(self._write_frame)
        self._copies = None  # device snapshots and host copies of the frames (a solver on a Warp device)
        if not isinstance(sim.device, str) and not average:
            from .host_copies import HostCopies

            self._copies = HostCopies(sim.device, self.writer.window)
        # the series rows since the last frame
        self._rows = [] if resume is None else series_from_json(resume.get("pending_series", ()))
        # frames taken: written, queued for the writer, or held after a failed write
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
        self._lane.drop()
        return FileOutput(sim, self.path, self.fields, self.schedule.interval, command=self._command,
                          series=self._series, window=self.window, average=self.average)  # fmt: skip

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
        """Take the series' rows since the last frame off the device (one copy)."""
        if self.sampler is not None:
            self._rows += series_from_json(self.sampler.drain())

    def write(self, sim):
        """Take the simulation's current state as a frame; the writer thread appends it to the file.

        Raises:
            OutputError: an earlier frame could not be written (this one is not taken).
        """
        self.write_held()  # frames a failed write held, once its error was raised: first, in order
        self._hand_series_over()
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
        if particles is not None:
            particles = {k: _own(particles[k]) for k in ("position", "velocity")}
        copies = None
        if self.average:
            frame, since = self._means(sim)
        else:
            frame, since = collect_frame(sim, self.fields, on_device=self._copies is not None), None
            on_device = {name: frame[name] for name in self.writer.variables if _on_device(frame[name])}
            if on_device:
                copies = self._copies.take(on_device)
        on_host = [name for name in self.writer.variables if copies is None or name not in copies.fields]
        frame = {name: _own(frame[name]) for name in on_host}
        self._lane.submit(Frame(sim.time, frame, diagnostics, self._rows, particles, since, since is not None, copies))
        self._rows = []
        self._sums, self._since = {}, sim.time
        self._dts, self._iterations = [], []
        self.frames_written += 1
        self.last_time = sim.time

    def _write_frame(self, frame):
        """Write one ``Frame`` (on the writer thread)."""
        frame.arrive()
        self.writer.write_frame(frame.time, frame.fields, frame.diagnostics, frame.series, frame.particles,
                                since=frame.since, cut_already=frame.cut_already,
                                file_order=frame.file_order)  # fmt: skip
        frame.release()

    def write_held(self):
        """Hand the frames a failed write held over again (the run goes on), first, in order.

        Raises:
            OutputError: a failed write not yet told (the frames stay held).
        """
        self._lane.raise_failure()
        self._lane.resubmit()

    def drain(self):
        """Wait until the frames taken are in the file.

        Raises:
            OutputError: one could not be written (it and the later ones are held).
        """
        self._lane.drain()

    def wait(self):
        """Wait until the frames taken are in the file or held by a failed write (no error raised)."""
        self._lane.wait()

    def writer_seconds(self):
        """The writer thread's seconds per frame written so far (``gridwaves bench``)."""
        return list(self._lane.seconds)

    def position(self):
        """The writer's ``position()`` once the frames taken are written, and the series' rows
        since the last frame (for checkpoints; JSON-ready)."""
        self.drain()
        self._hand_series_over()
        return {**self.writer.position(), "pending_series": series_to_json(self._rows)}

    def state(self):
        """Where the file stands, the step statistics since its last frame, and the frames
        a failed write held (their arrays: ``held_arrays()``); JSON-ready."""
        position = self.position()  # first: the held frames are complete once the writer has taken every frame
        for frame in self._lane.held:
            frame.arrive()
        return {"position": position, "frames_written": self.frames_written,
                "last_time": self.last_time, "dts": list(self._dts), "iterations": list(self._iterations),
                "held": [frame.meta() for frame in self._lane.held]}  # fmt: skip

    def held_arrays(self):
        """The arrays of the held frames of ``state()``: ``"<k>/<name>"`` for the k-th frame."""
        for frame in self._lane.held:
            frame.arrive()
        return {f"{k}/{name}": a for k, frame in enumerate(self._lane.held) for name, a in frame.arrays().items()}

    def load_stats(self, state, arrays=None):
        """Take the counters and held frames of a ``state()`` (the file position is the writer's
        own, from ``resume``); ``arrays``: its ``held_arrays()``."""
        self.frames_written = state["frames_written"]
        self.last_time = state["last_time"]
        # an average begins again with the next step: the steps summed before are not in the state
        self._sums, self._since = {}, None
        self._dts, self._iterations = list(state["dts"]), list(state["iterations"])
        arrays = arrays or {}
        self._lane.held = [Frame.from_saved(meta, {name.split("/", 1)[1]: a for name, a in arrays.items()
                                                   if name.split("/", 1)[0] == str(k)})
                           for k, meta in enumerate(state.get("held", ()))]  # fmt: skip

    def restore(self, state, note):
        """Go back to a ``state()`` (a retry); ``note`` goes into the file's history."""
        if self.sampler is not None:
            self.sampler.discard()
        self._lane.drop()  # frames held behind a failed write come after the state: they are taken again
        on_writer(self.writer.rewind, state["position"], note)
        self._rows = series_from_json(state["position"].get("pending_series", ()))
        self.load_stats(state)


def _on_device(a):
    import warp as wp

    return isinstance(a, wp.array)


def _own(a):
    """``a`` as an array of its own: a view (of a solver's buffer on the CPU) is copied, as
    the next step changes what it shows while the frame waits for the writer."""
    a = np.asarray(a)
    return a if a.base is None and a.flags.writeable else a.copy()
