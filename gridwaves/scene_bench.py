"""``gridwaves bench --case CASE``: time a real scene's steps over its breaking phase.

The flat-water benchmarks (``grid/bench.py``, ``sph/bench.py``) time a scene whose surface
never moves. This one runs a case file on either backend: it advances the solver from
t = 0 to a start time (by default the first wave's breaking time, where a case has one,
else half its duration) with the steps the driver would take, then times ``steps`` more,
each synchronised: the stable step's read, the step and the health check, as the driver
does them, but no frame output and no gauges. The steps before the start are the warm-up
(kernels compiled, graphs recorded), outside timing.
"""

from __future__ import annotations

import importlib
import math
import statistics
import time

import warp as wp

from . import profiling
from .errors import UserError
from .simulation import Simulation
from .solvers import BACKENDS, make_solver
from .waves import load_waves

WARMUP_STEPS = 3  # at least this many steps before timing, even from t = 0


def default_start(case):
    """The time to start timing at (s), and why: the earliest breaking time of the case's
    waves if one falls inside the run, else half the duration."""
    duration = case.spec.time.duration
    breaks = [t for t in (w.breaking_time() for w in load_waves(case)) if math.isfinite(t) and t < duration]
    if breaks:
        return min(breaks), "first wave's breaking time"
    return duration / 2, "half the duration (no wave breaks inside the run)"


def bench_scene(case, backend, device, start=None, steps=20, profile=False):
    """Time ``steps`` steps of ``case`` on ``backend`` from simulated time ``start`` (s).

    Returns:
        JSON-ready dict: the start asked for and why, the timed window, ms per step (median
        and mean), the steps' dt (mean, min, max), steps per simulated second (1 / mean dt),
        wall seconds per simulated second (the timed steps' wall time over the time they
        covered), the warm-up's wall time, and with ``profile`` the per-kernel profile of
        ``steps`` further steps (``gridwaves.profiling``).

    Raises:
        UserError: a start outside [0, duration).
        SimulationUnstable: a step went bad before or during timing.
    """
    duration = case.spec.time.duration
    why = "--from"
    if start is None:
        start, why = default_start(case)
    if not 0.0 <= start < duration:
        raise UserError(f"--from {start:g}: must be at least 0 s and before the case's duration, {duration:g} s")
    with profiling.recorder(profile, device) as recorder:
        solver = make_solver(case, backend, device)
        sim = Simulation(case, backend, device, solver=solver)
        t0 = time.perf_counter()
        while solver.time < start - 1e-9 * max(1.0, start):
            sim.step(towards=start)
        while solver.step_index < WARMUP_STEPS:
            sim.step()
        wp.synchronize_device(device)
        warmup_s = time.perf_counter() - t0
        warmup_steps, timed_from = solver.step_index, solver.time
        walls, dts = [], []
        for _ in range(steps):
            t0 = time.perf_counter()
            dts.append(sim.step())
            wp.synchronize_device(device)
            walls.append(time.perf_counter() - t0)
        kernels = None
        if profile:
            uncaptured = importlib.import_module(f"{BACKENDS[backend]}.bench").uncaptured
            kernels = profiling.profile_steps(lambda: sim.step(), steps, recorder,
                                              lambda: uncaptured(solver), device)  # fmt: skip
    simulated = sum(dts)
    result = {
        "backend": backend,
        "case": case.name,
        "dimensions": case.spec.domain.dimensions,
        "cell_size_m": case.spec.domain.cell_size,
        "device": str(device),
        "device_name": device.name if device.is_cuda else "cpu",
        "start_s": start,
        "start_from": why,
        "warmup_steps": warmup_steps,
        "warmup_s": warmup_s,
        "timed_from_s": timed_from,
        "timed_to_s": timed_from + simulated,
        "steps": steps,
        "ms_per_step": 1e3 * statistics.median(walls),
        "ms_per_step_mean": 1e3 * statistics.mean(walls),
        "dt_mean_s": simulated / steps,
        "dt_min_s": min(dts),
        "dt_max_s": max(dts),
        "steps_per_simulated_s": steps / simulated,
        "wall_s_per_simulated_s": sum(walls) / simulated,
        "particles": solver.diagnostics()["particle_count"],
    }
    if kernels is not None:
        result["profile"] = kernels
    return result


def format_report(r):
    """The result of ``bench_scene`` as text."""
    lines = [
        f"{r['backend']} backend, case {r['case']} on {r['device_name']}: {r['steps']} steps from "
        f"t = {r['timed_from_s']:.4g} s to {r['timed_to_s']:.4g} s (start {r['start_s']:.4g} s: {r['start_from']}; "
        f"{r['warmup_steps']} steps before, {r['warmup_s']:.1f} s)",
        f"  {r['ms_per_step']:.2f} ms per step (median; mean {r['ms_per_step_mean']:.2f}), dt {r['dt_mean_s']:.3g} s "
        f"(min {r['dt_min_s']:.3g}, max {r['dt_max_s']:.3g})",
        f"  {r['steps_per_simulated_s']:.1f} steps per simulated second, {r['wall_s_per_simulated_s']:.3g} wall s per "
        f"simulated s ({r['particles']:,} particles)",
    ]
    if "profile" in r:
        lines.append(profiling.format_report(r["profile"]))
    return "\n".join(lines)
