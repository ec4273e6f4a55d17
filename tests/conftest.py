"""Shared test helpers: the CPU Warp device, case loading, and running a solver."""

import os
from pathlib import Path

import pytest

# Under pytest-xdist (the README's test command runs the suite on every core) each worker
# compiles into a kernel cache of its own.
if os.environ.get("PYTEST_XDIST_WORKER"):
    from gridwaves.device import process_kernel_cache

    os.environ["WARP_CACHE_PATH"] = str(process_kernel_cache("test-workers", os.environ["PYTEST_XDIST_WORKER"]))

CASES = Path(__file__).resolve().parents[1] / "cases"


@pytest.fixture(autouse=True)
def _close_dropped_files():
    """Collect what a test dropped before the next one starts. xarray closes a file whose
    dataset nobody holds when the garbage collector finds it, in whatever thread is running;
    HDF5 here is not thread safe, and a close that landed while the next test's frame writer
    (its own thread) opened a file failed that write ("NetCDF: HDF error") or crashed."""
    yield
    import gc

    gc.collect()


@pytest.fixture(scope="session")
def cpu():
    from gridwaves.device import init_warp

    wp = init_warp()
    return wp.get_device("cpu")


def case_with(name, *overrides):
    from gridwaves.case import load_case

    return load_case(CASES / name, list(overrides))


def advance(solver, until, max_dt=None):
    """Step a solver to time ``until`` as the simulation loop would, checking health; its
    mean pressure then covers these steps, as a frame's does."""
    from gridwaves.simulation import landing_step

    solver.start_frame()
    cap = max_dt or solver.case.spec.time.max_dt
    while solver.time < until - 1e-9:
        solver.step(landing_step(min(solver.stable_dt(), cap), until - solver.time))
        problem = solver.health()
        assert problem is None, problem


def set_sph_state(solver, x=None, v=None):
    """Set an SPH solver's particle positions and/or velocities (n, 3, in the solver's
    current order) through its state() and restore(), which rebuild what a step leaves
    (neighbourhoods, densities, state check)."""
    state = solver.state()
    if x is not None:
        state["x"] = x.astype("float32")
    if v is not None:
        state["v"] = v.astype("float32")
    solver.restore(state)


def set_sph_clock(solver, dt):
    """Put a step of dt at the solver's time on its device clock, as a step does as it
    begins, for running one stage of a step alone."""
    import warp as wp

    solver._set_clock(dt)
    wp.copy(solver.clock, solver._clock_host)


def run_to_file(case, backend, path, device):
    """Run a whole case through the shared loop and writer; returns the open xarray Dataset and the solver."""
    import xarray as xr

    from gridwaves import Simulation

    sim = Simulation(case, backend, device)
    sim.add_output(path)
    sim.run(load=False)
    return xr.open_dataset(path), sim.solver


def highest_crest(ds):
    """(t in s, x of the highest eta, that eta) per frame of a 2D output file: the crest of
    a single wave, as the solitary-wave tests read it."""
    import numpy as np

    t = (ds.time - ds.time[0]).dt.total_seconds().values
    eta = ds.eta.isel(y=0).values
    return t, ds.x.values[np.nanargmax(eta, axis=1)], np.nanmax(eta, axis=1)
