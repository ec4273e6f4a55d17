"""Runs a case on a backend: the one time loop shared by every solver.

A backend is a package with a ``make_solver(case, device)`` function returning an
object with this interface (the loop knows nothing else about it):

    time                      simulated time (s)
    step_index                steps taken
    stable_dt() -> float      largest stable step now (CFL and forces), s
    step(dt) -> dict          advance by dt; returns per-step stats, e.g. {"iterations": 12}
    health() -> Problem|None  NaN/Inf, speed past the bound, particles lost
    indicator() -> array      (nx, ny, nz) free-surface indicator at cell centres, < 0 in water
                              (NumPy, or a Warp array on the solver's ``device``)
    indicator_columns(xy)     (n, nz) the same along the vertical lines through points xy (n, 2)
    velocity() -> (u, v, w)   (nx, ny, nz) arrays at cell centres, m/s (NaN in air and solids)
    pressure() -> array       (nx, ny, nz), Pa: the mean over the steps since start_frame(),
                              weighted by their lengths
    start_frame()             begin the next frame's means (after each frame is written)
    particles() -> dict       "position", "velocity": (N, 3) arrays; "id" (N,) where the
                              backend keeps each particle's identity through the run
    diagnostics() -> dict     water_volume, kinetic_energy, max_speed, particle_count, density_error
    waves                     the resolved Wave objects in use (gridwaves.waves.Wave)
    set_waves(waves)          replace them from the next step (live control)
    state() -> dict           everything the next step reads, as host arrays (checkpoints, retries)
    restore(state)            put a ``state()`` back; on the CPU the run then replays bit for bit

The loop shortens steps to land exactly on frame times, samples the gauges after every
step, checks health after every step and writes frames through ``NetCDFWriter``.
"""

from __future__ import annotations

import importlib
import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import NotAvailable, SimulationUnstable, UserError
from .logs import LOG
from .surface import Surface

BACKENDS = {"grid": "gridwaves.grid", "sph": "gridwaves.sph"}


@dataclass
class Problem:
    """What ``health()`` reports when a step went bad."""

    cause: str
    location: tuple | None = None


def make_solver(case, backend, device):
    """Build the backend's solver for ``case`` on a Warp ``device``."""
    from .device import check_memory, init_warp

    if backend not in BACKENDS:
        raise UserError(f"--backend {backend}: expected one of {', '.join(BACKENDS)}")
    init_warp()
    try:
        module = importlib.import_module(BACKENDS[backend])
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith(BACKENDS[backend]):
            raise NotAvailable(f"the {backend} backend is not part of this installation yet") from None
        raise
    if hasattr(module, "estimate_memory"):
        check_memory(module.estimate_memory(case), device, f"the {backend} backend for {case.name}")
    return module.make_solver(case, device)


def collect_frame(solver, surface, fields):
    """The arrays of one output frame, in solver order."""
    frame = {}
    if {"eta", "h", "phi"} & set(fields):
        ind = solver.indicator()
        eta, h, crossings = surface.fields(ind)
        frame.update(eta=eta, h=h, surface_crossings=crossings)
        if "phi" in fields:
            frame["phi"] = ind.numpy() if hasattr(ind, "numpy") else ind
    if "velocity" in fields:
        frame["u"], frame["v"], frame["w"] = solver.velocity()
    if "pressure" in fields:
        frame["pressure"] = solver.pressure()
    return frame


class Progress:
    """A tqdm bar over simulated time: steps per second and an ETA."""

    def __init__(self, duration, enabled=True):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            import sys

            # redrawn twice a second on a terminal; in a log file, a line every 30 s
            every = 0.5 if sys.stderr.isatty() else 30.0
            self.bar = tqdm(total=duration, unit="s sim", mininterval=every, leave=True,
                            bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}{postfix}]")  # fmt: skip

    def update(self, t, steps, wall):
        if self.bar is not None:
            self.bar.set_postfix_str(f"{steps / max(wall, 1e-9):.1f} steps/s", refresh=False)
            self.bar.update(min(t, self.bar.total) - self.bar.n)  # redraws at most every mininterval

    def close(self):
        if self.bar is not None:
            self.bar.close()


@dataclass
class Frame:
    """One output frame as the loop wrote it, handed to the ``on_frame`` callbacks.

    The arrays the case writes are in ``fields`` (solver order, as ``collect_frame``
    returns them). The accessors give the rest on demand, reading the solver once per
    frame however many callbacks ask, so a preview and a mesh export of one frame
    share their velocity and indicator.

    Attributes:
        index: frame number in the output file (0 is the initial state).
        time: simulated time (s).
        fields: the written arrays by variable name (eta, u, phi, ...).
        diagnostics: the written diagnostics by name.
        solver: the solver, in the state of this frame.
        surface: the loop's ``Surface`` (eta, h and crossings from an indicator).
        cache: values already read from the solver this frame, by accessor name.
    """

    index: int
    time: float
    fields: dict
    diagnostics: dict
    solver: object
    surface: Surface
    cache: dict = field(default_factory=dict, repr=False)

    def _get(self, name, read):
        if name not in self.cache:
            self.cache[name] = read()
        return self.cache[name]

    def indicator(self):
        """The free-surface indicator (nx, ny, nz), < 0 in water: NumPy or a Warp array on the solver's device."""
        if "phi" in self.fields:
            return self.fields["phi"]
        return self._get("phi", self.solver.indicator)

    def velocity(self):
        """(u, v, w) at cell centres, (nx, ny, nz) NumPy arrays in m/s, NaN in air and solids."""
        if "u" in self.fields:
            return self.fields["u"], self.fields["v"], self.fields["w"]
        return self._get("velocity", self.solver.velocity)

    def eta(self):
        """Free-surface elevation above still water (nx, ny), m, NaN where dry."""
        if "eta" in self.fields:
            return self.fields["eta"]
        return self._get("eta", lambda: self.surface.fields(self.indicator())[0])

    def particles(self):
        """The solver's particles: "position" and "velocity", (N, 3) arrays."""
        return self._get("particles", self.solver.particles)


def _callbacks(hooks):
    """A callback, a sequence of them or None, as a tuple."""
    if hooks is None:
        return ()
    return (hooks,) if callable(hooks) else tuple(hooks)


class Interrupted(Exception):
    """The run stopped at a frame because the user asked it to (Ctrl-C); ``checkpoint`` resumes it."""

    def __init__(self, time, frame, checkpoint):
        self.time = time
        self.frame = frame
        self.checkpoint = checkpoint
        super().__init__(f"interrupted at t = {time:.6g} s after frame {frame}")


@dataclass
class Recovery:
    """How a run survives: checkpoints to disk, retries from memory, and stopping on request.

    Attributes:
        checkpoint: the checkpoint file, or None for none.
        every: frames between checkpoints written to disk (0: only when interrupted).
        on_unstable: "stop" (raise) or "retry" (go back to the last frame, halve the step).
        max_retries: retries in a row before giving up.
        stop_requested: a callable; when it returns True the run stops after the next frame.
        resume: a loaded checkpoint (gridwaves.checkpoint.load_checkpoint) to continue from.
        backend: the backend name, stored in checkpoints.
    """

    checkpoint: object = None
    every: int = 0
    on_unstable: str = "stop"
    max_retries: int = 3
    stop_requested: object = None
    resume: dict | None = None
    backend: str = ""


def landing_step(dt, remaining):
    """The step towards a frame ``remaining`` s away, ``dt`` the largest allowed: what is left
    in equal steps no longer than ``dt``. Cutting the last step to fit would leave slivers
    of any length, and a sliver asks the SPH pressure solve for 1/dt pressures from a
    cold start: the bursts of docs/sph_solver.md, "Still water"."""
    if remaining <= dt:
        return remaining
    return remaining / math.ceil(remaining / dt * (1.0 - 1e-12))


def run(solver, case, writer, progress=True, on_frame=None, before_step=None, recovery=None):
    """Advance ``solver`` to the case's duration, writing frames and gauges.

    Args:
        solver: a backend's solver (the interface in this module's docstring).
        case: the ``Case`` it was built from.
        writer: a ``NetCDFWriter`` for the output file.
        progress: draw the progress bar.
        on_frame: a callable ``f(solver, frame)``, or a sequence of them, called after
            each frame is written with that ``Frame`` (previews, mesh export).
        before_step: a callable ``f(solver)``, or a sequence of them, called before
            every step (live control changes the waves there).
        recovery: a ``Recovery`` (checkpoints, retries, interruption, resume), or None.

    Raises:
        SimulationUnstable: a step failed its health check or the step size collapsed
            (after the allowed retries); the file keeps every frame written before.
        Interrupted: ``recovery.stop_requested`` turned True; the checkpoint is written.
    """
    from .checkpoint import save_checkpoint

    recovery = recovery or Recovery()
    spec = case.spec
    duration = spec.time.duration
    interval = spec.output.interval
    fields = spec.output.fields
    surface = Surface(case, getattr(solver, "device", "cpu"))
    bar = Progress(duration, progress)
    frame_hooks, step_hooks = _callbacks(on_frame), _callbacks(before_step)
    # the loop's own state, all of it in a checkpoint: frames written, the statistics
    # since the last frame, wall-clock seconds spent before a resume, retries
    loop = {"written": 0, "dts": [], "iters": [], "wall_before": 0.0, "retries": 0, "dt_scale": 1.0}
    if recovery.resume is not None:
        solver.restore(recovery.resume["state"])
        solver.set_waves(recovery.resume["waves"])
        loop.update(recovery.resume["meta"]["driver"])
    start = _time.perf_counter() - loop["wall_before"]
    good = None  # the state at the last frame, for retries

    def driver_state():
        return {**loop, "dts": list(loop["dts"]), "iters": list(loop["iters"]),
                "wall_before": _time.perf_counter() - start}  # fmt: skip

    def frame_out():
        diag = dict(solver.diagnostics())
        dts, iters = loop["dts"], loop["iters"]
        diag.update(
            steps=solver.step_index,
            dt_mean=float(np.mean(dts)) if dts else math.nan,
            dt_min=float(np.min(dts)) if dts else math.nan,
            solver_iterations=float(np.mean(iters)) if iters else math.nan,
            solver_iterations_max=float(np.max(iters)) if iters else math.nan,
            wall_clock=_time.perf_counter() - start,
            retries=loop["retries"],
        )
        particles = solver.particles() if "particles" in fields else None
        arrays = collect_frame(solver, surface, fields)
        writer.write_frame(solver.time, arrays, diag, particles)
        solver.start_frame()
        loop["dts"], loop["iters"] = [], []
        frame = Frame(loop["written"], solver.time, arrays, diag, solver, surface,
                      cache={} if particles is None else {"particles": particles})  # fmt: skip
        loop["written"] += 1
        LOG.debug(f"frame {frame.index} at t = {solver.time:.6g} s, step {solver.step_index}, "
                  f"water volume {diag.get('water_volume', math.nan):.6g}")  # fmt: skip
        for hook in frame_hooks:
            hook(solver, frame)

    def sample_gauges():
        if len(surface.gauge_xy):
            writer.sample_gauges(solver.time, surface.gauges(solver.indicator_columns(surface.gauge_xy)))

    def remember():
        nonlocal good
        if recovery.checkpoint is not None and recovery.every and loop["written"] % recovery.every == 0:
            save_checkpoint(recovery.checkpoint, case, recovery.backend, solver, driver_state(), writer.position())
        if recovery.on_unstable == "retry":
            good = (solver.state(), tuple(solver.waves), driver_state(), writer.position())

    def one_step():
        for hook in step_hooks:  # before the step size is chosen: new waves may change it
            hook(solver)
        next_frame = min(loop["written"] * interval, duration)
        # a retry scales the step, not what is left to the frame (which would never close)
        dt = landing_step(loop["dt_scale"] * min(solver.stable_dt(), spec.time.max_dt), next_frame - solver.time)
        if dt < spec.time.min_dt and next_frame - solver.time > spec.time.min_dt:
            raise SimulationUnstable(
                f"the stable time step fell to {dt:.3g} s, below time.min_dt = {spec.time.min_dt} s",
                solver.time, solver.step_index,
            )  # fmt: skip
        stats = solver.step(dt)
        loop["dts"].append(dt)
        if "iterations" in stats:
            loop["iters"].append(stats["iterations"])
        problem = solver.health()
        if problem is not None:
            raise SimulationUnstable(problem.cause, solver.time, solver.step_index, problem.location)
        sample_gauges()
        return solver.time >= next_frame - 1e-9 * max(1.0, next_frame)

    try:
        if recovery.resume is None:
            sample_gauges()
            frame_out()
        remember()
        in_a_row = 0
        while solver.time < duration - 1e-9 * duration:
            try:
                at_frame = one_step()
            except SimulationUnstable as exc:
                if good is None or in_a_row >= recovery.max_retries:
                    raise
                in_a_row += 1
                state, waves, driver, position = good
                solver.restore(state)
                solver.set_waves(waves)
                loop.update({k: v for k, v in driver.items() if k != "wall_before"})
                loop["retries"] += 1
                loop["dt_scale"] = 0.5**in_a_row
                writer.rewind(position, f"retry {loop['retries']}: back to t = {solver.time:.6g} s with the step "
                                        f"scaled by {loop['dt_scale']:g} after: {exc}")  # fmt: skip
                continue
            if at_frame:
                frame_out()
                in_a_row = 0
                loop["dt_scale"] = 1.0
                remember()
                if recovery.stop_requested is not None and recovery.stop_requested():
                    if recovery.checkpoint is not None:
                        save_checkpoint(recovery.checkpoint, case, recovery.backend, solver, driver_state(),
                                        writer.position())  # fmt: skip
                    raise Interrupted(solver.time, loop["written"] - 1, recovery.checkpoint)
            bar.update(solver.time, solver.step_index, _time.perf_counter() - start)
    finally:
        bar.close()


def sibling(out_path, suffix):
    """A path next to the output file: ``<out stem><suffix>``, e.g. ``run_preview`` or ``run_replay.toml``."""
    out_path = Path(out_path)
    return out_path.with_name(out_path.stem + suffix)


def run_case(case, backend, device=None, out_path=None, progress=True, previews=False, preview_every=None,
             export_mesh=False, export_particles=False, control=None, checkpoint_every=0, resume=None,
             on_unstable="stop", max_retries=3, allow_cpu_fallback=False, exports=()):  # fmt: skip
    """Build the solver and writer for ``case`` and run it (the ``gridwaves run`` command).

    Everything but the output file goes next to it, named after its stem.

    Args:
        case: the ``Case``.
        backend: "grid" or "sph".
        device: Warp device name, or None for the first GPU, else the CPU.
        out_path: the NetCDF file.
        progress: draw the progress bar.
        previews: draw PNG previews into ``<stem>_preview/`` and an animation ``<stem>.gif``
            (or ``.mp4``) at the end; ``gridwaves run`` does unless ``--no-preview``, other
            callers (sweeps) only when they ask.
        preview_every: frames between previews; default about 40 previews a run.
        export_mesh: write the free surface of every frame to ``<stem>_mesh/frame_NNNN.ply``.
        export_particles: write the particles of every frame to ``<stem>_particles/frame_NNNN.ply``.
        control: a live-control file (``gridwaves.control``); the run then writes the
            replay case ``<stem>_replay.toml``.
        checkpoint_every: frames between checkpoints (``<stem>.checkpoint.npz``); 0 writes
            one only when the run is interrupted.
        resume: a checkpoint file to continue from; the output file is appended to.
        on_unstable: "stop" or "retry" (from the last frame with half the step, up to
            ``max_retries`` times in a row).
        allow_cpu_fallback: run on the CPU, saying so, when a GPU was asked for and there is none.
        exports: render caches to write as frames come: "usd" (``<stem>.usdc``, one animated
            stage: surface, particles, solids), "vdb" (``<stem>_vdb/frame_NNNN.nvdb``, the
            indicator as a NanoVDB level set); see docs/rendering.md.

    Returns:
        The solver, in its final state.

    Raises:
        Interrupted: Ctrl-C; the run finished its frame and wrote a checkpoint.
    """
    import signal

    import warp as wp

    from .checkpoint import checkpoint_path, load_checkpoint
    from .device import device_description
    from .output.netcdf import NetCDFWriter

    loaded = None
    if resume is not None:
        loaded = load_checkpoint(resume)
        if loaded["meta"]["case"].strip() != case.to_toml().strip():
            raise UserError(f"--resume {resume}: the checkpoint is of another case (or other --set values) "
                            f"than {case.path}; give the case and overrides of the run it came from")  # fmt: skip
        if loaded["meta"]["backend"] != backend:
            raise UserError(f"--resume {resume}: the checkpoint is of the {loaded['meta']['backend']} backend; "
                            f"run with --backend {loaded['meta']['backend']}")  # fmt: skip
    dev = _pick_device(device, allow_cpu_fallback)
    with wp.ScopedDevice(dev):
        solver = make_solver(case, backend, dev)
        writer = NetCDFWriter(out_path, case, backend, device_description(dev), case.spec.output.fields,
                              warp_version=wp.config.version,
                              resume=None if loaded is None else loaded["meta"]["writer"])  # fmt: skip
        verb = "appending to" if loaded is not None else "writing"
        LOG.info(f"{backend} backend on {device_description(dev)}, {verb} {out_path}")
        on_frame, before_step, notes = [], [], []
        preview = live = None
        if previews:
            from .output.previews import Previews

            preview = Previews(case, sibling(out_path, "_preview"), sibling(out_path, ""), preview_every)
            on_frame.append(preview)
            notes.append(f"previews every {preview.every} frame(s) in {preview.folder}")
        if export_mesh:
            from .output.meshes import MeshExport

            on_frame.append(MeshExport(case, sibling(out_path, "_mesh")))
            notes.append(f"surface meshes in {sibling(out_path, '_mesh')}")
        if export_particles:
            from .output.meshes import ParticleExport

            on_frame.append(ParticleExport(case, sibling(out_path, "_particles")))
            notes.append(f"particles in {sibling(out_path, '_particles')}")
        if "usd" in exports:
            from .output.usd import UsdExport

            on_frame.append(UsdExport(case, sibling(out_path, ".usdc"), backend, append=loaded is not None))
            notes.append(f"a USD stage {sibling(out_path, '.usdc')}")
        if "vdb" in exports:
            from .output.vdb import VdbExport

            on_frame.append(VdbExport(case, sibling(out_path, "_vdb")))
            notes.append(f"NanoVDB volumes in {sibling(out_path, '_vdb')}")
        if case.spec.output.probes:
            from .output.probes import ProbeRecorder

            on_frame.append(ProbeRecorder(case, sibling(out_path, "_probes.nc"), append=loaded is not None))
            notes.append(f"probes in {sibling(out_path, '_probes.nc')}")
        if control is not None:
            from .control import LiveControl

            live = LiveControl(control, case, out_path)
            before_step.append(live)
            notes.append(f"watching {control} for wave changes")
        if notes:
            LOG.info("; ".join(notes))
        stop = {"asked": False}

        def ask_to_stop(signum, frame):
            # the first Ctrl-C finishes the frame and checkpoints; a second one stops at once
            stop["asked"] = True
            signal.signal(signal.SIGINT, signal.default_int_handler)
            LOG.warning("stopping after this frame (Ctrl-C again to stop at once)")

        recovery = Recovery(checkpoint=checkpoint_path(out_path), every=checkpoint_every, on_unstable=on_unstable,
                            max_retries=max_retries, stop_requested=lambda: stop["asked"], resume=loaded,
                            backend=backend)  # fmt: skip
        previous = signal.signal(signal.SIGINT, ask_to_stop)
        try:
            run(solver, case, writer, progress=progress, on_frame=on_frame, before_step=before_step, recovery=recovery)
        except SimulationUnstable as exc:
            raise SimulationUnstable(
                exc.cause + f"; {out_path} keeps the frames written before", exc.time, exc.step, exc.location
            ) from None
        finally:
            # what a run leaves is worth keeping when it stops early: the animation of the
            # frames so far, and the changes made to it
            if preview is not None and (movie := preview.close()) is not None:
                LOG.info(f"wrote {movie}")
            if live is not None:
                LOG.info(f"wrote {live.write_replay(sibling(out_path, '_replay.toml'))} ({len(live.changes)} change(s))")
            signal.signal(signal.SIGINT, previous)
    LOG.info(f"done, {solver.step_index} steps, wrote {out_path}")
    return solver


def _pick_device(name, allow_cpu_fallback):
    """The Warp device, falling back to the CPU only when allowed (and saying so)."""
    from .device import resolve_device

    try:
        return resolve_device(name)
    except UserError:
        if not (allow_cpu_fallback and name is not None and name.startswith("cuda")):
            raise
        LOG.info(f"no CUDA device for --device {name}; running on the CPU (--allow-cpu-fallback)")
        return resolve_device("cpu")
