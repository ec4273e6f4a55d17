"""Differences between two files' fields: alignment in time and space, RMS and maximum.

Differences are always ``b - a``. Columns that are dry (eta missing) in either file
are left out of the statistics; the dam-break front and the breaking onset speak for
where the water is.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..errors import UserError
from ..output import names as N
from .dataset import seconds

# two frame times closer than this (s) are the same frame
SAME_TIME = 1e-9


def common_times(a, b, dim=N.TIME):
    """Simulated times (s) to compare two files at.

    The frames of the file with fewer frames in the overlap of the two time ranges, so
    that only the other one is interpolated (and neither, when the frames agree).

    Raises:
        UserError: the two time ranges do not overlap.
    """
    ta, tb = seconds(a, dim), seconds(b, dim)
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if hi < lo - SAME_TIME:
        raise UserError(f"the two files share no time: {ta[0]:g}..{ta[-1]:g} s and {tb[0]:g}..{tb[-1]:g} s")
    within = [t[(t >= lo - SAME_TIME) & (t <= hi + SAME_TIME)] for t in (ta, tb)]
    return min(within, key=len)


def at_times(da, times, dim=N.TIME):
    """``da`` at simulated times ``times`` (s), linear in time between its frames.

    The result's ``dim`` coordinate is the float seconds. Frames that fall on a time
    are taken as they are, so a missing value in a neighbouring frame cannot spread.
    """
    src = seconds(da, dim)
    idx = np.clip(np.searchsorted(src, times), 0, src.size - 1)
    prev = np.clip(idx - 1, 0, src.size - 1)
    nearest = np.where(np.abs(src[prev] - times) < np.abs(src[idx] - times), prev, idx)
    exact = np.abs(src[nearest] - times) <= SAME_TIME
    out = da.isel({dim: nearest}).assign_coords({dim: times})
    if exact.all():
        return out
    moved = da.assign_coords({dim: src}).interp({dim: times}, assume_sorted=True)
    return out.where(xr.DataArray(exact, dims=dim), moved)


def same_grid(a, b):
    """True when two fields sit on the same x and y cell centres."""
    return all(a[d].size == b[d].size and np.allclose(a[d].values, b[d].values, atol=1e-9) for d in (N.X, N.Y))


def regrid_to_coarser(a, b):
    """Both fields on the coarser of their two horizontal grids.

    The finer field is interpolated linearly onto the coarser one's cell centres;
    points outside the finer grid become missing. Returns (a, b, which) with which
    None (same grid), "a" or "b": the file that was regridded.

    Raises:
        UserError: one file is 2D (y of length 1) and the other 3D.
    """
    if same_grid(a, b):
        return a, b, None
    if (a.sizes[N.Y] == 1) != (b.sizes[N.Y] == 1):
        raise UserError("cannot compare a 2D file with a 3D one")
    dxa = float(np.diff(a[N.X].values[:2])[0])
    dxb = float(np.diff(b[N.X].values[:2])[0])
    dims = [N.X] if a.sizes[N.Y] == 1 else [N.X, N.Y]
    if dxa < dxb:
        return a.interp({d: b[d] for d in dims}), b, "a"
    return a, b.interp({d: a[d] for d in dims}), "b"


def rms_difference(a, b, dim=None):
    """Root-mean-square of ``b - a`` over ``dim`` (all dimensions by default), skipping missing values."""
    d = b - a
    out = np.sqrt((d**2).mean(dim=dim, skipna=True))
    return out.rename("rms_difference").assign_attrs(units=a.attrs.get("units", ""))


def max_abs_difference(a, b, dim=None):
    """Largest ``|b - a|`` over ``dim`` (all dimensions by default), skipping missing values."""
    d = abs(b - a)
    return d.max(dim=dim, skipna=True).rename("max_abs_difference").assign_attrs(units=a.attrs.get("units", ""))
