"""Crest tracking and celerity of the waves of a case.

The case stored in the file says where each wave starts and which way it goes, so a
crest is tracked, not searched for: along the wave's line of travel (``along_wave``),
frame by frame, the highest eta within a window around the expected crest. The first
expectation is the forcing crest x_c(t) of the wave model; after that, the last crest
found advanced by the distance the forcing crest moved meanwhile, so the track
follows the water's crest even where it runs ahead of or behind the forcing (after
breaking, or in a solver that is slow).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..output import names as N
from .dataset import SECONDS, along_wave, seconds, time_series, wave_of


def _track(ds, wave, window, min_height):
    """Crest position along the wave's line (m) and crest eta (m) per frame; NaN where not found."""
    w = wave_of(ds, wave)
    line = along_wave(ds[N.ETA], w)
    s = line["along"].values
    eta = line.transpose(N.TIME, "along").values
    t = seconds(ds)
    spacing = float(s[1] - s[0])
    half = window if window is not None else max(2.0 / w.shape_factor, 3.0 * spacing)
    floor = 0.1 * w.height if min_height is None else min_height
    position = np.full(t.shape, np.nan)
    height = np.full(t.shape, np.nan)
    last = None  # (time, position) of the last crest found
    for k, tk in enumerate(t):
        if tk < w.start_time - 1e-9:  # frame times carry the round-off of summed steps
            continue
        if last is None:
            guess = float(w.crest_position(tk))
        else:
            guess = last[1] + float(w.crest_position(tk) - w.crest_position(last[0]))
        sel = np.nonzero(np.abs(s - guess) <= half)[0]
        e = eta[k, sel]
        found = highest_crest(s[sel], e, floor)
        if found is None:
            continue
        position[k], height[k] = found
        last = (tk, position[k])
    return w, position, height


def highest_crest(s, e, floor):
    """(position, eta) of the highest sample of ``e`` along ``s`` (evenly spaced, m), refined
    to a fraction of a cell; None where that maximum lies on an end of the stretch (a slope,
    not a crest inside it) or below ``floor``."""
    if s.size < 3 or not np.isfinite(e).any():
        return None
    j = int(np.nanargmax(e))
    if j == 0 or j == s.size - 1 or e[j] < floor:
        return None
    em, e0, ep = e[j - 1], e[j], e[j + 1]
    curvature = em - 2.0 * e0 + ep
    # vertex of the parabola through the three highest samples (sub-cell position)
    offset = 0.5 * (em - ep) / curvature if np.isfinite(curvature) and curvature < 0 else 0.0
    offset = float(np.clip(offset, -0.5, 0.5))
    height = e0 - 0.25 * (em - ep) * offset if offset else e0  # the parabola's vertex
    return float(s[j] + offset * (s[1] - s[0])), float(height)


def crest_path(ds, wave=0, window=None, min_height=None):
    """Crest position of one wave against time.

    Args:
        ds: an output file's Dataset (needs eta).
        wave: index or name of the wave in the case.
        window: half-width (m) of the search window around the expected crest;
            default 2 / A (A the wave's shape factor), at least three cells.
        min_height: lowest crest eta (m) that counts as a crest; default 0.1 H.

    Returns:
        DataArray (time) of the distance from the wave's origin along its direction of
        travel (m), NaN where no crest was found; coordinate ``t`` in s.
    """
    w, position, _ = _track(ds, wave, window, min_height)
    return time_series(ds, position, "crest_position", {
        "units": "m", "long_name": f"crest position of wave {w.name!r} along its direction of travel",
        "wave": w.name})  # fmt: skip


def crest_height(ds, wave=0, window=None, min_height=None):
    """Crest height (eta at the tracked crest, m) of one wave against time; arguments as ``crest_path``."""
    w, _, height = _track(ds, wave, window, min_height)
    return time_series(ds, height, "crest_height", {
        "units": "m", "long_name": f"crest height of wave {w.name!r} above still water", "wave": w.name})  # fmt: skip


def celerity(ds, wave=0, start=None, end=None, window=None, min_height=None):
    """Crest speed of one wave: the least-squares slope of its crest path.

    Args:
        ds, wave, window, min_height: as ``crest_path``.
        start, end: simulated times (s) limiting the fit; default the whole track.

    Returns:
        Scalar DataArray (m s-1), NaN with fewer than three crests found; attributes
        ``intercept`` (m), ``fit_rms`` (m, residual), ``samples``, ``start``, ``end`` (s).
    """
    path = crest_path(ds, wave, window, min_height)
    t = path[SECONDS].values
    p = path.values
    use = np.isfinite(p) & (t >= (-np.inf if start is None else start)) & (t <= (np.inf if end is None else end))
    attrs = {"units": "m s-1", "long_name": f"crest speed of wave {path.attrs['wave']!r}", "wave": path.attrs["wave"],
             "samples": int(use.sum())}  # fmt: skip
    if use.sum() < 3:
        return xr.DataArray(np.nan, name="celerity", attrs=attrs | {"intercept": np.nan, "fit_rms": np.nan})
    slope, intercept = np.polyfit(t[use], p[use], 1)
    residual = p[use] - (slope * t[use] + intercept)
    attrs |= {"intercept": float(intercept), "fit_rms": float(np.sqrt(np.mean(residual**2))),
              "start": float(t[use][0]), "end": float(t[use][-1])}  # fmt: skip
    return xr.DataArray(float(slope), name="celerity", attrs=attrs)
