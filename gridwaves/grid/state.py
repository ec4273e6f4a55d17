"""What the grid solver carries from one step to the next, and what it rebuilds.

Every device array of a ``FlipSolver`` is in exactly one group below, by its attribute
path (``levelset.phi``; ``vel.0`` for an entry of a list; a prefix such as ``mg`` covers
everything under it):

- CARRIED: what a step leaves for the next one. ``state()`` saves these and ``restore()``
  puts them back, so a checkpoint holds exactly them (plus the particles and a few scalars).
- REBUILT: written within every step before that step reads it, from the carried state.
- FIXED: set from the case (solids) or the waves (``set_waves``), never by a step.
- OUTPUT: scratch of the output readers (fields, gauges), rebuilt by each read.

tests/unit/test_grid_state.py fails when the solver holds an array no group names, so an
array added to the step cannot silently be left out of checkpoints.
"""

from __future__ import annotations

import numpy as np

from ..box_fields import extend

CARRIED = {  # state() key: path
    "vel0": "vel.0", "vel1": "vel.1", "vel2": "vel.2", "phi": "levelset.phi", "q": "q",
    "q_density": "density_correction.q", "speed": "speed", "pressure_sum": "pressure_sum",
}  # fmt: skip
CARRIED_BAND = {"band_phi": "band.phi", "band_displacement": "band.displacement", "band_anchor": "band.anchor"}
PARTICLES = {"particle_x": "flip_particles.x", "particle_v": "flip_particles.v", "particle_z0": "flip_particles.z0",
             "particle_id": "flip_particles.ident"}  # fmt: skip
AFFINE = {"affine0": "flip_particles.c.0", "affine1": "flip_particles.c.1", "affine2": "flip_particles.c.2"}
SCALARS = {"time": "time", "step_index": "step_index", "last_dt": "last_dt", "pressure_elapsed": "_pressure_elapsed"}

REBUILT = (
    "vel_old", "mass", "rest", "valid", "_scratch", "_valid_scratch", "active", "diag", "cx", "cy", "cz", "rhs",
    "flags", "offender", "clock", "levelset._fixed", "levelset._d0", "levelset._d1", "tiles",
    "density_correction.density", "density_correction.unknowns", "density_correction.excess",
    "band.faces", "band._scalar", "band.counts", "band.missing", "band.offset", "band.budget", "band._crowding",
    "band._tally", "flip_particles.keys", "flip_particles.order", "flip_particles.cell_start",
    "flip_particles.cell_end", "flip_particles._scratch_vec", "flip_particles._scratch_float",
    "flip_particles._scratch_int", "mg",
)  # fmt: skip
FIXED = ("nodes", "weights", "solid", "closed", "wave_table", "sponges")
OUTPUT = ("_out", "_columns", "_column_xy", "_mean_pressure", "body_loads")


def stored_top(state):
    """The cells of the box's height a saved state covers (extent.py)."""
    return int(state["phi"].shape[2])


def extended(state, top):
    """``state`` with its grid arrays extended upwards to ``top`` cells, each new cell or face
    a copy of the array's top one (the air there)."""
    extra = top - stored_top(state)
    out = dict(state)
    for key in {**CARRIED, **CARRIED_BAND}:
        if key in out and np.ndim(out[key]) == 3:
            out[key] = extend(out[key], out[key].shape[2] + extra)
    return out


def resolve(solver, path):
    """The object at an attribute path such as ``levelset.phi`` or ``vel.0``."""
    obj = solver
    for part in path.split("."):
        obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
    return obj


def _arrays(solver):
    """(key, path) of the device arrays that state() saves whole."""
    pairs = dict(CARRIED)
    if solver.band is not None:
        pairs.update(CARRIED_BAND)
    return pairs


def _particle_arrays(solver):
    return {**PARTICLES, **(AFFINE if solver.apic else {})}


def save(solver):
    """The carried state as host arrays (particle arrays trimmed to the particle count)."""
    n = solver.flip_particles.count
    out = {key: getattr(solver, attr) for key, attr in SCALARS.items()}
    out.update({key: resolve(solver, path).numpy().copy() for key, path in _arrays(solver).items()})
    out.update({key: resolve(solver, path).numpy()[:n].copy() for key, path in _particle_arrays(solver).items()})
    out["particle_next_id"] = solver.flip_particles.next_ident
    if solver.band is not None:
        out["band_counters"] = np.array([solver.band.spawned, solver.band.removed])
    return out


def load(solver, state):
    """Put back what ``save`` returned."""
    pt = solver.flip_particles
    n = len(state["particle_x"])
    pt.reserve(n)
    pt.count = n
    pt.next_ident = int(state["particle_next_id"])
    for key, path in _particle_arrays(solver).items():
        values = state[key]
        padded = np.zeros((pt.capacity,) + values.shape[1:], values.dtype)
        padded[:n] = values
        resolve(solver, path).assign(padded)
    for key, path in _arrays(solver).items():
        resolve(solver, path).assign(state[key])
    if solver.band is not None:
        solver.band.spawned, solver.band.removed = (int(v) for v in state["band_counters"])
    for key, attr in SCALARS.items():
        setattr(solver, attr, type(getattr(solver, attr))(state[key]))
