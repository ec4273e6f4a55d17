"""Benchmark of the SPH backend: a 3D dam-break block, per-phase and per-substep times,
against Warp's own weakly compressible SPH example at the same particle count.

``bench_sph(particles, device)`` returns a JSON-serialisable dict; ``gridwaves bench
--backend sph`` prints it. Phase times come from steps launched phase by phase with
synchronising timers (``wp.ScopedTimer(synchronize=True)``); the substep time from whole
steps as the solver runs them (one captured graph on CUDA devices with conditional
graphs), synchronised before and after. Medians over the timed steps.

It also times the neighbour search against ``wp.HashGrid`` (``bench_neighbours``): the
uniform grid with particles sorted by cell (sort, reorder, bin, lists) against a hash
grid build and the same lists filled with ``wp.hash_grid_query`` in the grid's cell
order, on the same particles.
"""

from __future__ import annotations

import contextlib
import io
import math
import time

import numpy as np
import warp as wp

from .. import profiling
from ..case import Case, validate_raw
from .neighbours import NeighbourLists
from .solver import SphSolver

wp.set_module_options({"enable_backward": False})

WARMUP_STEPS = 3
BLOCK = 0.4  # m: edge of the water cube at t = 0


def dam_break_case(particles: int) -> Case:
    """A water cube of edge 0.4 m holding about ``particles`` particles, at one end of a tank
    three times as long and half again as high, released at t = 0."""
    n = max(4, round(particles ** (1.0 / 3.0)))
    s = BLOCK / n
    raw = {
        "title": f"SPH benchmark, {n**3} particles",
        "domain": {"dimensions": 3, "length": 3 * BLOCK, "width": BLOCK, "height": 1.5 * BLOCK, "cell_size": 2 * s},
        "water": {"level": 0.0},
        "column": [{"min": [0.0, 0.0, 0.0], "max": [BLOCK, BLOCK, BLOCK]}],
        "time": {"duration": 1.0, "max_dt": 0.001},
        "output": {"interval": 0.1, "fields": ["eta"]},
        "sph": {"spacing": s},
    }
    return Case(validate_raw(raw, "<sph benchmark>"), None, raw)


@wp.kernel
def hashgrid_lists(grid: wp.uint64, x: wp.array(dtype=wp.vec3), radius: float, lists: NeighbourLists):
    """Fluid neighbour lists from a wp.HashGrid query, threads in the grid's cell order."""
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    xi = x[i]
    cap = lists.fluid.shape[0]
    n = int(0)
    for j in wp.hash_grid_query(grid, xi, radius):
        d = xi - x[j]
        if j != i and wp.dot(d, d) < radius * radius:
            if n < cap:
                lists.fluid[n, i] = j
            n += 1
    lists.fluid_count[i] = wp.min(n, cap)


def _times_ms(fn, repeats, device):
    """ms of each of ``repeats`` calls of fn, synchronised before and after."""
    times = []
    for _ in range(repeats):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        times.append(1000.0 * (time.perf_counter() - t0))
    return times


def _median_ms(fn, repeats, device):
    return float(np.median(_times_ms(fn, repeats, device)))


def bench_neighbours(solver: SphSolver, repeats: int = 10) -> dict:
    """Median ms of one neighbour search on the solver's current particles: the sorted
    uniform grid (what the solver uses: sort, reorder, bin, fluid and boundary lists) and
    wp.HashGrid (build and fluid lists, no reordering), whether both find the same fluid
    neighbour counts, and one neighbour loop on sorted and on unsorted particles."""
    dev = solver.device
    f = solver.fluid
    g = solver.fluid_grid.grid
    uniform = _median_ms(solver._update_neighbourhoods, repeats, dev)
    counts = solver.neighbours.lists.fluid_count.numpy().copy()
    ident = f.ident.numpy().copy()
    hashgrid = wp.HashGrid(g.nx, g.ny, g.nz, device=dev)
    hashgrid.reserve(f.count)
    lists = solver.neighbours.lists

    def hashed():
        hashgrid.build(f.x, solver.radius)
        wp.launch(hashgrid_lists, dim=f.count, inputs=[hashgrid.id, f.x, solver.radius, lists], device=dev)

    hashed_ms = _median_ms(hashed, repeats, dev)
    same = bool(np.array_equal(lists.fluid_count.numpy(), counts) and np.array_equal(f.ident.numpy(), ident))
    # what sorting buys the neighbour loops of a step (5, and 2 per density iteration):
    # the density loop on cell-sorted particles, then on the same particles in a random
    # order, as a hash grid leaves a fluid that has mixed
    sorted_ms = _median_ms(solver._compute_density, repeats, dev)
    f.reorder(wp.array(np.random.default_rng(0).permutation(f.count).astype(np.int32), dtype=int, device=dev))
    solver.neighbours.build(f.xp, solver.fluid_grid, solver.boundary.xv, solver.boundary_grid, solver.radius)
    hashed()  # the boundary lists above hold for any order; the fluid lists now come from the hash grid
    shuffled_ms = _median_ms(solver._compute_density, repeats, dev)
    solver._update_neighbourhoods()  # back to the solver's own order and lists
    solver._compute_density()
    return {"uniform_grid_ms": uniform, "hashgrid_ms": hashed_ms, "hashgrid_over_uniform": hashed_ms / uniform,
            "same_neighbour_counts": same, "density_loop_sorted_ms": sorted_ms,
            "density_loop_unsorted_ms": shuffled_ms}  # fmt: skip


def bench_warp_example(particles: int, device, steps: int) -> dict:
    """ms per substep of warp.examples.core.example_sph with about ``particles`` particles.

    The example fixes its smoothing length (0.8) in its constructor and derives the particle
    count, 32000 / h^3, from it; the subclass holds the smoothing length that gives the
    requested count instead (PERF_ANCHORS.md varies it the same way)."""
    from warp.examples.core import example_sph

    h = (32000.0 / particles) ** (1.0 / 3.0)

    class Sized(example_sph.Example):
        @property
        def smoothing_length(self):
            return h

        @smoothing_length.setter
        def smoothing_length(self, value):
            pass  # keep ours

    with wp.ScopedDevice(device), contextlib.redirect_stdout(io.StringIO()):
        example = Sized(stage_path=None)
        example.sim_step_to_frame_ratio = 1  # one substep per step()
        for _ in range(WARMUP_STEPS):
            example.step()
        ms = _median_ms(example.step, steps, wp.get_device(device))
    return {"particles": int(example.n), "ms_per_substep": ms}


@contextlib.contextmanager
def uncaptured(solver: SphSolver):
    """The solver's steps launched phase by phase, not as its captured graph (its phase
    timing mode)."""
    solver.timings = {}
    try:
        yield
    finally:
        solver.timings = None


def bench_sph(particles: int, device, steps: int = 50, profile: bool = False) -> dict:
    """Time the SPH backend (``_bench_sph``); with ``profile`` (CUDA only) add the per-kernel
    profile of ``steps`` more steps, as run and phase by phase (``gridwaves.profiling``)."""
    device = wp.get_device(device)
    with profiling.recorder(profile, device) as recorder:
        return _bench_sph(particles, device, steps, recorder)


def _bench_sph(particles: int, device, steps: int, recorder=None) -> dict:
    """Time the SPH backend on a 3D dam break of about ``particles`` particles.

    Returns:
        dict with the particle count, per-phase median ms (neighbours, pressure: density
        and both solves, forces: gravity, waves and viscosity, integration), the median
        substep ms (and the mean) and whether it ran as a captured graph, mean (and
        median) solver iterations, the
        density error, what all steps went through (largest density error and iteration
        count, shortest step, the first problem health() reported or None), the
        neighbour-search comparison, Warp's example_sph ms per substep at the same count
        and the ratio of the two substep times.
    """
    case = dam_break_case(particles)
    solver = SphSolver(case, device)
    # what every step of the run went through, so that a time is never quoted for a run
    # that went bad: health() reads the step's report and adds no read-back
    seen = {"density_error_max": 0.0, "iterations_max": 0, "dt_min_s": math.inf, "health": None}

    def step():
        dt = min(solver.stable_dt(), case.spec.time.max_dt)
        result = solver.step(dt)
        seen["density_error_max"] = max(seen["density_error_max"], solver.density_error)
        seen["iterations_max"] = max(seen["iterations_max"], result["iterations"])
        seen["dt_min_s"] = min(seen["dt_min_s"], dt)
        problem = solver.health()
        if problem is not None and seen["health"] is None:
            seen["health"] = f"step {solver.step_index}, t = {solver.time:.4g} s: {problem.cause}"
        return result

    for _ in range(WARMUP_STEPS):
        step()
    with uncaptured(solver):
        for _ in range(steps):
            step()
        phases = {name: float(np.median(ms)) * (len(ms) // steps) for name, ms in solver.timings.items()}

    stats = []

    def timed_step():
        stats.append(step())

    substeps = _times_ms(timed_step, steps, device)
    substep = float(np.median(substeps))
    kernels = None
    if recorder is not None:
        kernels = profiling.profile_steps(step, steps, recorder, lambda: uncaptured(solver), device)
    warp_example = bench_warp_example(solver.fluid.count, device, steps)
    result = {
        "device": str(device),
        "particles": solver.fluid.count,
        "boundary_samples": int(solver.boundary.x.shape[0]),
        "solver": solver.pressure_solver.method,
        "phases_ms": phases,
        "substep_ms": substep,
        # the iterations vary between steps (a few take many): the mean step, beside the median
        "substep_mean_ms": float(np.mean(substeps)),
        "captured": solver.captured,
        "iterations": float(np.mean([s["iterations"] for s in stats])),
        "iterations_median": float(np.median([s["iterations"] for s in stats])),
        "divergence_iterations": float(np.mean([s["divergence_iterations"] for s in stats])),
        "density_error": solver.density_error,
        "dt_s": solver._dt_previous,
        **seen,
        "steps_run": solver.step_index,
        "time_s": solver.time,
        "neighbours": bench_neighbours(solver),
        "warp_example_particles": warp_example["particles"],
        "warp_example_ms_per_substep": warp_example["ms_per_substep"],
        "ratio_to_warp_example": substep / warp_example["ms_per_substep"],
        "steps_timed": steps,
        "note": "substep includes the step's one read-back of its counters; "
        + ("phases from uncaptured steps" if solver.captured else "uncaptured on this device"),
        "spacing_m": solver.spacing,
        "kernel_support_m": solver.radius,
        "mean_neighbours": float(math.nan if solver.fluid.count == 0 else solver.neighbours.lists.fluid_count.numpy().mean()),
    }
    if kernels is not None:
        result["profile"] = kernels
    return result
