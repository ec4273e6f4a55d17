"""Point probes: velocity and pressure at fixed points, every frame, in a file of their own.

A case's ``output.probes`` lists points, (x, z) in 2D and (x, y, z) in 3D (m).
``ProbeRecorder`` (a callback every frame, for both backends) samples each frame's
velocity (u, v, w) and, when ``pressure`` is an output field, its pressure (the frame's
mean, as in the field file) at those points, and appends them to
``<out stem>_probes.nc``: a CF ``timeSeries`` file (CF 9.3.1, orthogonal layout) with
``probe_u``, ``probe_v``, ``probe_w`` (m s-1) and ``probe_pressure`` (Pa) along
(``time``, ``probe``). The field file keeps its own layout; the probes' file is written
and closed frame by frame like it.

Sampling is trilinear (bilinear in 2D) between the cell centres around a point, over
the wet ones only (weights renormalised), so a probe near the surface or a wall reads
the water beside it; a probe with no wet centre around it reads NaN (dry).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError
from .netcdf import CALENDAR, TIME_UNITS, TIME_UNITS_METADATA

VELOCITY = ("probe_u", "probe_v", "probe_w")
PRESSURE = "probe_pressure"


def sample_at(field, points, cell, dimensions):
    """A cell-centre field (nx, ny, nz), NaN off water, at points (n, 3) in m: (n,) values.

    Linear between the 2^dim centres around each point, over the finite ones only.
    """
    field = np.asarray(field, dtype=float)
    shape = np.array(field.shape)
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pos = pts / cell - 0.5  # in cell-centre index units
    axes = (0, 2) if dimensions == 2 else (0, 1, 2)
    base = np.floor(pos).astype(int)
    frac = pos - base
    total = np.zeros(len(pts))
    weight = np.zeros(len(pts))
    for corner in range(2 ** len(axes)):
        idx = base.copy()
        w = np.ones(len(pts))
        for bit, a in enumerate(axes):
            up = (corner >> bit) & 1
            idx[:, a] += up
            w *= frac[:, a] if up else 1.0 - frac[:, a]
        if dimensions == 2:
            idx[:, 1] = 0
        inside = np.all((idx >= 0) & (idx < shape), axis=1)
        value = np.full(len(pts), np.nan)
        value[inside] = field[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
        wet = np.isfinite(value) & (w > 0)
        total[wet] += w[wet] * value[wet]
        weight[wet] += w[wet]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(weight > 0, total / np.where(weight > 0, weight, 1.0), np.nan)


def probe_points(case):
    """The case's probes as (n, 3) points (m); y = 0 in 2D."""
    probes = np.array(case.spec.output.probes, dtype=float).reshape(len(case.spec.output.probes), -1)
    if case.spec.domain.dimensions == 2:
        return np.stack([probes[:, 0], np.zeros(len(probes)), probes[:, 1]], axis=1)
    return probes


class ProbeRecorder:
    """Callback (every frame) appending the probes' velocity and pressure of every frame to a NetCDF file.

    Args:
        case: the ``Case`` being run (its ``output.probes``).
        path: the file, e.g. ``<out stem>_probes.nc``; a new run replaces it.
        append: continue an existing file (a resumed run): frames from its last time on.
    """

    def __init__(self, case, path, append=False):
        import netCDF4

        self.case = case
        self.path = str(path)
        self.points = probe_points(case)
        self.pressure = "pressure" in case.spec.output.fields
        if append and Path(self.path).is_file():
            return
        try:
            ds = netCDF4.Dataset(self.path, "w")
        except OSError as exc:
            raise UserError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        with ds:
            ds.Conventions = "CF-1.12"
            ds.featureType = "timeSeries"
            ds.title = f"point probes of {case.name}"
            ds.createDimension("probe", len(self.points))
            ds.createDimension("time", None)
            name = ds.createVariable("probe_name", str, ("probe",))
            for i in range(len(self.points)):
                name[i] = f"probe{i}"
            name.cf_role = "timeseries_id"
            name.long_name = "probe name"
            for k, axis in enumerate("xyz"):
                v = ds.createVariable(f"probe_{axis}", "f8", ("probe",))
                v[:] = self.points[:, k]
                v.units = "m"
                v.long_name = f"probe {axis}" + (" (height above the tank floor)" if axis == "z" else "")
                if axis == "z":
                    v.positive = "up"
            t = ds.createVariable("time", "f8", ("time",))
            t.standard_name, t.long_name, t.axis = "time", "simulated time of the frame", "T"
            t.units, t.units_metadata, t.calendar = TIME_UNITS, TIME_UNITS_METADATA, CALENDAR
            names = VELOCITY + ((PRESSURE,) if self.pressure else ())
            meaning = {"probe_u": ("sea_water_x_velocity", "m s-1"), "probe_v": ("sea_water_y_velocity", "m s-1"),
                       "probe_w": ("upward_sea_water_velocity", "m s-1"),
                       PRESSURE: ("sea_water_pressure_due_to_sea_water", "Pa")}  # fmt: skip
            for n in names:
                v = ds.createVariable(n, "f4", ("time", "probe"), fill_value=netCDF4.default_fillvals["f4"])
                v.standard_name, v.units = meaning[n]
                v.long_name = f"{meaning[n][0].replace('_', ' ')} at the probes (NaN: dry)"
                v.coordinates = "probe_x probe_y probe_z probe_name"
                if n == PRESSURE:
                    v.cell_methods = "time: mean"

    def __call__(self, sim):
        import netCDF4

        dom = self.case.spec.domain
        values = {n: sample_at(c, self.points, dom.cell_size, dom.dimensions) for n, c in zip(VELOCITY, sim.velocity())}
        if self.pressure:
            values[PRESSURE] = sample_at(sim.pressure(), self.points, dom.cell_size, dom.dimensions)
        try:
            with netCDF4.Dataset(self.path, "a") as ds:
                # a frame made again (a retry, a resumed run) takes the place of its first making
                n = int(np.searchsorted(np.asarray(ds["time"][:], dtype=float), sim.time - 1e-9))
                ds["time"][n] = sim.time
                for name, v in values.items():
                    ds[name][n, :] = np.ma.masked_invalid(v.astype(np.float32))
        except OSError as exc:
            raise UserError(f"cannot append to {self.path}: {exc.strerror or exc}") from None
