"""The sweep summary: one NetCDF dataset with the sweep's axes as dimensions.

``summary.nc`` in the sweep folder has one dimension per axis (``backend`` always among
them), a coordinate labelling each (its attribute ``sweep_keys`` lists the case keys the
axis sets; a zipped group has one more coordinate per key along it), and per member cell:

- ``status`` (string) and ``status_code`` (CF flags): pending, completed, broke, unstable, failed;
- ``reason``: the instability's cause or the failure, empty otherwise;
- ``member``, ``file``: the run's id and its NetCDF file, relative to the sweep folder
  (cells that differ only in a setting their backend ignores share one run);
- ``device`` (as Warp named it in the member's process), ``gpu`` (the
  ``CUDA_VISIBLE_DEVICES`` its worker was pinned to, empty when none), ``worker`` and
  ``host`` (where it ran), ``wall_clock`` (s), ``simulated_time`` (s, last frame), ``duration`` (s),
  ``steps``, ``wall_per_simulated_second``, ``breaking_onset_time`` (s),
  ``breaking_onset_x`` (m), ``unstable_time`` (s); NaN where they do not apply;
- what the case's first wave did, measured from the member's output
  (``gridwaves.analysis.measure_response``): ``crest_speed`` (m/s), ``crest_height``
  (m, the peak over the run), ``break_t`` (s), ``break_x`` (m), ``overturned_extent``
  (m), ``runup`` (m) and ``breaker_type`` (string, empty where not measured).
"""

from __future__ import annotations

import os
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import UserError
from . import status as S

SUMMARY_NAME = "summary.nc"
MEMBERS_DIR = "members"

# summary variable -> the status record's key it is read from
TEXT_FROM_RECORD = {"device": "device", "gpu": "cuda_visible_devices", "worker": "worker", "host": "host"}
NUMBERS = {  # summary variable -> (units, long name, how to read it from a record)
    "wall_clock": ("s", "wall-clock time of the run up to its last frame", lambda r: r.get("wall_clock")),
    "simulated_time": ("s", "simulated time of the last frame written", lambda r: r.get("simulated_time")),
    "duration": ("s", "case duration", lambda r: r.get("duration")),
    "steps": ("1", "time steps taken", lambda r: r.get("steps")),
    "wall_per_simulated_second": ("1", "wall-clock seconds per simulated second, from the second frame on",
                                  lambda r: r.get("wall_per_simulated_second")),
    "breaking_onset_time": ("s", "first frame with an overturned column",
                            lambda r: (r.get("breaking_onset") or {}).get("time")),
    "breaking_onset_x": ("m", "x of the overturned columns at the breaking onset",
                         lambda r: (r.get("breaking_onset") or {}).get("x")),
    "unstable_time": ("s", "simulated time of the step that blew up", lambda r: (r.get("unstable") or {}).get("time")),
}  # fmt: skip
# the response of wave 0 (``WaveResponse`` fields) the member's record holds: variable -> (units, long name)
RESPONSE = {
    "crest_speed": ("m s-1", "crest speed of wave 0 before it breaks"),
    "crest_height": ("m", "highest crest of wave 0 above still water"),
    "break_t": ("s", "first frame with an overturned column near wave 0"),
    "break_x": ("m", "x of the overturned columns near wave 0 at its breaking onset"),
    "overturned_extent": ("m", "largest length of overturned columns near wave 0 in one frame"),
    "runup": ("m", "highest water over the shore above still water"),
}
NUMBERS |= {name: (units, long_name, lambda r, name=name: (r.get("response") or {}).get(name))
            for name, (units, long_name) in RESPONSE.items()}  # fmt: skip


def member_paths(out_dir, member):
    """The files of one member in a sweep folder: case (TOML), output (NetCDF), record (JSON), log."""
    base = Path(out_dir) / MEMBERS_DIR / member.stem
    return {"case": base.with_suffix(".toml"), "output": base.with_suffix(".nc"),
            "record": base.with_suffix(".json"), "log": base.with_suffix(".log")}  # fmt: skip


def build_summary(spec, records, out_dir):
    """The summary dataset of a sweep.

    Args:
        spec: the ``SweepSpec``.
        records: member id -> status record, or None for a member that has not ended.
        out_dir: the sweep folder (file paths are stored relative to it).

    Returns:
        An ``xarray.Dataset`` with the axes as dimensions.
    """
    import xarray as xr

    from ..analysis.response import BREAKER_TYPES

    dims = [a.name for a in spec.axes]
    shape = spec.shape
    text = {name: np.full(shape, "", dtype=object)
            for name in (*TEXT_FROM_RECORD, "status", "reason", "member", "file", "breaker_type")}  # fmt: skip
    numbers = {name: np.full(shape, np.nan) for name in NUMBERS}
    for m in spec.members:
        record = records.get(m.id) or {"status": S.PENDING}
        text["status"][m.index] = record["status"]
        text["reason"][m.index] = record.get("reason") or ""
        text["member"][m.index] = m.id
        text["file"][m.index] = str(member_paths(out_dir, m)["output"].relative_to(out_dir))
        for name, key in TEXT_FROM_RECORD.items():
            text[name][m.index] = record.get(key) or ""
        text["breaker_type"][m.index] = (record.get("response") or {}).get("breaker_type") or ""
        numbers["duration"][m.index] = m.case.spec.time.duration
        for name, (_, _, get) in NUMBERS.items():
            if name != "duration":
                value = S.finite_or_none(get(record))
                numbers[name][m.index] = np.nan if value is None else value
    codes = np.vectorize(S.STATUSES.index, otypes=[np.int8])(text["status"])
    data = {
        "status": (dims, text["status"], {"long_name": "outcome of the member", "values": " ".join(S.STATUSES)}),
        "status_code": (dims, codes, {"long_name": "outcome of the member", "flag_meanings": " ".join(S.STATUSES),
                                      "flag_values": np.arange(len(S.STATUSES), dtype=np.int8)}),
        "reason": (dims, text["reason"], {"long_name": "cause of the instability or the failure"}),
        "member": (dims, text["member"], {"long_name": "member id: hash of the backend and the resolved case"}),
        "file": (dims, text["file"], {"long_name": "the member's output file, relative to the sweep folder"}),
        "device": (dims, text["device"], {"long_name": "device the member ran on, as its process named it"}),
        "gpu": (dims, text["gpu"], {"long_name": "CUDA_VISIBLE_DEVICES of the member's worker (its GPU)"}),
        "worker": (dims, text["worker"], {"long_name": "dask worker that ran the member"}),
        "host": (dims, text["host"], {"long_name": "host that ran the member"}),
        "breaker_type": (dims, text["breaker_type"], {"long_name": "breaker type of wave 0",
                                                      "values": " ".join(BREAKER_TYPES)}),
    }  # fmt: skip
    for name, (units, long_name, _) in NUMBERS.items():
        data[name] = (dims, numbers[name], {"units": units, "long_name": long_name})
    coords = {}
    for a in spec.axes:
        coords[a.name] = (a.name, list(a.labels), {"long_name": _axis_long_name(a), "sweep_keys": " ".join(a.keys)})
        for key, values in zip(a.keys, a.values):
            if key != a.name:
                coords[key] = (a.name, list(values), {"long_name": f"case value {key}"})
    attrs = {
        "title": f"gridwaves sweep {spec.name}",
        "sweep_name": spec.name,
        "description": spec.description,
        "sweep_file": str(spec.path),
        "sweep_toml": spec.text,
        "base_case": str(spec.case_path),
        "fixed_overrides": "; ".join(f"{k}={v!r}" for k, v in spec.fixed) or "none",
        "runs": len(spec.unique_members()),
        "gridwaves_version": __version__,
        "history": f"{datetime.now(timezone.utc).isoformat(timespec='seconds')} gridwaves sweep {spec.path}",
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _axis_long_name(axis):
    if axis.name in axis.keys:
        return f"case value {axis.name}" if axis.name != "backend" else "solver backend"
    return f"entry of the zipped group {', '.join(axis.keys)}"


def write_summary(ds, path):
    """Write the summary NetCDF atomically, so a chart drawn meanwhile reads a whole file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    ds.to_netcdf(tmp, engine="netcdf4")
    os.replace(tmp, path)


def open_summary(sweep_dir):
    """The summary of a sweep folder, loaded into memory.

    Raises:
        UserError: the folder or its summary.nc is missing or unreadable.
    """
    import xarray as xr

    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise UserError(f"sweep folder {sweep_dir} not found")
    path = sweep_dir / SUMMARY_NAME
    if not path.is_file():
        raise UserError(f"{sweep_dir} has no {SUMMARY_NAME}: run `gridwaves sweep SWEEP.toml --out {sweep_dir}` first")
    try:
        with xr.open_dataset(path) as ds:
            return ds.load()
    except (OSError, ValueError) as exc:
        raise UserError(f"{path} is not a readable NetCDF file: {exc}") from None


def cells(ds):
    """The summary as a table (pandas DataFrame), one row per member cell, axes as columns."""
    return ds.to_dataframe().reset_index()
