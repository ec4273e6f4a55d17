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
    pressure() -> array       (nx, ny, nz), Pa
    particles() -> dict       "position", "velocity": (N, 3) arrays
    diagnostics() -> dict     water_volume, kinetic_energy, max_speed, particle_count, density_error
    waves                     the resolved Wave objects in use (gridwaves.waves.Wave)
    set_waves(waves)          replace them from the next step (live control)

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


def run(solver, case, writer, progress=True, on_frame=None, before_step=None):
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

    Raises:
        SimulationUnstable: a step failed its health check or the step size collapsed;
            the file keeps every frame written before.
    """
    spec = case.spec
    duration = spec.time.duration
    interval = spec.output.interval
    fields = spec.output.fields
    surface = Surface(case, getattr(solver, "device", "cpu"))
    start = _time.perf_counter()
    bar = Progress(duration, progress)
    dts, iters = [], []
    frame_hooks, step_hooks = _callbacks(on_frame), _callbacks(before_step)
    written = 0

    def frame_out():
        nonlocal written
        diag = dict(solver.diagnostics())
        diag.update(
            steps=solver.step_index,
            dt_mean=float(np.mean(dts)) if dts else math.nan,
            dt_min=float(np.min(dts)) if dts else math.nan,
            solver_iterations=float(np.mean(iters)) if iters else math.nan,
            solver_iterations_max=float(np.max(iters)) if iters else math.nan,
            wall_clock=_time.perf_counter() - start,
        )
        particles = solver.particles() if "particles" in fields else None
        arrays = collect_frame(solver, surface, fields)
        writer.write_frame(solver.time, arrays, diag, particles)
        dts.clear()
        iters.clear()
        frame = Frame(written, solver.time, arrays, diag, solver, surface,
                      cache={} if particles is None else {"particles": particles})
        written += 1
        for hook in frame_hooks:
            hook(solver, frame)

    try:
        if len(surface.gauge_xy):
            writer.sample_gauges(solver.time, surface.gauges(solver.indicator_columns(surface.gauge_xy)))
        frame_out()
        n_frame = 1
        while solver.time < duration - 1e-9 * duration:
            # before the step size is chosen: new waves may change the stable step
            for hook in step_hooks:
                hook(solver)
            next_frame = min(n_frame * interval, duration)
            dt = min(solver.stable_dt(), spec.time.max_dt, next_frame - solver.time)
            if dt < spec.time.min_dt and next_frame - solver.time > spec.time.min_dt:
                raise SimulationUnstable(
                    f"the stable time step fell to {dt:.3g} s, below time.min_dt = {spec.time.min_dt} s",
                    solver.time, solver.step_index,
                )  # fmt: skip
            stats = solver.step(dt)
            dts.append(dt)
            if "iterations" in stats:
                iters.append(stats["iterations"])
            problem = solver.health()
            if problem is not None:
                raise SimulationUnstable(problem.cause, solver.time, solver.step_index, problem.location)
            if len(surface.gauge_xy):
                writer.sample_gauges(solver.time, surface.gauges(solver.indicator_columns(surface.gauge_xy)))
            if solver.time >= next_frame - 1e-9 * max(1.0, next_frame):
                frame_out()
                n_frame += 1
            bar.update(solver.time, solver.step_index, _time.perf_counter() - start)
    finally:
        bar.close()


def sibling(out_path, suffix):
    """A path next to the output file: ``<out stem><suffix>``, e.g. ``run_preview`` or ``run_replay.toml``."""
    out_path = Path(out_path)
    return out_path.with_name(out_path.stem + suffix)


def run_case(case, backend, device=None, out_path=None, progress=True, previews=False, preview_every=None,
             export_mesh=False, export_particles=False, control=None):  # fmt: skip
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

    Returns:
        The solver, in its final state.
    """
    import warp as wp

    from .device import device_description, resolve_device
    from .output.netcdf import NetCDFWriter

    dev = resolve_device(device)
    with wp.ScopedDevice(dev):
        solver = make_solver(case, backend, dev)
        writer = NetCDFWriter(out_path, case, backend, device_description(dev), case.spec.output.fields,
                              warp_version=wp.config.version)  # fmt: skip
        print(f"gridwaves: {backend} backend on {device_description(dev)}, writing {out_path}")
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
        if control is not None:
            from .control import LiveControl

            live = LiveControl(control, case, out_path)
            before_step.append(live)
            notes.append(f"watching {control} for wave changes")
        if notes:
            print("gridwaves: " + "; ".join(notes))
        try:
            run(solver, case, writer, progress=progress, on_frame=on_frame, before_step=before_step)
        except SimulationUnstable as exc:
            raise SimulationUnstable(
                exc.cause + f"; {out_path} keeps the frames written before", exc.time, exc.step, exc.location
            ) from None
        finally:
            # what a run leaves is worth keeping when it stops early: the animation of the
            # frames so far, and the changes made to it
            if preview is not None and (movie := preview.close()) is not None:
                print(f"gridwaves: wrote {movie}")
            if live is not None:
                print(f"gridwaves: wrote {live.write_replay(sibling(out_path, '_replay.toml'))} "
                      f"({len(live.changes)} change(s))")  # fmt: skip
    print(f"gridwaves: done, {solver.step_index} steps, wrote {out_path}")
    return solver
