"""``gridwaves.Simulation``: a case on a backend, advanced by one loop for every solver.

A simulation owns a solver (the interface of ``gridwaves.solvers.Solver``), its
outputs and its callbacks. Everything that happens during a run is a callback with a
schedule (``gridwaves.schedules``): NetCDF frames, gauges, checkpoints, previews, mesh
export, live control, progress, a user's function. The loop

- shortens steps to land exactly on the times of time schedules (output frames among
  them) and on the end of the run, in equal steps (``landing_step``);
- checks the solver's health after every step, and goes back to the last frame with
  half the step when ``max_retries`` allows it;
- keeps a frame clock at the case's output.interval: ``every="frame"`` callbacks, the
  retry point and ``frame_index`` follow it;
- hands the outputs' frames to the writer thread (``gridwaves.output.background``) and
  waits for them at the end of a run, so a run returns with its files complete.

Example (docs/python_api.md)::

    sim = gridwaves.Simulation("cases/dam_break_2d.toml", backend="grid", device="cpu")
    sim.add_callback(lambda s: print(s.time, s.diagnostics()["max_speed"]), every=0.1)
    ds = sim.run(until=0.2)          # an xarray.Dataset of the frames written
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import tempfile
import time as _time
from pathlib import Path

import numpy as np
import pydantic

from .box_fields import BoxFields, extend
from .errors import OutputError, SimulationUnstable, UserError
from .schedules import Frames, Seconds, as_schedule, tolerance


def landing_step(dt, remaining):
    """The step towards a time ``remaining`` s away, ``dt`` the largest allowed: what is left
    in equal steps no longer than ``dt``. Cutting the last step to fit would leave slivers
    of any length, and a sliver asks the SPH pressure solve for 1/dt pressures from a
    cold start (docs/notes/2026-12-21-sph-gpu-studies.md, "the steps that landed on frame
    times")."""
    if remaining <= dt:
        return remaining
    return remaining / math.ceil(remaining / dt * (1.0 - 1e-12))


def as_case(case, overrides=()):
    """A validated ``Case`` from a path, a dict of case tables, or a ``Case``.

    Raises:
        UserError: the file or the tables are not a valid case.
    """
    from .case import Case, apply_override, load_case, parse_override, validate_raw

    if isinstance(case, Case):
        if not overrides:
            return case
        raw = case.spec.model_dump(mode="json", exclude_none=True)
        source, path = str(case.path or case.name), case.path
    elif isinstance(case, dict):
        raw, source, path = _deep_copy(case), "the case tables", None
    elif isinstance(case, (str, Path)):
        return load_case(case, overrides)
    else:
        raise UserError(f"case: give a case file path, a dict of case tables or a Case (got {type(case).__name__})")
    for text in overrides:
        key_path, value = parse_override(text)
        apply_override(raw, key_path, value, text)
    return Case(validate_raw(raw, source), path, raw)


def _deep_copy(obj):
    if isinstance(obj, dict):
        return {k: _deep_copy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_deep_copy(v) for v in obj]
    return obj


def wave_table(wave):
    """A resolved ``Wave`` as a ``[[wave]]`` table of the case format (loads back to the same wave)."""
    from .waves import NO_BREAK

    table = {k: v for k, v in dataclasses.asdict(wave).items() if k != "gravity"}
    table["origin"] = list(wave.origin)
    if abs(wave.x_break) >= NO_BREAK:
        del table["x_break"]
    if math.isinf(wave.crest_width):
        del table["crest_width"]
    if wave.crest_profile is None:
        del table["crest_profile"]
    table["curves"] = {k: [list(p) for p in v] for k, v in wave.curves.items()}
    return table


# keys of a wave table that exclude one another: setting one drops the others
_ALTERNATIVES = {"celerity": ("omega", "omega_dt"), "omega": ("celerity",), "x_break": ("break_time",),
                 "break_time": ("x_break",)}  # fmt: skip


def _one_line(message):
    """A case validation message without its first line (which names the source) on one line."""
    lines = [line.strip() for line in str(message).splitlines()]
    return "; ".join(line for line in (lines[1:] or lines) if line)


class Callback:
    """A function attached to a simulation; ``remove()`` detaches it.

    Attributes:
        fn: the function, called as ``fn(sim)``.
        schedule: when (``gridwaves.schedules``).
        before_step: called before the step size is chosen rather than after a step.
    """

    def __init__(self, sim, fn, schedule, before_step):
        self._sim = sim
        self.fn = fn
        self.schedule = schedule
        self.before_step = before_step

    def remove(self):
        """Detach the callback (removing it twice is harmless)."""
        if self in self._sim._callbacks:
            self._sim._callbacks.remove(self)


class Simulation:
    """A case on a backend, with outputs and callbacks (see the module docstring).

    Args:
        case: a case file path, a dict of case tables, or a validated ``Case``.
        backend: "grid" or "sph".
        device: Warp device or its name ("cpu", "cuda", "cuda:N"); None: the first GPU, else the CPU.
        overrides: ``KEY=VALUE`` strings applied to the case, as ``gridwaves run --set``.
        solver: an already built solver for ``case`` (device and backend are then not used
            to build one), e.g. ``gridwaves.synthetic.PrescribedSolver``.

    Attributes:
        case: the ``Case`` it was built from (wave edits do not change it; ``wave_tables()``
            gives the waves in use).
        backend: the backend name.
        device: the Warp device.
        solver: the backend's solver.
        max_retries: when a step goes bad, go back to the last frame and halve the step up
            to this many times in a row before raising ``SimulationUnstable`` (0: raise at once).
        retries: retries so far.
        frame_index: index of the latest frame of the frame clock (0: the initial state).
        at_frame: whether the current state is a frame of the frame clock.
        frame_started: time (s) of the solver's last ``start_frame()``, where its pressure means begin.

    Raises:
        UserError: an invalid case, backend or device.
    """

    def __init__(self, case, backend="grid", device=None, overrides=(), solver=None):
        from .device import resolve_device
        from .surface import Surface

        self.case = as_case(case, overrides)
        self.backend = backend
        if solver is None:
            self.device = resolve_device(device) if device is None or isinstance(device, str) else device
            self.solver = self._build_solver()
        else:
            self.solver = solver
            self.device = getattr(solver, "device", "cpu")
        self.surface = Surface(self.case, self.device)
        self._base = self.case.spec.model_dump(mode="json", exclude_none=True)
        self._tables = list(self._base.get("wave", []))
        self.frame_interval = self.case.spec.output.interval
        self.max_retries = 0
        self._callbacks = []
        self._outputs = []
        self._memory = None  # the output run() returns when no file output was added
        self._scratch = None  # the temporary folder that holds it
        self._own_solver = solver is None
        self._reset_counters()

    def _reset_counters(self):
        self.retries = 0
        self.frame_index = 0
        self.at_frame = True
        self._started = False  # the initial state went to the outputs and callbacks
        self._wall_spent = 0.0  # wall-clock seconds spent in earlier run() calls
        self._run_start = None
        self._cache = {}
        self._box_fields = BoxFields()  # the fields of the box's height, from a solver that stores less
        self._good = None  # the state at the last frame, for retries
        self._dt_scale = 1.0
        self._in_a_row = 0
        self._unwritten = None  # a frame an output failed to write: written first when the run goes on
        self._until = None  # the end of the run in progress (s)
        self.frame_started = 0.0  # time of the solver's last start_frame(): its pressure means begin there

    def _build_solver(self):
        from .solvers import make_solver

        with self._scope(self.device):
            return make_solver(self.case, self.backend, self.device)

    @staticmethod
    def _scope(device):
        import warp as wp

        return wp.ScopedDevice(device) if not isinstance(device, str) else contextlib.nullcontext()

    # ---- state --------------------------------------------------------------------

    @property
    def time(self):
        """Simulated time (s)."""
        return self.solver.time

    @property
    def step_index(self):
        """Steps taken."""
        return self.solver.step_index

    @property
    def waves(self):
        """The resolved ``gridwaves.waves.Wave`` objects in use."""
        return tuple(self.solver.waves)

    def wave_tables(self):
        """The waves in use as ``[[wave]]`` tables of the case format (dicts)."""
        return _deep_copy(self._tables)

    def _cached(self, name, read):
        if name not in self._cache:
            with self._scope(self.device):
                self._cache[name] = read()
        return self._cache[name]

    def indicator(self, on_device=False):
        """The free-surface indicator (nx, ny, nz) at cell centres, < 0 in water.

        Args:
            on_device: return it as the solver holds it (a Warp array on a GPU) rather than NumPy.
        """
        raw = self._cached("indicator", self.solver.indicator)
        if on_device:
            return self._on_box("indicator", raw)
        return self._cached("indicator_host", lambda: self._host_box(raw))

    def _box_height(self):
        return self.case.spec.domain.shape[2]

    def _on_box(self, name, field, faces_z=0):
        """A solver's device field over the box's height (``gridwaves.box_fields``)."""
        if not hasattr(field, "numpy"):
            return field
        return self._box_fields.extend(name, field, self._box_height() + faces_z)

    def _host_box(self, field, faces_z=0):
        values = field.numpy() if hasattr(field, "numpy") else np.asarray(field)
        return extend(values, self._box_height() + faces_z)

    def surface_fields(self, on_device=False):
        """(eta, h, crossings), (nx, ny) arrays: see ``gridwaves.surface`` (Warp arrays on the
        device with ``on_device``, reused by the next such call)."""
        # the surface's columns read the solver's stored part as it is: above it is air
        raw = self._cached("indicator", self.solver.indicator)
        if on_device:
            return self.surface.fields(raw, on_device=True)
        return self._cached("surface", lambda: self.surface.fields(raw))

    def eta(self):
        """Free-surface elevation above still water (nx, ny), m, NaN where dry."""
        return self.surface_fields()[0]

    def velocity(self, on_device=False):
        """(u, v, w) at cell centres, (nx, ny, nz) NumPy arrays in m/s, NaN in air and solids
        (with ``on_device``, as the solver holds them on its device: see ``Solver.velocity``)."""
        if on_device:
            with self._scope(self.device):
                fields = self.solver.velocity(on_device=True)
                return tuple(self._on_box(f"velocity{c}", a) for c, a in enumerate(fields))
        return self._cached("velocity", lambda: tuple(self._host_box(a) for a in self.solver.velocity()))

    def obstacle_loads(self):
        """(bodies, 2, 3): the force (N) and moment (N m) of the water on each block and mesh
        obstacle in the last step (``gridwaves.loads``)."""
        return self._cached("loads", self.solver.obstacle_loads)

    def face_velocity(self):
        """(u, v, w) on the faces normal to x, y, z (``gridwaves.output.faces``), NaN at faces
        with no water on either side: the solver's own faces where it has them, else its
        cell-centre velocity interpolated to the faces."""
        from .output.faces import faces_from_centres, mask_dry_faces

        def read():
            own = getattr(self.solver, "face_velocity", None)
            if own is not None:
                faces = [self._host_box(f, faces_z=int(a == 2)) for a, f in enumerate(own())]
            else:
                faces = [faces_from_centres(c, a) for a, c in enumerate(self.velocity())]
            water = np.isfinite(self.velocity()[0])  # water cells: where the centre velocity is defined
            return tuple(mask_dry_faces(f, water, a) for a, f in enumerate(faces))

        return self._cached("face_velocity", read)

    def particles(self):
        """The solver's particles: "position" and "velocity", (N, 3) arrays; "id" (N,), persistent."""
        return self._cached("particles", self.solver.particles)

    def pressure(self, on_device=False):
        """(nx, ny, nz) pressure (Pa), the mean over the steps since the previous frame; read
        once per frame, before the outputs begin the next frame's mean (``on_device``: as
        ``velocity``)."""
        if on_device:
            with self._scope(self.device):
                return self._on_box("pressure", self.solver.pressure(on_device=True))
        return self._cached("pressure", lambda: self._host_box(self.solver.pressure()))

    def diagnostics(self):
        """water_volume, kinetic_energy, max_speed, particle_count, density_error (a dict)."""
        return dict(self._cached("diagnostics", self.solver.diagnostics))

    def gauge_eta(self, on_device=False):
        """eta at the case's gauges now (m), one value per gauge (a Warp array on the solver's
        device with ``on_device``, NumPy otherwise)."""
        xy = self.surface.gauge_xy
        if on_device:
            return self.surface.gauges(self.solver.indicator_columns(xy, on_device=True), on_device=True)
        return self._cached("gauges", lambda: self.surface.gauges(self.solver.indicator_columns(xy)))

    def wall_clock(self):
        """Wall-clock seconds spent running so far."""
        running = 0.0 if self._run_start is None else _time.perf_counter() - self._run_start
        return self._wall_spent + running

    # ---- waves ----------------------------------------------------------------------

    def set_waves(self, waves):
        """Replace every wave from the next step.

        Args:
            waves: a sequence of ``[[wave]]`` tables (dicts), ``WaveSpec`` or resolved
                ``Wave`` objects, validated as the case file's waves are.

        Raises:
            UserError: a wave is invalid (the message names the key); nothing is changed.
        """
        from .case import Case, WaveSpec, validate_raw
        from .waves import Wave, load_waves

        tables = []
        for w in waves:
            if isinstance(w, Wave):
                tables.append(wave_table(w))
            elif isinstance(w, WaveSpec):
                tables.append(w.model_dump(mode="json", exclude_none=True))
            elif isinstance(w, dict):
                tables.append(_deep_copy(w))
            else:
                raise UserError(f"waves: give dicts of [[wave]] keys or Wave objects (got {type(w).__name__})")
        raw = {**self._base, "wave": tables}
        try:
            spec = validate_raw(raw, "the waves")
            resolved = load_waves(Case(spec, self.case.path, raw))
        except UserError as exc:
            raise UserError(f"waves not changed: {_one_line(exc)}") from None
        self.solver.set_waves(resolved)
        self._tables = tables

    def edit_wave(self, index, **params):
        """Change some keys of one wave (``[[wave]]`` keys, e.g. height=0.3) from the next step.

        A key given as None is removed (its default applies). Setting one of celerity and
        omega drops the other, and likewise x_break and break_time.

        Raises:
            UserError: no wave ``index``, or the new values are invalid; nothing is changed.
        """
        tables = self.wave_tables()
        table = tables[self._wave_index(index)]
        for key, value in params.items():
            for other in _ALTERNATIVES.get(key, ()):
                table.pop(other, None)
            if value is None:
                table.pop(key, None)
            else:
                table[key] = value
        self.set_waves(tables)

    def add_wave(self, table=None, **params):
        """Add a wave (a ``[[wave]]`` table, and/or its keys) from the next step; returns its index."""
        self.set_waves([*self.wave_tables(), {**(table or {}), **params}])
        return len(self._tables) - 1

    def remove_wave(self, index):
        """Remove wave ``index`` from the next step."""
        tables = self.wave_tables()
        del tables[self._wave_index(index)]
        self.set_waves(tables)

    def _wave_index(self, index):
        n = len(self._tables)
        if not isinstance(index, int) or not -n <= index < n:
            raise UserError(f"wave index {index!r}: the simulation has {n} wave(s)"
                            + (f", 0 to {n - 1}" if n else ""))  # fmt: skip
        return index % n

    # ---- outputs and callbacks --------------------------------------------------------

    def add_output(self, path=None, fields=None, interval=None, resume=None, command=None, region=None, slice=None,
                   average=False):  # fmt: skip
        """Write frames to a NetCDF file (docs/output_format.md) as they are produced.

        The first output of the whole tank at instants also holds the gauges, probes and
        loads, sampled after every step (its group ``series``).

        Args:
            path: the file (replaced if it exists); None: a temporary file, read into
                memory by ``run()`` and deleted with the simulation.
            fields: names from output.fields; default the case's.
            interval: simulated seconds between frames; default the case's output.interval.
            resume: a writer ``position()`` from a checkpoint: continue that file.
            command: the command line for the file's ``history``.
            region: only the cells whose centres lie in this box: ``{"min": [...], "max": [...]}`` (m).
            slice: only the plane of cells nearest to ``{"x" | "y" | "z": value}`` (m).
            average: each frame is the mean over the steps of its interval.

        Returns:
            The ``gridwaves.output.frames.FileOutput``.

        Raises:
            UserError: the fields, region or slice do not fit the case (the message names which).
        """
        from .case import Output, check_output_window
        from .output.frames import FileOutput
        from .output.windows import cell_window

        spec = self.case.spec.output
        try:
            table = Output.model_validate({"fields": tuple(fields or spec.fields), "interval": interval or spec.interval,
                                           "region": region, "slice": slice, "average": average})  # fmt: skip
            check_output_window(self.case.spec.domain, table)
        except (ValueError, pydantic.ValidationError) as exc:
            raise UserError(f"add_output: {_one_line(exc)}") from None
        whole = region is None and slice is None and not average
        series = whole and not any(o.sampler is not None for o in self._outputs)
        output = FileOutput(self, path, table.fields, table.interval, resume, command, series=series,
                            window=cell_window(self.case, table), average=average)  # fmt: skip
        self._outputs.append(output)
        return output

    def remove_output(self, output):
        """Stop writing ``output`` (one ``add_output`` returned); its file keeps the frames written."""
        output.drain()
        self._outputs.remove(output)

    def add_callback(self, fn, every="frame", before_step=False):
        """Call ``fn(sim)`` on a schedule.

        Args:
            fn: any callable taking the simulation.
            every: "step", "frame", an int (every N steps), a float (every T s of simulated
                time; steps land on those times), or a ``gridwaves.schedules`` schedule.
            before_step: call it before every step, before the step size is chosen (a
                change of the waves there applies to that step); ``every`` is then ignored.

        Returns:
            A ``Callback``; its ``remove()`` detaches it.
        """
        callback = Callback(self, fn, as_schedule("step" if before_step else every), before_step)
        self._callbacks.append(callback)
        return callback

    def _time_schedules(self):
        yield Seconds(self.frame_interval)
        for output in self._outputs:
            yield output.schedule
        if self._memory is not None:
            yield self._memory.schedule
        for callback in self._callbacks:
            yield callback.schedule

    def _all_outputs(self):
        return self._outputs + ([self._memory] if self._memory is not None else [])

    # ---- running ----------------------------------------------------------------------

    def step(self, dt=None, towards=None):
        """Take one step: the largest stable one (and no longer than time.max_dt), or ``dt`` s.

        Outputs and callbacks due after it run. Steps taken this way land on their times
        only with ``towards``: the step then goes towards that time (s) as ``run`` steps,
        in equal steps that end on it. Returns the step taken (s).
        """
        with self._running():
            self._start()
            self._before_step()
            if dt is None:
                dt = self._largest_step() if towards is None else self._step_towards(towards)
            self._advance(float(dt))
            return float(dt)

    def run(self, until=None, load=True):
        """Run to ``until`` s (default the case's time.duration).

        Every output writes a frame of the final state. Without a file output, frames go
        to a temporary file that the returned Dataset is read from.

        Args:
            until: simulated time to stop at (s).
            load: return the output as an in-memory ``xarray.Dataset``; False returns None
                (a run whose file is too large to hold).

        Returns:
            The first output's frames from its start, or None.

        Raises:
            SimulationUnstable: a step went bad (after the allowed retries); the outputs keep
                every frame written before.
        """
        until = self.case.spec.time.duration if until is None else float(until)
        if until < self.time - tolerance(self.time):
            raise UserError(f"until {until} s: the simulation is already at t = {self.time:.6g} s (reset() goes "
                            "back to t = 0)")  # fmt: skip
        if not self._outputs and self._memory is None:
            from .output.frames import FileOutput

            self._scratch = tempfile.TemporaryDirectory(prefix="gridwaves_")
            spec = self.case.spec.output
            self._memory = FileOutput(self, Path(self._scratch.name) / "run.nc", spec.fields, spec.interval)
        with self._running(), self._waiting_for_outputs(until):
            self._start()
            while self.time < until - tolerance(until):
                self._before_step()
                target = min([until] + [s.next_time(self.time) for s in self._time_schedules()])
                try:
                    self._advance(self._step_towards(target))
                except SimulationUnstable as exc:
                    if self._good is None or self._in_a_row >= self.max_retries:
                        raise
                    self._retry(exc)
            self._final_frame()
        return self.dataset() if load else None

    def dataset(self):
        """The first output's frames so far, and its gauges and probes along ``series_time``
        (``gridwaves.analysis.open_merged``), as an in-memory ``xarray.Dataset`` (None before any)."""
        from .analysis.dataset import open_merged
        from .output.background import on_writer

        outputs = self._all_outputs()
        if not outputs:
            return None
        outputs[0].drain()
        return on_writer(open_merged, outputs[0].path)

    @contextlib.contextmanager
    def _running(self):
        self._run_start = _time.perf_counter()
        try:
            with self._scope(self.device):
                yield
        finally:
            self._wall_spent += _time.perf_counter() - self._run_start
            self._run_start = None

    @contextlib.contextmanager
    def _waiting_for_outputs(self, until):
        """A run to ``until``: however it ends (an error, Ctrl-C), the frames it took are in
        their files, or held by a failed write, when it returns."""
        self._until = until
        try:
            yield
        except SimulationUnstable as unstable:
            # a failed write not yet told is told first, so that its checkpoint keeps the
            # frames it holds (a run that blows up would otherwise drop them on exit)
            for output in self._all_outputs():
                try:
                    output.drain()
                except OutputError as exc:
                    exc.args = (f"{exc}; then the run went unstable at t = {unstable.time:.6g} s: {unstable.cause}",)
                    raise exc from unstable
            raise
        finally:
            self._until = None
            for output in self._all_outputs():
                output.wait()

    def _largest_step(self):
        return self._dt_scale * min(self.solver.stable_dt(), self.case.spec.time.max_dt)

    def _step_towards(self, target):
        # a retry scales the step, not what is left to the target (which would never close)
        dt = landing_step(self._largest_step(), target - self.time)
        min_dt = self.case.spec.time.min_dt
        if dt < min_dt and target - self.time > min_dt:
            raise SimulationUnstable(f"the stable time step fell to {dt:.3g} s, below time.min_dt = {min_dt} s",
                                     self.time, self.step_index)  # fmt: skip
        return dt

    def _start(self):
        """Hand the initial state to the outputs and callbacks once; outputs added later start where they are added."""
        if not self._started:
            self._started = True
            self.at_frame = True
            self._after(math.nan, initial=True)
            return
        for output in self._all_outputs():
            output.write_held()  # frames a failed write held, before any later one
        if self._unwritten is not None:
            pending, self._unwritten = self._unwritten, None
            self._frame_out(pending["outputs"], pending["previous"], pending["initial"])
        else:
            for output in self._all_outputs():
                if output.frames_written == 0:
                    output.write(self)

    def _before_step(self):
        for callback in list(self._callbacks):
            if callback.before_step:
                callback.fn(self)

    def _advance(self, dt):
        previous = self.time
        self._cache.clear()
        stats = self.solver.step(dt)
        self._cache.clear()
        problem = self.solver.health()
        if problem is not None:
            raise SimulationUnstable(problem.cause, self.time, self.step_index, problem.location)
        for output in self._all_outputs():
            output.after_step(self, dt, stats)
        self.at_frame = Seconds(self.frame_interval).due(self, previous)
        if self.at_frame:
            self.frame_index += 1
        self._after(previous)

    def _after(self, previous, initial=False):
        """Outputs, then callbacks, due at the current state; the retry point at frames."""
        outputs = self._all_outputs()
        if initial:
            for output in outputs:
                output.sample_series(self)
        self._frame_out([k for k, o in enumerate(outputs) if initial or o.schedule.due(self, previous)], previous,
                        initial)  # fmt: skip

    def _frame_out(self, due, previous, initial):
        """Write the outputs numbered ``due``, then call the callbacks due; the retry point at frames.

        Raises:
            OutputError: an output could not write its frame. The state stays at that
                frame, and ``driver_state()`` says what is left of it: the next ``run()``,
                or a run resumed from a checkpoint of it, writes the rest first.
        """
        self._write_outputs(due, previous, initial)
        for callback in list(self._callbacks):
            if not callback.before_step and (initial or callback.schedule.due(self, previous)):
                callback.fn(self)
        if self.at_frame:
            self._in_a_row = 0
            self._dt_scale = 1.0
            if self.max_retries > 0:
                self._good = self._snapshot()

    def _write_outputs(self, due, previous, initial):
        """Write the outputs numbered ``due`` (see ``_frame_out`` for a failure). The frame at
        the end of a run is taken once the output's earlier frames are written, so that one
        of them that failed is told as the run's frame left unwritten."""
        outputs = self._all_outputs()
        last = self._until is not None and self.time >= self._until - tolerance(self._until)
        for n, k in enumerate(due):
            try:
                if last:
                    outputs[k].drain()
                outputs[k].write(self)
            except OutputError:
                self._unwritten = {"outputs": due[n:], "previous": previous, "initial": initial}
                raise
        if due:
            self.solver.start_frame()
            self.frame_started = self.time

    def _final_frame(self):
        """The end of a run is a frame of every output, and of the frame clock, if it was not one already."""
        due = [k for k, o in enumerate(self._all_outputs())
               if o.frames_written == 0 or abs(o.last_time - self.time) > tolerance(self.time)]  # fmt: skip
        self._write_outputs(due, self.time, False)
        for output in self._all_outputs():
            output.drain()
        if self.at_frame:
            return
        self.at_frame = True
        self.frame_index += 1
        for callback in list(self._callbacks):
            if not callback.before_step and isinstance(callback.schedule, Frames) and callback.schedule.due(self, 0):
                callback.fn(self)

    # ---- retries, checkpoints, reset ----------------------------------------------------

    def _snapshot(self):
        return (self.solver.state(), tuple(self.solver.waves), self.wave_tables(), self.frame_index,
                [o.state() for o in self._all_outputs()])  # fmt: skip

    def _retry(self, exc):
        state, waves, tables, frame_index, outputs = self._good
        self._in_a_row += 1
        self.retries += 1
        self._dt_scale = 0.5**self._in_a_row
        self.solver.restore(state)
        self.solver.set_waves(waves)
        self._tables = tables
        self.frame_index = frame_index
        self.at_frame = True
        self.frame_started = self.time
        self._cache.clear()
        note = (f"retry {self.retries}: back to t = {self.time:.6g} s with the step scaled by {self._dt_scale:g} "
                f"after: {exc}")  # fmt: skip
        for output, position in zip(self._all_outputs(), outputs):
            output.restore(position, note)

    def driver_state(self):
        """The loop's own counters, JSON-ready (what a checkpoint keeps besides the solver's state)."""
        return {"frame_index": self.frame_index, "retries": self.retries, "wall_before": self.wall_clock(),
                "outputs": [o.state() for o in self._all_outputs()], "frame_unwritten": self._unwritten}  # fmt: skip

    def held_arrays(self):
        """The arrays of the frames the outputs hold after a failed write (``driver_state()``
        describes them): ``"<output>/<frame>/<name>"``, for a checkpoint."""
        return {f"{k}/{name}": a for k, o in enumerate(self._all_outputs()) for name, a in o.held_arrays().items()}

    def resume(self, checkpoint):
        """Continue from a loaded checkpoint (``gridwaves.checkpoint.load_checkpoint``).

        The outputs must have been added with the checkpoint's writer position (``resume=``).
        """
        with self._scope(self.device):
            self.solver.restore(checkpoint["state"])
            self.solver.set_waves(checkpoint["waves"])
        self._tables = [wave_table(w) for w in checkpoint["waves"]]
        driver = checkpoint["meta"]["driver"]
        self.frame_index = driver["frame_index"]
        self.retries = driver["retries"]
        self._wall_spent = driver["wall_before"]
        frames = checkpoint.get("frames", {})
        for k, (output, state) in enumerate(zip(self._all_outputs(), driver["outputs"])):
            output.load_stats(state, {name.split("/", 1)[1]: a for name, a in frames.items()
                                      if name.split("/", 1)[0] == str(k)})  # fmt: skip
        self._unwritten = driver.get("frame_unwritten")
        self._cache.clear()
        self._started = True
        self.at_frame = True
        self.frame_started = self.time
        if self.max_retries > 0:
            self._good = self._snapshot()

    def reset(self):
        """Back to t = 0 with the current waves: a new solver, file outputs started again
        (their files are replaced), the in-memory output emptied. Callbacks stay attached."""
        if not self._own_solver:
            raise UserError("reset(): this simulation was given its solver; build a new Simulation instead")
        tables = self.wave_tables()
        self.solver = self._build_solver()
        self.set_waves(tables)
        self._reset_counters()
        self._memory = None
        self._outputs = [o.restart(self) for o in self._outputs]
