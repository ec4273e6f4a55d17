"""The studio's live run: a solver stepping in its own thread, steered by the user.

The studio reaches the simulation through this module only. It runs the case with the
time loop of ``gridwaves.simulation.run``, so its steps are those of ``gridwaves run``
(the same step sizes, frames landed on exactly), and adds:

- a gate before each step that holds the loop while paused: the solver waits for the
  user, never for a browser;
- wave edits through ``LiveControl.submit``: checked by the case schema, applied from
  the next step and written into the replay case that ``export`` writes;
- the latest frame as a ``Snapshot`` that the view takes when it is ready (it may skip
  frames);
- recording to NetCDF through ``NetCDFWriter``, from the next frame on.
"""

from __future__ import annotations

import copy
import math
import threading
import time as _time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..case import Case, validate_raw
from ..control import LiveControl
from ..errors import SimulationUnstable, UserError
from ..simulation import make_solver, run
from ..waves import load_waves


@dataclass(frozen=True)
class Snapshot:
    """One frame as the view draws it (host arrays, owned by the snapshot).

    Attributes:
        serial: counts the frames published since the session began.
        time: simulated time (s).
        step_index: steps taken.
        eta: (nx, ny) surface elevation above still water (m), NaN where dry.
        velocity: (u, v, w), each (nx, ny, nz) in m/s, NaN in air and solids.
        indicator: (nx, ny, nz) free-surface indicator, < 0 in water.
        particles: "position" and "velocity" (N, 3) arrays, or None when not asked for.
        waves: the wave tables in force at this frame.
    """

    serial: int
    time: float
    step_index: int
    eta: np.ndarray
    velocity: tuple
    indicator: np.ndarray
    particles: dict | None
    waves: tuple


class Recorder:
    """The loop's writer: passes frames to a ``NetCDFWriter`` while recording, drops them otherwise."""

    def __init__(self):
        self.writer = None

    def start(self, path, case, backend, device_name):
        import warp as wp

        from ..output.netcdf import NetCDFWriter

        self.writer = NetCDFWriter(path, case, backend, device_name, case.spec.output.fields,
                                   warp_version=wp.config.version, command=f"gridwaves studio {case.path or case.name}")  # fmt: skip

    def stop(self):
        """Stop recording; returns the file's path, or None when none was being written."""
        writer, self.writer = self.writer, None
        return None if writer is None else writer.path

    def sample_gauges(self, time, eta):
        if self.writer is not None:
            self.writer.sample_gauges(time, eta)

    def write_frame(self, time, frame, diagnostics, particles=None):
        if self.writer is not None:
            self.writer.write_frame(time, frame, diagnostics, particles)

    def position(self):
        return None if self.writer is None else self.writer.position()

    def rewind(self, position, note):
        if self.writer is not None:
            self.writer.rewind(position, note)


class _Interrupt(Exception):
    """Raised in the gate to leave the time loop (restart or close)."""


class Session:
    """A case running under the user's control.

    Args:
        case: the ``Case``.
        backend: "grid" or "sph".
        device: Warp device name (None: the first GPU, else the CPU).

    The loop starts paused. Every public method may be called from any thread.
    """

    def __init__(self, case, backend="grid", device=None):
        import warp as wp

        from ..device import device_description, resolve_device

        self.backend = backend
        self.device = resolve_device(device)
        self.device_name = device_description(self.device)
        self.case = case
        with wp.ScopedDevice(self.device):
            self.solver = make_solver(case, backend, self.device)
        self._initial = self.solver.state()
        self.control = LiveControl(None, case)
        self.tables = list(self.control.current)  # the wave list as edited (in force from the next step)
        self.recorder = Recorder()
        self.show_particles = False
        self.latest = None
        self.status = "paused"
        self._lock = threading.Condition()
        self._playing = False
        self._frames_to_go = 0
        self._restart = self._closed = False
        self._published = 0
        self._step_walls = deque(maxlen=100)
        self._left_gate = None
        self._thread = threading.Thread(target=self._loop, name="gridwaves-solver", daemon=True)
        self._thread.start()

    # ---- what the studio reads -------------------------------------------------------

    @property
    def time(self):
        return self.solver.time

    @property
    def step_index(self):
        return self.solver.step_index

    @property
    def waves(self):
        """The wave tables as edited, in force from the next step (resolved, as the case stores them)."""
        with self._lock:
            return copy.deepcopy(self.tables)

    @property
    def solver_waves(self):
        """The ``Wave`` objects the solver steps with now."""
        return tuple(self.solver.waves)

    @property
    def playing(self):
        return self._playing

    def steps_per_second(self):
        """Solver steps per wall-clock second over the last steps taken (pauses excluded), or NaN."""
        walls = list(self._step_walls)
        return len(walls) / sum(walls) if walls and sum(walls) > 0 else math.nan

    # ---- steering --------------------------------------------------------------------

    def play(self):
        self._set(playing=True, status="playing")

    def pause(self):
        self._set(playing=False, status="paused")

    def step_frame(self):
        """Run to the next output frame, then pause."""
        self._set(playing=False, status="stepping one frame", frames=1)

    def reset(self):
        """Start again from t = 0 with the current waves (recording stops)."""
        with self._lock:
            self._restart = True
            self._lock.notify_all()

    def close(self):
        with self._lock:
            self._closed = True
            self._lock.notify_all()
        self._thread.join(timeout=30)

    def _set(self, playing, status, frames=0):
        with self._lock:
            if self.status.startswith(("finished", "unstable")):
                return
            self._playing, self.status, self._frames_to_go = playing, status, frames
            self._lock.notify_all()

    # ---- the waves -------------------------------------------------------------------

    def edit_wave(self, index, **params):
        """Change parameters of wave ``index`` from the next step; a value of None restores the default.

        Raises:
            UserError: no such wave, or the schema's message; nothing changes.
        """
        with self._lock:
            tables = copy.deepcopy(self.tables)
            self._check_index(index, tables)
            for key, value in params.items():
                if value is None:
                    tables[index].pop(key, None)
                else:
                    tables[index][key] = value
            return self._submit(tables)

    def replace_wave(self, index, table):
        """Put ``table`` (every key of the wave) in place of wave ``index`` from the next step.

        Raises:
            UserError: no such wave, or the schema's message; nothing changes.
        """
        with self._lock:
            tables = copy.deepcopy(self.tables)
            self._check_index(index, tables)
            tables[index] = dict(table)
            return self._submit(tables)

    def add_wave(self, table=None):
        """Add a wave from the next step: ``table``, or a copy of the last wave (or a small swell)
        starting now; returns its index."""
        with self._lock:
            if table is None:
                table = self._new_wave()
            self._submit(copy.deepcopy(self.tables) + [dict(table)])
            return len(self.tables) - 1

    def remove_wave(self, index):
        with self._lock:
            tables = copy.deepcopy(self.tables)
            self._check_index(index, tables)
            del tables[index]
            self._submit(tables)

    def _new_wave(self):
        spec = self.case.spec
        if self.tables:
            table = copy.deepcopy(self.tables[-1])
        else:
            depth = max(spec.water.level, spec.domain.cell_size)
            table = {"height": round(0.25 * depth, 6), "celerity": round(math.sqrt(spec.domain.gravity * depth), 6),
                     "x_shoal": round(0.1 * spec.domain.length, 6)}  # fmt: skip
        table["name"] = f"wave{len(self.tables)}"
        table["start_time"] = round(self.solver.time, 6)  # its crest sets off now, from x_shoal
        return table

    def _check_index(self, index, tables):
        if not 0 <= index < len(tables):
            raise UserError(f"no wave {index}: there are {len(tables)}")

    def _submit(self, tables):
        self.tables = self.control.submit(tables)
        self._lock.notify_all()
        return copy.deepcopy(self.tables)

    # ---- files -----------------------------------------------------------------------

    def export(self, path):
        """Write the replay case, the case with every change applied so far (``gridwaves run`` replays it)."""
        with self._lock:
            return self.control.write_replay(path)

    def record(self, path):
        """Write every frame from the next one on to NetCDF file ``path``, through the writer of ``gridwaves run``."""
        with self._lock:
            self.recorder.start(path, self.case, self.backend, self.device_name)
            self.control.output = path  # each change goes into its history too

    def stop_recording(self):
        with self._lock:
            self.control.output = None
            return self.recorder.stop()

    @property
    def recording(self):
        return self.recorder.writer is not None

    # ---- the solver thread -----------------------------------------------------------

    def _loop(self):
        import warp as wp

        with wp.ScopedDevice(self.device):
            while True:
                try:
                    run(self.solver, self.case, self.recorder, progress=False, on_frame=self._publish,
                        before_step=[self._gate, self._apply_edits])  # fmt: skip
                    self._finish(f"finished at t = {self.solver.time:.4g} s; restart to run again")
                except _Interrupt:
                    pass
                except (SimulationUnstable, UserError) as exc:
                    self._finish(f"stopped: {exc}; restart to run again")
                with self._lock:
                    while not (self._restart or self._closed):
                        self._lock.wait()
                    if self._closed:
                        return
                    self._begin_again()

    def _finish(self, status):
        with self._lock:
            self._playing, self.status = False, status
            self.stop_recording()

    def _begin_again(self):
        """Back to t = 0 with the current waves: the run the replay of an export starts from."""
        raw = {**self.case.spec.model_dump(mode="json", exclude_none=True), "wave": self.tables}
        self.case = Case(validate_raw(raw, "the studio's case"), self.case.path, raw)
        self.stop_recording()
        self.solver.restore(self._initial)
        self.solver.set_waves(load_waves(self.case))
        self.control = LiveControl(None, self.case)
        self.tables = list(self.control.current)
        self._restart, self._frames_to_go, self._left_gate = False, 0, None
        self.status = "playing" if self._playing else "paused"

    def _gate(self, solver):
        with self._lock:
            if self._left_gate is not None:
                self._step_walls.append(_time.perf_counter() - self._left_gate)
            while not (self._playing or self._frames_to_go > 0 or self._restart or self._closed):
                self._lock.wait()
            if self._restart or self._closed:
                raise _Interrupt
            self._left_gate = _time.perf_counter()

    def _apply_edits(self, solver):
        with self._lock:
            self.control(solver)

    def _publish(self, solver, frame):
        indicator = frame.indicator()
        indicator = np.array(indicator.numpy() if hasattr(indicator, "numpy") else indicator)
        particles = None
        if self.show_particles:
            particles = {k: np.array(v) for k, v in frame.particles().items()}
        with self._lock:
            self._published += 1
            self.latest = Snapshot(self._published, frame.time, solver.step_index, np.array(frame.eta()),
                                   tuple(np.array(a) for a in frame.velocity()), indicator, particles,
                                   tuple(copy.deepcopy(self.control.current)))  # fmt: skip
            if self._frames_to_go > 0:
                self._frames_to_go -= 1
                if self._frames_to_go == 0 and not self._playing:
                    self.status = "paused"
