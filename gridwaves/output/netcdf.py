"""The NetCDF writer both backends use: one schema, CF-1.12 conventions.

Each frame is appended as it is produced: the file is opened, the frame written and
the file closed again, so a run that dies (even by SIGKILL) leaves a file that xarray
opens with every frame written before. Gauge samples, taken every step, are buffered
and written with each frame.

Layout (2D cases have y of length 1, so both dimensionalities read the same):

    dimensions  time (unlimited), z, y, x, nv = 2, station, gauge_time (unlimited), obs (unlimited)
    coordinates time, x, y, z (cell centres, with *_bnds), gauge_time, station_x, station_y
    static      bed_elevation(y, x), solid_mask(z, y, x)
    per frame   eta, h, surface_crossings (time, y, x); u, v, w, phi, pressure (time, z, y, x);
                diagnostics (time); particles as an indexed ragged array along obs
    gauges      gauge_eta(gauge_time, station), a CF timeSeries
"""

from __future__ import annotations

import datetime as _dt
import sys
from pathlib import Path

import netCDF4
import numpy as np

from .. import __version__
from ..errors import UserError

TIME_UNITS = "seconds since 2000-01-01 00:00:00"
CALENDAR = "proleptic_gregorian"

# name: (dimensions, dtype, attributes); the names are shared with gridwaves.analysis
SURFACE_VARIABLES = {
    "eta": (("time", "y", "x"), "f4", dict(
        standard_name="sea_surface_height_above_mean_sea_level", long_name="free-surface elevation above still water",
        units="m", comment="highest crossing of the free surface in the column; fill where the column is dry")),
    "h": (("time", "y", "x"), "f4", dict(
        standard_name="sea_floor_depth_below_sea_surface", long_name="water column height",
        units="m", comment="highest surface crossing minus bed elevation; 0 where dry")),
    "surface_crossings": (("time", "y", "x"), "i2", dict(
        long_name="number of free-surface crossings along the column", units="1",
        comment="1: ordinary surface; 3 or more: overturning crest or drops above the surface; 0: dry")),
}  # fmt: skip
VOLUME_VARIABLES = {
    "u": (("time", "z", "y", "x"), "f4", dict(standard_name="sea_water_x_velocity", units="m s-1",
                                                long_name="x velocity at cell centres")),
    "v": (("time", "z", "y", "x"), "f4", dict(standard_name="sea_water_y_velocity", units="m s-1",
                                                long_name="y velocity at cell centres")),
    "w": (("time", "z", "y", "x"), "f4", dict(standard_name="upward_sea_water_velocity", units="m s-1",
                                                long_name="upward velocity at cell centres")),
    "phi": (("time", "z", "y", "x"), "f4", dict(
        long_name="free-surface indicator: signed distance to the surface (grid) or 0.5 - colour field (sph)",
        units="1", comment="negative in water, positive in air; zero at the free surface")),
    "pressure": (("time", "z", "y", "x"), "f4", dict(
        standard_name="sea_water_pressure_due_to_sea_water", long_name="pressure", units="Pa")),
}  # fmt: skip
DIAGNOSTICS = {
    "water_volume": ("m3", "water volume (per metre of width in 2D, m2)"),
    "kinetic_energy": ("J", "kinetic energy of the water (per metre of width in 2D, J m-1)"),
    "max_speed": ("m s-1", "largest fluid speed"),
    "dt_mean": ("s", "mean time step since the previous frame"),
    "dt_min": ("s", "smallest time step since the previous frame"),
    "steps": ("1", "time steps taken so far"),
    "solver_iterations": ("1", "mean pressure-solver iterations per step since the previous frame"),
    "solver_iterations_max": ("1", "most pressure-solver iterations in one step since the previous frame"),
    "density_error": ("1", "mean relative density error (SPH); fill for the grid backend"),
    "particle_count": ("1", "number of fluid particles"),
    "wall_clock": ("s", "wall-clock seconds since the run started"),
}
FIELD_GROUPS = {"eta": ("eta", "surface_crossings"), "h": ("h",), "velocity": ("u", "v", "w"),
                "phi": ("phi",), "pressure": ("pressure",)}  # fmt: skip


def _to_file_order(a):
    """(nx, ny, nz) solver order to CF (z, y, x); (nx, ny) to (y, x)."""
    return np.ascontiguousarray(np.asarray(a).T)


class NetCDFWriter:
    """Writes one run.

    Args:
        path: output file; created (an existing file is replaced).
        case: the resolved ``Case`` (stored as TOML text in the ``case`` attribute).
        backend: "grid" or "sph".
        device: description of the device, e.g. "cuda:0 (NVIDIA H100 80GB HBM3)".
        fields: names from the case's output.fields.
        warp_version: version string of warp-lang.
        command: the command line, for ``history``.
    """

    def __init__(self, path, case, backend, device, fields, warp_version="", command=None):
        self.path = Path(path)
        self.case = case
        self.fields = tuple(fields)
        self.variables = [v for f in self.fields for v in FIELD_GROUPS.get(f, ())]
        self._gauge_t = []
        self._gauge_eta = []
        dom = case.spec.domain
        self.nx, self.ny, self.nz = dom.shape
        command = command or " ".join(["gridwaves"] + sys.argv[1:])
        now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        try:
            ds = netCDF4.Dataset(self.path, "w", format="NETCDF4")
        except OSError as exc:
            raise UserError(f"cannot write output file {self.path}: {exc.strerror or exc}") from None
        try:
            self._define(ds, backend, device, warp_version, f"{now} {command}")
        finally:
            ds.close()

    # ---- file layout -------------------------------------------------------------

    def _define(self, ds, backend, device, warp_version, history):
        spec = self.case.spec
        dom = spec.domain
        ds.Conventions = "CF-1.12"
        ds.title = spec.title or self.case.name
        ds.institution = "gridwaves"
        ds.source = f"gridwaves {__version__}, backend {backend}, warp-lang {warp_version}, device {device}"
        ds.history = history
        ds.references = "seed paper: controllable swells and breaking waves as a body force; see docs/wave_model.md"
        ds.comment = "2D cases have y of length 1. z is height above the tank floor; still water at still_water_level."
        ds.case = self.case.to_toml()
        ds.case_name = self.case.name
        ds.backend = backend
        ds.dimensions_of_case = dom.dimensions
        ds.still_water_level = spec.water.level

        ds.createDimension("time", None)
        ds.createDimension("nv", 2)
        h = dom.cell_size
        for name, n, axis, extra in (
            ("x", self.nx, "X", dict(long_name="x at cell centres (along the tank)")),
            ("y", self.ny, "Y", dict(long_name="y at cell centres (across the tank)")),
            ("z", self.nz, "Z", dict(long_name="height above the tank floor at cell centres", positive="up")),
        ):
            ds.createDimension(name, n)
            c = ds.createVariable(name, "f8", (name,))
            c[:] = (np.arange(n) + 0.5) * h if not (name == "y" and dom.dimensions == 2) else [0.0]
            c.units = "m"
            c.axis = axis
            c.bounds = f"{name}_bnds"
            for k, v in extra.items():
                setattr(c, k, v)
            b = ds.createVariable(f"{name}_bnds", "f8", (name, "nv"))
            b[:] = np.stack([np.arange(n) * h, (np.arange(n) + 1) * h], axis=1)
            if name == "y" and dom.dimensions == 2:
                b[:] = [[-0.5 * h, 0.5 * h]]

        t = ds.createVariable("time", "f8", ("time",))
        t.standard_name = "time"
        t.long_name = "simulated time"
        t.units = TIME_UNITS
        t.calendar = CALENDAR
        t.axis = "T"

        from ..geometry import solid_distance

        xs = (np.arange(self.nx) + 0.5) * h
        ys = (np.arange(self.ny) + 0.5) * h if dom.dimensions == 3 else np.zeros(1)
        zs = (np.arange(self.nz) + 0.5) * h
        bed = ds.createVariable("bed_elevation", "f4", ("y", "x"))
        bed[:] = np.broadcast_to(spec.bed.elevation(xs), (self.ny, self.nx))
        bed.long_name = "bed elevation above the tank floor"
        bed.units = "m"
        Z, Y, X = np.meshgrid(zs, ys, xs, indexing="ij")
        mask = ds.createVariable("solid_mask", "i1", ("z", "y", "x"), compression="zlib", complevel=4)
        mask[:] = (solid_distance(self.case, X, Y, Z) < 0).astype(np.int8)
        mask.long_name = "cell centre inside a solid (bed or block)"
        mask.flag_values = np.array([0, 1], dtype=np.int8)
        mask.flag_meanings = "fluid_or_air solid"

        for name in self.variables:
            dims, dtype, attrs = {**SURFACE_VARIABLES, **VOLUME_VARIABLES}[name]
            chunks = (1,) + tuple(len(ds.dimensions[d]) for d in dims[1:])
            fill = netCDF4.default_fillvals[dtype] if dtype != "i2" else None
            var = ds.createVariable(name, dtype, dims, compression="zlib", complevel=4, shuffle=True,
                                    chunksizes=chunks, fill_value=fill)  # fmt: skip
            for k, v in attrs.items():
                setattr(var, k, v)

        for name, (units, long_name) in DIAGNOSTICS.items():
            var = ds.createVariable(name, "f8", ("time",))
            var.units = units
            var.long_name = long_name

        gauges = spec.output.gauges
        if gauges:
            ds.createDimension("station", len(gauges))
            ds.createDimension("gauge_time", None)
            sid = ds.createVariable("station_name", str, ("station",))
            for i in range(len(gauges)):
                sid[i] = f"gauge{i}"
            sid.cf_role = "timeseries_id"
            sid.long_name = "gauge name"
            for k, axis in enumerate(("x", "y")):
                v = ds.createVariable(f"station_{axis}", "f8", ("station",))
                v[:] = [g[k] if k < len(g) else 0.0 for g in gauges]
                v.units = "m"
                v.long_name = f"gauge {axis}"
            gt = ds.createVariable("gauge_time", "f8", ("gauge_time",))
            gt.standard_name = "time"
            gt.units = TIME_UNITS
            gt.calendar = CALENDAR
            gt.long_name = "simulated time of each gauge sample (every step)"
            ge = ds.createVariable("gauge_eta", "f4", ("gauge_time", "station"), chunksizes=(1024, len(gauges)))
            ge.standard_name = "sea_surface_height_above_mean_sea_level"
            ge.long_name = "free-surface elevation at the gauges, every time step"
            ge.units = "m"
            ge.coordinates = "station_x station_y station_name"
            ds.gauge_feature_type = "timeSeries (station, gauge_time)"

        if "particles" in self.fields:
            ds.createDimension("obs", None)
            for axis in ("x", "y", "z"):
                v = ds.createVariable(f"particle_{axis}", "f4", ("obs",), compression="zlib", chunksizes=(65536,))
                v.units = "m"
                v.long_name = f"particle {axis}"
            for axis, std in (("u", "sea_water_x_velocity"), ("v", "sea_water_y_velocity"),
                              ("w", "upward_sea_water_velocity")):  # fmt: skip
                v = ds.createVariable(f"particle_{axis}", "f4", ("obs",), compression="zlib", chunksizes=(65536,))
                v.units = "m s-1"
                v.standard_name = std
            for name, long_name in (("frame_start", "first obs of the frame"), ("frame_count", "particles in the frame")):
                v = ds.createVariable(name, "i8", ("time",))
                v.long_name = long_name
                v.units = "1"
            ds.particle_layout = "indexed ragged: frame n holds obs frame_start[n] .. frame_start[n] + frame_count[n] - 1"

    # ---- appending -----------------------------------------------------------------

    def sample_gauges(self, time, eta):
        """Buffer one gauge sample (every step); written out with the next frame."""
        if self.case.spec.output.gauges:
            self._gauge_t.append(float(time))
            self._gauge_eta.append(np.asarray(eta, dtype=np.float32))

    def write_frame(self, time, frame, diagnostics, particles=None):
        """Append one frame and close the file again.

        Args:
            time: simulated time (s).
            frame: dict of arrays in solver order, (nx, ny) for surface variables and
                (nx, ny, nz) for volume variables; keys from the case's fields.
            diagnostics: dict with keys of ``DIAGNOSTICS`` (missing ones are filled).
            particles: dict with "position" and "velocity", (N, 3) arrays, or None.
        """
        try:
            ds = netCDF4.Dataset(self.path, "a")
        except OSError as exc:
            raise UserError(f"cannot append to output file {self.path}: {exc.strerror or exc}") from None
        try:
            n = len(ds.dimensions["time"])
            ds["time"][n] = time
            for name in self.variables:
                ds[name][n] = _to_file_order(frame[name])
            for name in DIAGNOSTICS:
                value = diagnostics.get(name)
                if value is not None and np.isfinite(value):
                    ds[name][n] = value
            if self._gauge_t:
                m = len(ds.dimensions["gauge_time"])
                k = len(self._gauge_t)
                ds["gauge_time"][m : m + k] = self._gauge_t
                ds["gauge_eta"][m : m + k, :] = np.stack(self._gauge_eta)
                self._gauge_t.clear()
                self._gauge_eta.clear()
            if "particles" in self.fields and particles is not None:
                start = len(ds.dimensions["obs"])
                pos, vel = particles["position"], particles["velocity"]
                count = pos.shape[0]
                for k, axis in enumerate(("x", "y", "z")):
                    ds[f"particle_{axis}"][start : start + count] = pos[:, k]
                for k, axis in enumerate(("u", "v", "w")):
                    ds[f"particle_{axis}"][start : start + count] = vel[:, k]
                ds["frame_start"][n] = start
                ds["frame_count"][n] = count
            ds.sync()
        except OSError as exc:
            raise UserError(f"writing {self.path} failed (disk full?): {exc.strerror or exc}") from None
        finally:
            ds.close()
