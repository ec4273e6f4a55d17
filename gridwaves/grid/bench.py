"""``gridwaves bench --backend grid``: time the grid solver's phases on a device.

Runs ``cases/bench_3d.toml`` (or its 2D slice) at N cells per side: a few warm-up
steps (kernel compilation), then ``steps`` steps with a synchronisation around each
phase to time it, then the same steps without those synchronisations for the true
time per step. Reports medians, like the seed paper's table 1, plus the pressure
solver's iterations and throughput. The output phases then take frames through a
simulation's file output (in a temporary directory), after a warm-up frame outside
timing (the first launch of the frame kernels, the file's creation), each timed frame
after a step: ``output`` is a frame's ``collect_frame``; ``output_file`` is what the
step waits for a frame written to NetCDF (the main thread blocked: the arrays, the
diagnostics, the hand-over to the writer thread); ``output_writer`` is the writer
thread's time for that frame, which overlaps the next steps. Medians of three.

With ``profile`` (CUDA only) the same solver then runs two more sets of ``steps`` steps
under Warp's activity timing (``gridwaves.profiling``): as it runs them, and with its
phases launched kernel by kernel.
"""

from __future__ import annotations

import contextlib
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import warp as wp

from .. import profiling
from ..case import load_case
from ..output.frames import collect_frame
from ..simulation import Simulation
from .solver import FlipSolver

BENCH_CASE = Path(__file__).resolve().parents[2] / "cases" / "bench_3d.toml"
OUTPUT_REPEATS = 3  # timed frames of the output phases (after one untimed)
OUTPUT_PHASES = {"output": "a frame's arrays", "output_file": "the step blocked by a frame written to NetCDF",
                 "output_writer": "the writer thread's time per frame, beside the steps"}  # fmt: skip


def bench_case(size, dim, overrides=()):
    """The benchmark case at ``size`` cells per side, 2D or 3D."""
    over = [f"domain.cell_size={1.0 / size}"]
    if dim == 2:
        over += ["domain.dimensions=2", "domain.width=0.0", "wave.0.direction=0.0"]
    return load_case(BENCH_CASE, over + list(overrides))


@contextlib.contextmanager
def uncaptured(solver, solves_too=False):
    """The solver's phases launched kernel by kernel, not as its recorded graphs (its
    phase timing mode); with ``solves_too``, the pressure solver's iterations as well
    (a host read each, so only for the per-kernel profile)."""
    solver.timing = True
    mg = solver.mg if solves_too else None
    if mg is not None:
        mg.record = False
    try:
        yield
    finally:
        solver.timing = False
        if mg is not None:
            mg.record = True


def _seconds(call, device):
    """Wall s of ``call()`` from a synchronised device (what the calling thread waits)."""
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    call()
    return time.perf_counter() - t0


def time_output(solver, case, device, dt):
    """(s of a frame's arrays, s the step is blocked by a frame written to a NetCDF file,
    s of the writer thread per frame), medians over frames each taken after a step of ``dt``."""
    sim = Simulation(case, "grid", solver=solver)
    fields = case.spec.output.fields
    arrays, blocked = [], []
    with tempfile.TemporaryDirectory() as tmp:
        # no frame falls due in the steps taken here but the ones asked for
        output = sim.add_output(f"{tmp}/frames.nc", fields=fields, interval=case.spec.time.duration)
        sim.step(dt)  # warm-up outside timing: frame 0 (module loads, the file's creation), and a step
        output.drain()
        for _ in range(OUTPUT_REPEATS):
            sim.step(dt)
            arrays.append(_seconds(lambda: collect_frame(sim, fields), device))
            sim.step(dt)
            blocked.append(_seconds(lambda: output.write(sim), device))
            output.drain()
        writer = output.writer_seconds()[1:]  # after the warm-up frame's
    return statistics.median(arrays), statistics.median(blocked), statistics.median(writer)


def bench_grid(size, device, dim=3, steps=20, warmup=3, dt=None, pressure_solver=None, overrides=(), profile=False):
    """Time the solver; returns a JSON-ready dict (milliseconds unless named otherwise)."""
    extra = [f'grid.pressure_solver="{pressure_solver}"'] if pressure_solver else []
    case = bench_case(size, dim, extra + list(overrides))
    with profiling.recorder(profile, device) as recorder:
        t0 = time.perf_counter()
        solver = FlipSolver(case, device)
        wp.synchronize_device(device)
        setup = time.perf_counter() - t0
        dt = dt or 0.5 * case.spec.domain.cell_size / 2.0  # a CFL-bounded step at wave speeds
        for _ in range(warmup):
            solver.step(dt)
        with uncaptured(solver):
            iterations = [solver.step(dt)["iterations"] for _ in range(steps)]
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        for _ in range(steps):
            solver.step(dt)
        wp.synchronize_device(device)
        per_step = (time.perf_counter() - t0) / steps
        phases = {k: 1e3 * statistics.median(v) for k, v in solver.phase_seconds.items() if v}
        output = time_output(solver, case, device, dt)
        phases["output"], phases["output_file"], phases["output_writer"] = (1e3 * t for t in output)
        kernels = None
        if profile:
            kernels = profiling.profile_steps(lambda: solver.step(dt), steps, recorder,
                                             lambda: uncaptured(solver, solves_too=True), device)  # fmt: skip
    cells = int(np.prod(solver.box_shape))
    pressure_s = phases["pressure"] / 1e3
    result = {
        "backend": "grid",
        "device": str(device),
        "device_name": device.name if device.is_cuda else "cpu",
        "dimensions": dim,
        "size": size,
        "cells": cells,
        # the cells of the box's height the solver stores (extent.py): the water's reach
        "stored_cells": solver.grid.nx * solver.grid.ny * solver.grid.nz,
        "water_cells": int(np.count_nonzero(solver.active.numpy())),
        "particles": solver.flip_particles.count,
        "pressure_solver": solver.pressure_solver,
        "narrow_band": solver.narrow_band,
        # the share of the box's tiles that the level set and the extrapolation work on
        "active_tiles": solver.tiles.active_fraction(),
        # and the share that the density correction and the frame sums work on
        "wet_tiles": solver.tiles.wet_fraction(),
        "device_memory_high_gb": (wp.get_mempool_used_mem_high(device) / 1e9
                                  if device.is_cuda and wp.is_mempool_enabled(device) else None),
        "dt": dt,
        "steps": steps,
        "setup_s": setup,
        "ms_per_step": 1e3 * per_step,
        "phases_ms": phases,
        "phases_sum_ms": sum(v for k, v in phases.items() if k not in OUTPUT_PHASES),
        "pressure_iterations_median": statistics.median(iterations),
        "pressure_iterations_max": max(iterations),
        "pressure_cells_per_s": cells / pressure_s,
    }
    if kernels is not None:
        result["profile"] = kernels
    return result


def format_report(r):
    lines = [
        f"grid backend, {r['dimensions']}D, {r['size']} cells per side ({r['cells']:,} cells, "
        f"{r['stored_cells']:,} stored, "
        f"{r['water_cells']:,} water, {r['particles']:,} particles, {100 * r['active_tiles']:.0f} % of the tiles "
        f"active, {100 * r['wet_tiles']:.0f} % wet) on {r['device_name']}"
        + (f", {r['device_memory_high_gb']:.1f} GB device memory at most" if r.get("device_memory_high_gb") else ""),
        f"  {r['ms_per_step']:.2f} ms per step (median phases below, each synchronised; sum "
        f"{r['phases_sum_ms']:.2f} ms)",
    ]
    for k, v in r["phases_ms"].items():
        share = 100 * v / r["phases_sum_ms"] if k not in OUTPUT_PHASES else float("nan")
        note = f"  {share:5.1f}%" if k not in OUTPUT_PHASES else f"  ({OUTPUT_PHASES[k]})"
        lines.append(f"    {k:<12s} {v:9.3f} ms" + note)
    lines.append(f"  pressure: {r['pressure_solver']}, {r['pressure_iterations_median']} iterations (max "
                 f"{r['pressure_iterations_max']}), {r['pressure_cells_per_s'] / 1e6:.1f} M cells/s")  # fmt: skip
    if "profile" in r:
        lines.append(profiling.format_report(r["profile"]))
    return "\n".join(lines)
