"""``gridwaves run``: a ``Simulation`` with the command line's callbacks attached.

Each concern is one small callback with its own schedule: the NetCDF output (frames
at output.interval, gauges after every step), the progress bar (every step),
checkpoints (every N frames), previews, mesh and particle export (every frame),
live control (before every step) and stopping on Ctrl-C (at the next frame, with a
checkpoint) and render exports (USD, NanoVDB); gauges and probes are part of the output
(its group ``series``, sampled after every step). Everything but
the output file goes next to it, named after its stem. Status lines go through the
``gridwaves`` logger (``gridwaves.logs``).
"""

from __future__ import annotations

import signal
import sys
import tempfile
from pathlib import Path

from .errors import OutputError, SimulationUnstable, UserError
from .logs import LOG


class Interrupted(Exception):
    """The run stopped at a frame because the user asked it to (Ctrl-C); ``checkpoint`` resumes it."""

    def __init__(self, time, frame, checkpoint):
        self.time = time
        self.frame = frame
        self.checkpoint = checkpoint
        super().__init__(f"interrupted at t = {time:.6g} s after frame {frame}")


class Progress:
    """A tqdm bar over simulated time: steps per second and an ETA (a callback every step)."""

    def __init__(self, duration):
        from tqdm import tqdm

        # redrawn twice a second on a terminal; in a log file, a line every 30 s
        every = 0.5 if sys.stderr.isatty() else 30.0
        self.bar = tqdm(total=duration, unit="s sim", mininterval=every, leave=True,
                        bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}{postfix}]")  # fmt: skip

    def __call__(self, sim):
        self.bar.set_postfix_str(f"{sim.step_index / max(sim.wall_clock(), 1e-9):.1f} steps/s", refresh=False)
        self.bar.update(min(sim.time, self.bar.total) - self.bar.n)  # redraws at most every mininterval

    def close(self):
        self.bar.close()


class Checkpoints:
    """Writes the checkpoint (gridwaves.checkpoint) when called: every N frames, on Ctrl-C,
    and when the output cannot write a frame (``run``)."""

    def __init__(self, path, output):
        self.path = path
        self.output = output

    def __call__(self, sim):
        if sim.step_index > 0:  # the initial state is the case itself
            self.save(sim)

    def save(self, sim):
        from .checkpoint import save_checkpoint

        driver = sim.driver_state()  # first: it waits for the frames taken
        save_checkpoint(self.path, sim.case, sim.backend, sim.solver, driver, self.output.position(), sim.held_arrays())

    def run(self, sim):
        """``sim.run()``; a frame that cannot be written leaves a checkpoint at that frame,
        named by the ``OutputError`` (its ``checkpoint``), whose resume writes the frame first."""
        try:
            sim.run(load=False)
        except OutputError as exc:
            self._save_unwritten(sim, exc)
            raise

    def _save_unwritten(self, sim, exc):
        from .checkpoint import save_checkpoint

        # the file system that refused the frame may refuse the checkpoint too: then it
        # goes to the temporary folder
        for path in (Path(self.path), Path(tempfile.gettempdir()) / Path(self.path).name):
            try:
                save_checkpoint(path, sim.case, sim.backend, sim.solver, sim.driver_state(),
                                self.output.position(), sim.held_arrays())  # fmt: skip
            except UserError:
                continue  # the write error stays the one to tell
            exc.checkpoint = path
            return


class StopOnRequest:
    """Ctrl-C: the first finishes the frame, writes the checkpoint and raises ``Interrupted``;
    a second one stops at once. Install with ``with`` around the run; call every frame."""

    def __init__(self, checkpoints):
        self.checkpoints = checkpoints
        self.asked = False
        self._previous = None

    def _ask(self, signum, frame):
        self.asked = True
        signal.signal(signal.SIGINT, signal.default_int_handler)
        LOG.warning("stopping after this frame (Ctrl-C again to stop at once)")

    def __enter__(self):
        self._previous = signal.signal(signal.SIGINT, self._ask)
        return self

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._previous)

    def __call__(self, sim):
        if self.asked:
            self.checkpoints.save(sim)
            raise Interrupted(sim.time, sim.frame_index, self.checkpoints.path)


def log_frame(sim):
    """A debug line per frame (``-v``)."""
    LOG.debug(f"frame {sim.frame_index} at t = {sim.time:.6g} s, step {sim.step_index}, "
              f"water volume {sim.diagnostics().get('water_volume', float('nan')):.6g}")  # fmt: skip


def sibling(out_path, suffix):
    """A path next to the output file: ``<out stem><suffix>``, e.g. ``run_preview`` or ``run_replay.toml``."""
    out_path = Path(out_path)
    return out_path.with_name(out_path.stem + suffix)


def run_case(case, backend, out_path, device=None, progress=True, previews=False, preview_every=None,
             export_mesh=False, export_particles=False, exports=(), control=None, checkpoint_every=0, resume=None,
             on_unstable="stop", max_retries=3, allow_cpu_fallback=False):  # fmt: skip
    """Run ``case`` into ``out_path`` with the callbacks of ``gridwaves run``.

    Args:
        case: the ``Case``.
        backend: "grid" or "sph".
        out_path: the NetCDF file.
        device: Warp device name, or None for the first GPU, else the CPU.
        progress: draw the progress bar.
        previews: draw PNG previews into ``<stem>_preview/`` and an animation ``<stem>.gif``
            (or ``.mp4``) at the end; ``gridwaves run`` does unless ``--no-preview``, other
            callers (sweeps) only when they ask.
        preview_every: frames between previews; default about 40 previews a run.
        export_mesh: write the free surface of every frame to ``<stem>_mesh/frame_NNNN.ply``.
        export_particles: write the particles of every frame to ``<stem>_particles/frame_NNNN.ply``.
        exports: render caches to write as frames come: "usd" (``<stem>.usdc``, one animated
            stage: surface, particles, solids), "vdb" (``<stem>_vdb/frame_NNNN.nvdb``, the
            indicator as a NanoVDB level set); see docs/rendering.md.
        control: a live-control file (``gridwaves.control``); the run then writes the
            replay case ``<stem>_replay.toml``.
        checkpoint_every: frames between checkpoints (``<stem>.checkpoint.npz``); 0 writes
            one only when the run is interrupted.
        resume: a checkpoint file to continue from; the output file is appended to.
        on_unstable: "stop" or "retry" (from the last frame with half the step, up to
            ``max_retries`` times in a row).
        allow_cpu_fallback: run on the CPU, saying so, when a GPU was asked for and there is none.

    Returns:
        The ``Simulation``, in its final state.

    Raises:
        Interrupted: Ctrl-C; the run finished its frame and wrote a checkpoint.
        OutputError: a frame could not be written; its ``checkpoint`` resumes from that frame.
        SimulationUnstable: a step went bad; the file keeps the frames written before.
    """
    from .checkpoint import checkpoint_path, load_checkpoint
    from .device import device_description
    from .schedules import Frames
    from .simulation import Simulation

    loaded = None
    if resume is not None:
        loaded = load_checkpoint(resume)
        if loaded["meta"]["case"].strip() != case.to_toml().strip():
            raise UserError(f"--resume {resume}: the checkpoint is of another case (or other --set values) "
                            f"than {case.path}; give the case and overrides of the run it came from")  # fmt: skip
        if loaded["meta"]["backend"] != backend:
            raise UserError(f"--resume {resume}: the checkpoint is of the {loaded['meta']['backend']} backend; "
                            f"run with --backend {loaded['meta']['backend']}")  # fmt: skip
    sim = Simulation(case, backend, _pick_device(device, allow_cpu_fallback))
    sim.max_retries = max_retries if on_unstable == "retry" else 0
    output = sim.add_output(out_path, resume=None if loaded is None else loaded["meta"]["writer"])
    for k, spec in enumerate(case.spec.outputs, start=1):  # the case's later [[output]] tables
        sim.add_output(sibling(out_path, f"_{spec.name}.nc"), spec.fields, spec.interval,
                       None if loaded is None else loaded["meta"]["driver"]["outputs"][k]["position"],
                       region=spec.region, slice=spec.slice, average=spec.average)  # fmt: skip
    if loaded is not None:
        sim.resume(loaded)
    verb = "appending to" if loaded is not None else "writing"
    LOG.info(f"{backend} backend on {device_description(sim.device)}, {verb} {out_path}")
    notes, closing = [], []
    bar = None
    if progress:
        bar = Progress(case.spec.time.duration)
        sim.add_callback(bar, every="step")
    if previews:
        from .output.previews import Previews

        preview = Previews(case, sibling(out_path, "_preview"), sibling(out_path, ""), preview_every)
        sim.add_callback(preview, every="frame")
        notes.append(f"previews every {preview.every} frame(s) in {preview.folder}")
        closing.append(lambda: (movie := preview.close()) is not None and LOG.info(f"wrote {movie}"))
    if export_mesh:
        from .output.meshes import MeshExport

        sim.add_callback(MeshExport(case, sibling(out_path, "_mesh")), every="frame")
        notes.append(f"surface meshes in {sibling(out_path, '_mesh')}")
    if export_particles:
        from .output.meshes import ParticleExport

        sim.add_callback(ParticleExport(case, sibling(out_path, "_particles")), every="frame")
        notes.append(f"particles in {sibling(out_path, '_particles')}")
    if "usd" in exports:
        from .output.usd import UsdExport

        sim.add_callback(UsdExport(case, sibling(out_path, ".usdc"), backend, append=loaded is not None), every="frame")
        notes.append(f"a USD stage {sibling(out_path, '.usdc')}")
    if "vdb" in exports:
        from .output.vdb import VdbExport

        sim.add_callback(VdbExport(case, sibling(out_path, "_vdb")), every="frame")
        notes.append(f"NanoVDB volumes in {sibling(out_path, '_vdb')}")
    if control is not None:
        from .control import LiveControl

        live = LiveControl(control, case, out_path)
        sim.add_callback(live, before_step=True)
        notes.append(f"watching {control} for wave changes")
        closing.append(lambda: LOG.info(f"wrote {live.write_replay(sibling(out_path, '_replay.toml'))} "
                                        f"({len(live.changes)} change(s))"))  # fmt: skip
    if notes:
        LOG.info("; ".join(notes))
    sim.add_callback(log_frame, every="frame")
    checkpoints = Checkpoints(checkpoint_path(out_path), output)
    if checkpoint_every:
        sim.add_callback(checkpoints, every=Frames(checkpoint_every))
    try:
        with StopOnRequest(checkpoints) as stop:
            sim.add_callback(stop, every="frame")
            checkpoints.run(sim)
    except SimulationUnstable as exc:
        raise SimulationUnstable(exc.cause + f"; {out_path} keeps the frames written before", exc.time, exc.step,
                                 exc.location) from None  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
        # what a run leaves is worth keeping when it stops early: the animation of the
        # frames so far, and the changes made to it
        for close in closing:
            close()
    LOG.info(f"done, {sim.step_index} steps, wrote {out_path}")
    return sim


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
