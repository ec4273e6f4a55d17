"""What became of a member: its status record (JSON) and what its output file shows.

Every member has, next to its NetCDF file, a JSON record written when it ends:

- ``completed``: ran to the case duration, the surface never overturned;
- ``broke``: ran to the case duration and overturned (a frame with surface_crossings >= 3
  over water on the floor, ``gridwaves.analysis.breaking_onset``);
- ``unstable``: the solver blew up (``SimulationUnstable``); ``reason`` is its cause;
- ``failed``: anything else (bad input, a crash, a timeout); ``reason`` says what.

``pending`` marks, in the summary only, a member that has not ended yet.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

PENDING, COMPLETED, BROKE, UNSTABLE, FAILED = "pending", "completed", "broke", "unstable", "failed"
STATUSES = (PENDING, COMPLETED, BROKE, UNSTABLE, FAILED)
# outcomes that a re-run would only repeat; a failed or unfinished member runs again
FINISHED = (COMPLETED, BROKE, UNSTABLE)
# a last frame this close to the duration (relative) has reached it; frames land on it exactly
DURATION_TOLERANCE = 1e-6


def write_record(path, record):
    """Write a status record as JSON, atomically (a reader never sees half a file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(record, indent=2, allow_nan=False, default=_json_default) + "\n")
    os.replace(tmp, path)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def read_record(path):
    """The status record at ``path``, or None when it is missing or unreadable."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and record.get("status") in STATUSES else None


def finite_or_none(value):
    """A float for JSON: None for NaN, inf or None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def wall_per_simulated_second(t, wall):
    """Wall-clock seconds per simulated second of a run.

    Measured from the second frame (frame 1) to the last, so that what the first output
    interval pays once (compiling or loading Warp kernels, first allocations) does not
    count; runs with fewer than three frames use the whole run.

    Args:
        t: simulated time of each frame (s).
        wall: wall-clock time of each frame since the run started (s).
    """
    t, wall = np.asarray(t, dtype=float), np.asarray(wall, dtype=float)
    if t.size >= 3 and t[-1] > t[1]:
        return float((wall[-1] - wall[1]) / (t[-1] - t[1]))
    if t.size and t[-1] > 0:
        return float(wall[-1] / t[-1])
    return math.nan


def inspect_output(path, duration, measure=False):
    """What a member's output file shows.

    Args:
        path: the NetCDF file of a run.
        duration: the case duration (s) the run was meant to reach.
        measure: also measure what its first wave did (``response``).

    Returns:
        dict with ``complete`` (its last frame reached ``duration``), ``frames``,
        ``simulated_time`` (s, last frame), ``steps``, ``wall_clock`` (s, last frame),
        ``wall_per_simulated_second``, ``breaking_onset`` ({time, x, y, columns} or
        None) and, with ``measure``, ``response``: the ``WaveResponse`` of wave 0 as a
        dict (``gridwaves.analysis.measure_response``), None for a case without waves;
        None when the file is missing, unreadable or has no frame.
    """
    import xarray as xr

    from ..analysis.dataset import seconds
    from ..analysis.events import breaking_onset
    from ..output import names as N

    path = Path(path)
    if not path.is_file():
        return None
    try:
        ds = xr.open_dataset(path)
    except (OSError, ValueError):
        return None
    with ds:
        if ds.sizes.get(N.TIME, 0) == 0:
            return None
        t = seconds(ds)
        wall = ds["wall_clock"].values if "wall_clock" in ds else np.full(t.shape, np.nan)
        steps = ds["steps"].values[-1] if "steps" in ds else np.nan
        onset = breaking_onset(ds) if N.CROSSINGS in ds else None
        response = _response(ds) if measure else None
    return {
        "complete": bool(t[-1] >= duration * (1.0 - DURATION_TOLERANCE)),
        "frames": int(t.size),
        "simulated_time": float(t[-1]),
        "steps": finite_or_none(steps),
        "wall_clock": finite_or_none(wall[-1]),
        "wall_per_simulated_second": finite_or_none(wall_per_simulated_second(t, wall)),
        "breaking_onset": None if onset is None else
        {"time": onset.time, "x": onset.x, "y": onset.y, "columns": onset.columns},
    } | ({"response": response} if measure else {})  # fmt: skip


def _response(ds):
    """The response of wave 0 as a JSON-friendly dict, or None when the case has no wave."""
    from ..analysis.dataset import case_of
    from ..analysis.response import measure_response
    from ..errors import UserError

    if not case_of(ds).spec.wave:
        return None
    try:
        return measure_response(ds).as_record()
    except UserError:  # a file cut short before its surface fields: nothing to measure
        return None


def outcome_of(info):
    """``broke`` or ``completed`` for a complete run (``inspect_output``), else None."""
    if info is None or not info["complete"]:
        return None
    return BROKE if info["breaking_onset"] is not None else COMPLETED


def is_finished(record, output, duration):
    """True when a member need not run again.

    A completed or broken member counts only while its file still reaches the case
    duration (a file replaced or cut short runs again); an unstable one while its file
    exists. Failed members and members without a record run again.
    """
    if record is None or record.get("status") not in FINISHED:
        return False
    if record["status"] == UNSTABLE:
        return Path(output).is_file()
    return outcome_of(inspect_output(output, duration)) is not None
