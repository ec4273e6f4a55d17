"""The solver interface both backends implement, and how a backend is found by name.

A backend is a package with a ``make_solver(case, device)`` function returning an
object with the interface of ``Solver``; ``gridwaves.simulation`` knows nothing else
about it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Protocol

from .errors import NotAvailable, UserError

# backend name: the package that implements it
BACKENDS = {"grid": "gridwaves.grid", "sph": "gridwaves.sph"}


@dataclass
class Problem:
    """What ``health()`` reports when a step went bad."""

    cause: str
    location: tuple | None = None


class Solver(Protocol):
    """What the simulation loop calls on a backend's solver.

    Attributes:
        time: simulated time (s).
        step_index: steps taken.
        waves: the resolved ``gridwaves.waves.Wave`` objects in use.
    """

    time: float
    step_index: int
    waves: tuple

    def stable_dt(self) -> float:
        """Largest stable step now (CFL and forces), s."""

    def step(self, dt) -> dict:
        """Advance by dt; returns per-step stats, e.g. {"iterations": 12}."""

    def health(self) -> Problem | None:
        """NaN/Inf, speed past the bound, particles lost; None when the state is good."""

    # The fields below cover the box, or its lowest nz' <= nz cells where the solver stores only
    # those (all air above them: the grid solver, gridwaves/grid/extent.py); the simulation
    # extends them to the box's height for the files and meshes (gridwaves.box_fields).

    def indicator(self):
        """(nx, ny, nz') free-surface indicator at cell centres, < 0 in water (NumPy, or a
        Warp array on the solver's ``device``)."""

    # on_device: the methods below that take it return Warp arrays on the solver's ``device``
    # instead of NumPy ones, without waiting for the device (the series are sampled from them
    # after every step: ``gridwaves.output.series_rows``); such an array may be reused by the
    # method's next call. A solver without a device may return NumPy (it is uploaded)

    def indicator_columns(self, xy, on_device=False):
        """(n, nz') the indicator along the vertical lines through points xy (n, 2)."""

    def velocity(self, on_device=False):
        """(u, v, w), (nx, ny, nz') arrays at cell centres, m/s, NaN in air and solids."""

    # optional: a solver that holds velocities on the cell faces (the grid backend) offers
    # face_velocity() -> (u, v, w) on the faces normal to x, y, z, (nx + 1, ny, nz'), (nx, ny + 1, nz'),
    # (nx, ny, nz' + 1); for one without, the simulation interpolates velocity() to the faces

    def pressure(self, on_device=False):
        """(nx, ny, nz'), Pa: the mean over the steps since ``start_frame()``, weighted by their lengths."""

    def obstacle_loads(self, on_device=False):
        """(bodies, 2, 3): the force (N) and moment (N m, about each body's centre) of the water on
        each body (``gridwaves.loads``: the blocks, then the mesh obstacles) in the last step; on
        the device, (2 bodies,) vec3: body o's force at 2 o, its moment at 2 o + 1."""

    def start_frame(self):
        """Begin the next frame's means (after each frame is written)."""

    def particles(self) -> dict:
        """"position" and "velocity": (N, 3) arrays, and "id" (N,): each particle's identity,
        kept through the run."""

    def diagnostics(self) -> dict:
        """water_volume, kinetic_energy, max_speed, particle_count, density_error."""

    def set_waves(self, waves):
        """Use these resolved waves from the next step."""

    def state(self) -> dict:
        """Everything the next step reads, as host arrays (checkpoints, retries)."""

    def restore(self, state):
        """Put a ``state()`` back; on the CPU the run then replays bit for bit."""


def make_solver(case, backend, device):
    """Build the backend's solver for ``case`` on a Warp ``device``.

    Raises:
        UserError: an unknown backend name, or the case does not fit the device.
    """
    from .device import check_memory, init_warp

    if backend not in BACKENDS:
        raise UserError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    init_warp()
    try:
        module = importlib.import_module(BACKENDS[backend])
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith(BACKENDS[backend]):
            raise NotAvailable(f"the {backend} backend is not part of this installation yet") from None
        raise
    needed = estimate_memory(case, backend)
    if needed is not None:
        check_memory(needed, device, f"the {backend} backend for {case.name}")
    return module.make_solver(case, device)


def estimate_memory(case, backend):
    """Device memory (bytes) the backend will allocate for ``case``, or None where it gives no estimate."""
    estimate = getattr(importlib.import_module(BACKENDS[backend]), "estimate_memory", None)
    return None if estimate is None else estimate(case)


def backend_notes(case):
    """What each backend says about how it would run ``case``, for ``gridwaves check``."""
    notes = []
    for path in BACKENDS.values():
        check_notes = getattr(importlib.import_module(path), "check_notes", None)
        if check_notes is not None:
            notes += check_notes(case)
    return notes
