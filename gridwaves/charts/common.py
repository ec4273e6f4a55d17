"""What both charts read from a sweep folder: its summary, its axes and its member files."""

from __future__ import annotations

from pathlib import Path

from ..errors import UserError
from ..sweep import status as S
from ..sweep.summary import cells, open_summary

BACKEND = "backend"
BACKEND_COLOURS = {"grid": "tab:blue", "sph": "tab:orange"}
BACKEND_MARKERS = {"grid": "o", "sph": "s"}
# units of the case keys that sweeps commonly vary, by their last path part
UNITS = {"height": "m", "depth": "m", "celerity": "m/s", "omega": "m per step", "omega_dt": "s", "cell_size": "m",
         "spacing": "m", "cfl": "cells or spacings per step", "max_dt": "s", "duration": "s", "lambda_x": "1/s",
         "lambda_z": "1/s²", "band_cells": "cells", "level": "m", "x_break": "m", "x_shoal": "m"}


def load(sweep_dir):
    """(summary dataset, its cells as a table, the sweep folder as a Path)."""
    sweep_dir = Path(sweep_dir)
    ds = open_summary(sweep_dir)
    return ds, cells(ds), sweep_dir


def sweep_axes(ds):
    """The dimensions of a summary and the case keys each sets: [(dim, [key, ...])]."""
    return [(dim, ds[dim].attrs.get("sweep_keys", dim).split()) for dim in ds["status"].dims]


def varied_parameters(ds, chart, example):
    """The dimensions a map chart draws: those besides ``backend`` with two or more values.

    Args:
        ds: the summary.
        chart: the chart's name for the messages (``stability``).
        example: a key to suggest sweeping (``wave.0.height``).

    Raises:
        UserError: backend is zipped with other keys, or the sweep varies no parameter.
    """
    axes = sweep_axes(ds)
    for dim, keys in axes:
        if BACKEND in keys and keys != [BACKEND]:
            raise UserError(f"{chart} maps need backend as an axis of its own; axis {dim!r} zips it with "
                            f"{', '.join(k for k in keys if k != BACKEND)}")  # fmt: skip
    varied = [dim for dim, keys in axes if keys != [BACKEND] and ds.sizes[dim] > 1]
    if not varied:
        raise UserError(f"this sweep varies no parameter besides the backend: a {chart} map needs an axis with "
                        f"two or more values (e.g. {example})")  # fmt: skip
    return varied


def key_values(ds, dim, key):
    """The values a key takes along its axis (the dimension coordinate, or the zipped key's own)."""
    return ds[dim].values if key == dim else ds[key].values


def axis_label(keys):
    """An axis title naming its keys and their unit."""
    unit = UNITS.get(keys[0].rsplit(".", 1)[-1], "")
    return " / ".join(keys) + (f" ({unit})" if unit else "")


def finished(table):
    """Rows of members that ran to the case duration (completed or broke)."""
    return table[table["status"].isin([S.COMPLETED, S.BROKE])]


def save_csv(frame, path):
    frame.to_csv(path, index=False, float_format="%.6g")


def require_rows(table, what, sweep_dir):
    if table.empty:
        raise UserError(f"{sweep_dir}: no member has run to its case duration yet, so there is nothing to draw for "
                        f"{what}; run or resume the sweep (statuses are in summary.nc)")  # fmt: skip
