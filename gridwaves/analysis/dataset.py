"""Reading gridwaves output files: opening them, their case, simulated time, transects.

Every function takes the xarray Dataset of one output file (opened as
``xr.open_dataset(path)``, times decoded) or one of its DataArrays.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr

from ..case import case_from_toml
from ..errors import UserError
from ..output import names as N
from ..output.netcdf import TIME_UNITS
from ..waves import load_waves

EPOCH = np.datetime64(TIME_UNITS.split(" since ")[1].replace(" ", "T"), "ns")
SECONDS = "t"  # the auxiliary coordinate that analysis results carry: simulated time in s
SECONDS_ATTRS = {"units": "s", "long_name": "simulated time"}
ALONG_ATTRS = {"units": "m", "long_name": "distance from the wave's origin along its direction of travel"}


def open_output(path, series=False):
    """Open a gridwaves output file with xarray, or raise one clear ``UserError``.

    Args:
        path: the field file.
        series: merge its gauges and probes in (``open_merged``; the Dataset is then loaded).
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"output file {path} not found")
    try:
        ds = open_merged(path) if series else xr.open_dataset(path)
    except (OSError, ValueError) as exc:
        raise UserError(f"{path} is not a readable NetCDF file: {exc}") from None
    if "case" not in ds.attrs:
        ds.close()
        raise UserError(f"{path} is not a gridwaves output file (it has no 'case' attribute)")
    return ds


def series_of(ds):
    """The run's time series (gauges, probes), sampled every step, as a Dataset along its own ``time``.

    They are the field file's group ``series``, read through the file ``ds`` was opened
    from; a Dataset from ``open_merged`` already holds them (along ``series_time``).

    Raises:
        UserError: the run has no series (no gauges or probes), or ``ds`` was not opened from a file.
    """
    if N.MERGED_SERIES_TIME in ds.dims:
        keep = [v for v in ds.variables if N.MERGED_SERIES_TIME in ds[v].dims or _series_only(ds[v])]
        return ds[keep].rename({N.MERGED_SERIES_TIME: N.SERIES_TIME})
    source = ds.encoding.get("source")
    if source is None:
        raise UserError("this dataset was not opened from a file: its gauges and probes are in that file's group "
                        f"'{N.SERIES}' (or open it with gridwaves.analysis.open_merged)")  # fmt: skip
    try:
        return xr.open_dataset(source, group=N.SERIES)
    except OSError:
        raise UserError(f"{source} has no gauges or probes (give output.gauges or output.probes in the case)") from None


def _series_only(da):
    return bool(set(da.dims) & {N.STATION, N.PROBE})


def open_merged(path):
    """The field file and its series in one Dataset, loaded into memory: the series' time
    axis is renamed ``series_time`` beside the frames' ``time``. (The file itself has one
    time axis, which xgcm and cf-xarray expect; this Dataset has two.)"""
    ds = xr.load_dataset(path)
    ds.encoding["source"] = str(path)
    try:
        series = xr.load_dataset(path, group=N.SERIES)
    except OSError:
        return ds  # no gauges or probes
    series = series.rename({N.SERIES_TIME: N.MERGED_SERIES_TIME})
    merged = xr.merge([ds, series], combine_attrs="drop_conflicts", compat="no_conflicts", join="outer")
    merged.attrs = ds.attrs
    merged.encoding["source"] = str(path)
    return merged


def case_of(ds):
    """The resolved ``Case`` stored in the file's ``case`` attribute."""
    if "case" not in ds.attrs:
        raise UserError("this dataset is not a gridwaves output file (it has no 'case' attribute)")
    return case_from_toml(ds.attrs["case"], source=f"the case stored in {ds.encoding.get('source', 'the dataset')}")


def seconds(obj, dim=N.TIME):
    """Simulated time (s) of the ``dim`` coordinate, as float64 NumPy values.

    Works on decoded times (datetime64 since the file's epoch) and on files opened
    with ``decode_times=False``.
    """
    values = np.asarray(obj[dim].values)
    if np.issubdtype(values.dtype, np.datetime64):
        return (values.astype("datetime64[ns]") - EPOCH) / np.timedelta64(1, "s")
    if values.dtype.kind in "fiu":
        return values.astype(float)
    raise UserError(f"cannot read the {dim} coordinate as seconds (open the file without use_cftime)")


def with_seconds(da, dim=N.TIME):
    """``da`` with an auxiliary coordinate ``t`` (s) along ``dim``, for plotting and fits."""
    return da.assign_coords({SECONDS: (dim, seconds(da, dim), SECONDS_ATTRS)})


def time_series(ds, values, name, attrs):
    """A DataArray of one value per frame of ``ds``, with its time and ``t`` (s) coordinates."""
    return with_seconds(xr.DataArray(values, dims=(N.TIME,), coords={N.TIME: ds[N.TIME]}, name=name, attrs=attrs))


def wave_of(ds, wave):
    """The resolved ``Wave`` ``wave`` (an index or a name) of the file's case."""
    waves = load_waves(case_of(ds))
    if not waves:
        raise UserError("the case of this file has no [[wave]]")
    if isinstance(wave, str):
        for w in waves:
            if w.name == wave:
                return w
        raise UserError(f"no wave named {wave!r}; the case has {', '.join(w.name for w in waves)}")
    if not -len(waves) <= wave < len(waves):
        raise UserError(f"wave {wave}: the case has {len(waves)} wave(s), numbered from 0")
    return waves[wave]


def along_wave(da, wave):
    """A surface field (time, y, x) along the line the wave travels on.

    The line runs through the wave's origin in its direction of travel; the result has
    the dimension ``along``: the distance x' from the origin in that direction (m),
    increasing, as in docs/wave_model.md, and the coordinate ``t`` (s). 2D cases read
    the x axis directly; 3D cases interpolate linearly onto points one cell apart along
    the line.
    """
    theta = math.radians(wave.direction)
    c, s = math.cos(theta), math.sin(theta)
    x0, y0 = wave.origin
    x = da[N.X].values
    if da.sizes[N.Y] == 1:
        if abs(c) < 1e-6:
            raise UserError(f"wave {wave.name!r} travels along y (direction {wave.direction} degrees) in a 2D case")
        line = da.isel({N.Y: 0}, drop=True)
        line = line.assign_coords(along=(N.X, (x - x0) * c + (float(da[N.Y][0]) - y0) * s, ALONG_ATTRS))
        return with_seconds(line.swap_dims({N.X: "along"}).sortby("along"))
    y = da[N.Y].values
    spacing = float(x[1] - x[0])
    corners = [(x[i] - x0) * c + (y[j] - y0) * s for i in (0, -1) for j in (0, -1)]
    along = np.arange(min(corners), max(corners) + 0.5 * spacing, spacing)
    points = {N.X: xr.DataArray(x0 + along * c, dims="along"), N.Y: xr.DataArray(y0 + along * s, dims="along")}
    inside = (points[N.X] >= x[0]) & (points[N.X] <= x[-1]) & (points[N.Y] >= y[0]) & (points[N.Y] <= y[-1])
    line = da.interp(points).assign_coords(along=("along", along, ALONG_ATTRS))
    return with_seconds(line.isel(along=np.nonzero(inside.values)[0]))


def particle_frame(ds, frame):
    """The particles of frame ``frame`` (an index along time) as a Dataset along obs.

    They are in a file of their own beside the output file (its ``particle_frames``
    attribute names it), so ``ds`` must have been opened from a file.
    """
    if "particle_frames" not in ds.attrs:
        raise UserError("this file has no particles (add 'particles' to output.fields)")
    source = ds.encoding.get("source")
    if source is None:
        raise UserError("this dataset was not opened from a file: its particles are in files beside that file")
    n = range(ds.sizes[N.TIME])[frame]
    path = Path(source).parent / ds.attrs["particle_frames"].format(frame=n)
    if not path.is_file():
        raise UserError(f"the particles of frame {n} are missing: {path} not found")
    with xr.open_dataset(path) as p:
        particles = p.load()
    return particles.drop_vars(N.TIME).assign_coords({N.TIME: ds[N.TIME][n]})
