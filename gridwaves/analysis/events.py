"""Breaking onset and the dam-break front, from the surface fields of a file.

Both read ``surface_crossings``, whose parity tells whether a column has water on its
floor: the air at the top of the tank and the water (or air) at the bottom differ iff
the count is odd. So 1 is an ordinary water column and 3 an overturning crest or a
drop above water on the floor, while 2 or 4 are water (spray, a jet) above a dry
floor. A column filled to the lid would read as dry; only a wave hitting the lid
makes one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from ..output import names as N
from .dataset import case_of, seconds, time_series


@dataclass(frozen=True)
class BreakingOnset:
    """Where and when the surface first overturns.

    Attributes:
        time: simulated time of the first frame showing it (s); the true onset lies
            within one output interval before.
        x, y: centre of the overturned columns in that frame (m).
        columns: how many columns overturned in that frame.
    """

    time: float
    x: float
    y: float
    columns: int


def _need(ds, name, field):
    if name not in ds:
        raise UserError(f"this file has no {name}: add '{field}' to output.fields of the case")
    return ds[name]


def floor_wet(ds):
    """Columns with water on their floor (time, y, x): an odd surface-crossing count."""
    return _need(ds, N.CROSSINGS, "eta") % 2 == 1


def breaking_onset(ds, crossings=3, min_columns=1):
    """The first frame with overturned wet columns.

    A column overturns when it has water on its floor and ``crossings`` or more
    surface crossings (an air tube under a lip, or a drop above the water).

    Args:
        ds: an output file's Dataset (needs surface_crossings, i.e. the eta field).
        crossings: crossing count that marks an overturned column.
        min_columns: overturned columns a frame needs to count as breaking; raise it
            to ignore isolated drops.

    Returns:
        ``BreakingOnset``, or None if the surface never overturns.
    """
    flagged = ((_need(ds, N.CROSSINGS, "eta") >= crossings) & floor_wet(ds)).transpose(N.TIME, N.Y, N.X).values
    counts = flagged.sum(axis=(1, 2))
    hits = np.nonzero(counts >= min_columns)[0]
    if hits.size == 0:
        return None
    k = int(hits[0])
    j, i = np.nonzero(flagged[k])
    return BreakingOnset(time=float(seconds(ds)[k]), x=float(ds[N.X].values[i].mean()),
                         y=float(ds[N.Y].values[j].mean()), columns=int(counts[k]))  # fmt: skip


def dam_break_front(ds, threshold=None):
    """Position of a surge front running towards +x along the floor, against time.

    The front is the largest x where the water on the floor is deeper than
    ``threshold``: beyond the last such column, h is interpolated linearly to where it
    falls through the threshold (a wall ends it half a cell past the column). In 3D
    the largest x over all y.

    Args:
        ds: an output file's Dataset (needs h; uses surface_crossings, when written,
            to ignore water that is not on the floor).
        threshold: least water height (m); default half a cell.

    Returns:
        DataArray (time) of the front's x (m), NaN in frames without water on the
        floor; coordinate ``t`` in s.
    """
    h = _need(ds, N.H, "h")
    cell = case_of(ds).spec.domain.cell_size
    thr = 0.5 * cell if threshold is None else threshold
    on_floor = h > thr
    if N.CROSSINGS in ds:
        on_floor &= floor_wet(ds)
    hv = h.transpose(N.TIME, N.Y, N.X).values
    mask = on_floor.transpose(N.TIME, N.Y, N.X).values
    x = ds[N.X].values
    nx = x.size
    # index of the last column on the floor, per (time, y); -1 where there is none
    last = np.where(mask.any(axis=-1), nx - 1 - np.argmax(mask[..., ::-1], axis=-1), -1)
    i = np.clip(last, 0, nx - 1)
    h0 = np.take_along_axis(hv, i[..., None], axis=-1)[..., 0]
    h1 = np.take_along_axis(hv, np.minimum(i + 1, nx - 1)[..., None], axis=-1)[..., 0]
    falls = (i + 1 < nx) & (h1 < thr)
    frac = np.where(falls, (h0 - thr) / np.where(falls, h0 - h1, 1.0), 0.5)
    front = np.where(last >= 0, x[i] + frac * cell, np.nan)
    front = np.nanmax(np.where(np.isnan(front), -np.inf, front), axis=-1)
    front[np.isinf(front)] = np.nan
    return time_series(ds, front, "front_position",
                       {"units": "m", "long_name": "dam-break surge front along the floor", "threshold": thr})
