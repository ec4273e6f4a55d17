"""``gridwaves bench --backend grid``: time the grid solver's phases on a device.

Runs ``cases/bench_3d.toml`` (or its 2D slice) at N cells per side: a few warm-up
steps (kernel compilation), then ``steps`` steps with a synchronisation around each
phase to time it, then the same steps without those synchronisations for the true
time per step. Reports medians, like the seed paper's table 1, plus the pressure
solver's iterations and throughput.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import warp as wp

from ..case import load_case
from ..output.frames import collect_frame
from ..simulation import Simulation
from .solver import FlipSolver

BENCH_CASE = Path(__file__).resolve().parents[2] / "cases" / "bench_3d.toml"


def bench_case(size, dim, overrides=()):
    """The benchmark case at ``size`` cells per side, 2D or 3D."""
    over = [f"domain.cell_size={1.0 / size}"]
    if dim == 2:
        over += ["domain.dimensions=2", "domain.width=0.0", "wave.0.direction=0.0"]
    return load_case(BENCH_CASE, over + list(overrides))


def bench_grid(size, device, dim=3, steps=20, warmup=3, dt=None, pressure_solver=None, overrides=()):
    """Time the solver; returns a JSON-ready dict (milliseconds unless named otherwise)."""
    extra = [f'grid.pressure_solver="{pressure_solver}"'] if pressure_solver else []
    case = bench_case(size, dim, extra + list(overrides))
    t0 = time.perf_counter()
    solver = FlipSolver(case, device)
    wp.synchronize_device(device)
    setup = time.perf_counter() - t0
    dt = dt or 0.5 * case.spec.domain.cell_size / 2.0  # a CFL-bounded step at wave speeds
    for _ in range(warmup):
        solver.step(dt)
    solver.timing = True
    iterations = []
    for _ in range(steps):
        iterations.append(solver.step(dt)["iterations"])
    solver.timing = False
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        solver.step(dt)
    wp.synchronize_device(device)
    per_step = (time.perf_counter() - t0) / steps
    sim = Simulation(case, "grid", solver=solver)
    solver.velocity()  # first call builds cached masks; time a later frame
    t0 = time.perf_counter()
    collect_frame(sim, case.spec.output.fields)
    output = time.perf_counter() - t0
    phases = {k: 1e3 * statistics.median(v) for k, v in solver.phase_seconds.items() if v}
    phases["output"] = 1e3 * output
    cells = solver.grid.nx * solver.grid.ny * solver.grid.nz
    pressure_s = phases["pressure"] / 1e3
    return {
        "backend": "grid",
        "device": str(device),
        "device_name": device.name if device.is_cuda else "cpu",
        "dimensions": dim,
        "size": size,
        "cells": cells,
        "water_cells": int(np.count_nonzero(solver.active.numpy())),
        "particles": solver.flip_particles.count,
        "pressure_solver": solver.pressure_solver,
        "narrow_band": solver.narrow_band,
        "dt": dt,
        "steps": steps,
        "setup_s": setup,
        "ms_per_step": 1e3 * per_step,
        "phases_ms": phases,
        "phases_sum_ms": sum(v for k, v in phases.items() if k != "output"),
        "pressure_iterations_median": statistics.median(iterations),
        "pressure_iterations_max": max(iterations),
        "pressure_cells_per_s": cells / pressure_s,
    }


def format_report(r):
    lines = [
        f"grid backend, {r['dimensions']}D, {r['size']} cells per side ({r['cells']:,} cells, "
        f"{r['water_cells']:,} water, {r['particles']:,} particles) on {r['device_name']}",
        f"  {r['ms_per_step']:.2f} ms per step (median phases below, each synchronised; sum "
        f"{r['phases_sum_ms']:.2f} ms)",
    ]
    for k, v in r["phases_ms"].items():
        share = 100 * v / r["phases_sum_ms"] if k != "output" else float("nan")
        lines.append(f"    {k:<12s} {v:9.3f} ms" + (f"  {share:5.1f}%" if k != "output" else "  (once per frame)"))
    lines.append(f"  pressure: {r['pressure_solver']}, {r['pressure_iterations_median']} iterations (max "
                 f"{r['pressure_iterations_max']}), {r['pressure_cells_per_s'] / 1e6:.1f} M cells/s")  # fmt: skip
    return "\n".join(lines)
