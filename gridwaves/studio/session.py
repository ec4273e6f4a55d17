"""The studio's live run: a solver stepping in its own thread, steered by the user.

The studio reaches the simulation through this module only. It steps a
``gridwaves.Simulation`` as ``Simulation.run`` does (the step sizes of ``gridwaves run``,
frames landed on exactly), one step at a time, and adds:

- a gate before each step that holds the loop while paused: the solver waits for the
  user, never for a browser;
- wave edits through ``LiveControl.submit``: checked by the case schema, applied from
  the next step and written into the replay case that ``export`` writes;
- the latest frame as a ``Snapshot`` that the view takes when it is ready (it may skip
  frames);
- recording to NetCDF through the simulation's own output (``Simulation.add_output``).
"""

from __future__ import annotations

import copy
import math
import threading
import time as _time
import traceback
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..case import Case, validate_raw
from ..control import LiveControl
from ..errors import SimulationUnstable, UserError
from ..schedules import Seconds, tolerance
from ..simulation import Simulation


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
    """

    serial: int
    time: float
    step_index: int
    eta: np.ndarray
    velocity: tuple
    indicator: np.ndarray
    particles: dict | None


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
        from ..device import device_description

        self.backend = backend
        self.sim = self._simulation(case, device)
        self.device = self.sim.device
        self.device_name = device_description(self.device)
        self.case = self.sim.case
        self.control = LiveControl(None, self.case)
        self.tables = list(self.control.current)  # the wave list as edited (in force from the next step)
        self.recording = None  # the FileOutput being written, or None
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

    def _simulation(self, case, device):
        sim = Simulation(case, self.backend, device)
        sim.add_callback(self._publish, every="frame")
        return sim

    # ---- what the studio reads -------------------------------------------------------

    @property
    def time(self):
        return self.sim.time

    @property
    def step_index(self):
        return self.sim.step_index

    @property
    def waves(self):
        """The wave tables as edited, in force from the next step (resolved, as the case stores them)."""
        with self._lock:
            return copy.deepcopy(self.tables)

    @property
    def solver_waves(self):
        """The ``Wave`` objects the solver steps with now."""
        return self.sim.waves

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
            if self.status.startswith(("finished", "stopped")):
                return
            self._playing, self.status, self._frames_to_go = playing, status, frames
            self._lock.notify_all()

    # ---- the waves -------------------------------------------------------------------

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
        table["start_time"] = round(self.sim.time, 6)  # its crest sets off now, from x_shoal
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
        """Write frames to NetCDF file ``path`` as ``gridwaves run`` does: the state at the next step, then
        every frame."""
        with self._lock:
            self.stop_recording()
            self.recording = self.sim.add_output(path, command=f"gridwaves studio {self.case.path or self.case.name}")
            self.control.output = path  # each change goes into its history too

    def stop_recording(self):
        """Stop writing; returns the file's path, or None when none was being written."""
        with self._lock:
            output, self.recording, self.control.output = self.recording, None, None
            if output is None:
                return None
            self.sim.remove_output(output)
            return output.path

    # ---- the solver thread -----------------------------------------------------------

    def _loop(self):
        import warp as wp

        while True:
            try:
                with wp.ScopedDevice(self.device):
                    self._publish(self.sim)  # the state at hand, before any step
                    self._run()
                self._finish(f"finished at t = {self.sim.time:.4g} s; restart to run again")
            except _Interrupt:
                pass
            except (SimulationUnstable, UserError) as exc:
                self._finish(f"stopped: {exc}; restart to run again")
            except Exception:  # noqa: BLE001 (a bug: said on the page and in the terminal; the page stays up)
                traceback.print_exc()
                self._finish("stopped by an internal error (a bug in gridwaves; the terminal shows it)")
            with self._lock:
                while not (self._restart or self._closed):
                    self._lock.wait()
                if self._closed:
                    return
                self._begin_again()

    def _run(self):
        """``Simulation.run`` to the case's duration, a step at a time: the waves' edits first
        (they may change the stable step), then the step towards the next frame."""
        sim, spec = self.sim, self.case.spec
        end = spec.time.duration
        while sim.time < end - tolerance(end):
            self._gate()
            with self._lock:
                self.control(sim)
            target = min(end, Seconds(spec.output.interval).next_time(sim.time))
            sim.step(towards=target)

    def _finish(self, status):
        with self._lock:
            self._playing, self.status = False, status
            self.stop_recording()

    def _begin_again(self):
        """Back to t = 0 with the current waves: the run the replay of an export starts from."""
        self.stop_recording()
        raw = {**self.case.spec.model_dump(mode="json", exclude_none=True), "wave": self.tables}
        self.case = Case(validate_raw(raw, "the studio's case"), self.case.path, raw)
        self.sim = self._simulation(self.case, self.device)
        self.control = LiveControl(None, self.case)
        self.tables = list(self.control.current)
        self._restart, self._frames_to_go, self._left_gate = False, 0, None
        self.status = "playing" if self._playing else "paused"

    def _gate(self):
        with self._lock:
            if self._left_gate is not None:
                self._step_walls.append(_time.perf_counter() - self._left_gate)
            while not (self._playing or self._frames_to_go > 0 or self._restart or self._closed):
                self._lock.wait()
            if self._restart or self._closed:
                raise _Interrupt
            self._left_gate = _time.perf_counter()

    def _publish(self, sim):
        particles = None
        if self.show_particles:
            particles = {k: np.array(v) for k, v in sim.particles().items()}
        with self._lock:
            self._published += 1
            # copies: on the CPU the solver's arrays are shared and change with the next step
            self.latest = Snapshot(self._published, sim.time, sim.step_index, np.array(sim.eta()),
                                   tuple(np.array(a) for a in sim.velocity()), np.array(sim.indicator()),
                                   particles)  # fmt: skip
            if self._frames_to_go > 0 and sim.time > 0:
                self._frames_to_go -= 1
                if self._frames_to_go == 0 and not self._playing:
                    self.status = "paused"
