"""The NetCDF writer both backends use: one schema, CF-1.12 conventions.

Each frame is appended as it is produced: the file is opened, the frame written, synced
and the file closed again, so a run that dies (even by SIGKILL) between two frames
leaves a file that xarray opens with every frame written before. Only a kill inside
the few milliseconds of a frame write can damage the file (HDF5 has no journal). Gauge
samples, taken every step, are buffered and written with each frame; those since the
last frame are lost with the run.

Layout (2D cases have y of length 1, at y = 0, so both dimensionalities read the same):

    dimensions  time (unlimited), z, y, x, nv = 2, station, gauge_time (unlimited), obs (unlimited)
    coordinates time, x, y, z (cell centres, with *_bnds), gauge_time, station_x, station_y
    static      bed_elevation(y, x), solid_mask(z, y, x)
    per frame   eta, h, surface_crossings (time, y, x); u, v, w, phi, pressure (time, z, y, x);
                diagnostics (time); particles as a contiguous ragged array along obs,
                one block per frame (frame_start, frame_count)
    gauges      gauge_eta(gauge_time, station), a CF timeSeries (orthogonal multidimensional)

Missing values (dry columns in eta, air and solid cells in u, v, w, diagnostics a
backend does not have) are stored as ``_FillValue`` and read back as NaN.
docs/output_format.md describes every variable.
"""

from __future__ import annotations

import datetime as _dt
import sys
from pathlib import Path

import netCDF4
import numpy as np

from .. import __version__
from ..errors import UserError
from . import names as N

TIME_UNITS = "seconds since 2000-01-01 00:00:00"
CALENDAR = "proleptic_gregorian"
# simulated time has no leap seconds; CF 1.11 recommends saying so
TIME_UNITS_METADATA = "leap_seconds: none"

IN_WATER_ONLY = "missing in air and solids"
# name: (dimensions, dtype, attributes); units that depend on the backend are set in _define
SURFACE_VARIABLES = {
    N.ETA: ((N.TIME, N.Y, N.X), "f4", dict(
        standard_name="sea_surface_height_above_mean_sea_level", long_name="free-surface elevation above still water",
        units="m", comment="highest crossing of the free surface in the column; missing where the column is dry")),
    N.H: ((N.TIME, N.Y, N.X), "f4", dict(
        standard_name="sea_floor_depth_below_sea_surface", long_name="water column height",
        units="m", comment="highest surface crossing minus bed elevation; 0 where dry")),
    N.CROSSINGS: ((N.TIME, N.Y, N.X), "i2", dict(
        long_name="number of free-surface crossings along the column", units="1",
        comment="1: ordinary surface; 3 or more: overturning crest or drops above the surface; "
                "2: water above a dry floor; 0: dry")),
}  # fmt: skip
VOLUME_VARIABLES = {
    N.U: ((N.TIME, N.Z, N.Y, N.X), "f4", dict(standard_name="sea_water_x_velocity", units="m s-1",
                                              long_name="x velocity at cell centres", comment=IN_WATER_ONLY)),
    N.V: ((N.TIME, N.Z, N.Y, N.X), "f4", dict(standard_name="sea_water_y_velocity", units="m s-1",
                                              long_name="y velocity at cell centres", comment=IN_WATER_ONLY)),
    N.W: ((N.TIME, N.Z, N.Y, N.X), "f4", dict(standard_name="upward_sea_water_velocity", units="m s-1",
                                              long_name="upward velocity at cell centres", comment=IN_WATER_ONLY)),
    N.PHI: ((N.TIME, N.Z, N.Y, N.X), "f4", dict(
        long_name="free-surface indicator: signed distance to the surface (grid) or 0.5 - colour field (sph)",
        comment="negative in water, positive in air; zero at the free surface")),
    N.PRESSURE: ((N.TIME, N.Z, N.Y, N.X), "f4", dict(
        standard_name="sea_water_pressure_due_to_sea_water", long_name="pressure", units="Pa", cell_methods="time: mean",
        comment="mean over the solver steps since the previous frame, weighted by their lengths")),
}  # fmt: skip
# the grid backend's indicator is a distance, the SPH backend's a colour fraction
PHI_UNITS = {"grid": "m", "sph": "1"}
# name: (units in 3D, units in 2D, long_name); 2D cases are one metre wide slices
DIAGNOSTICS = {
    "water_volume": ("m3", "m2", "water volume (per metre of width in 2D)"),
    "kinetic_energy": ("J", "J m-1", "kinetic energy of the water (per metre of width in 2D)"),
    "max_speed": ("m s-1", "m s-1", "largest fluid speed"),
    "dt_mean": ("s", "s", "mean time step since the previous frame"),
    "dt_min": ("s", "s", "smallest time step since the previous frame"),
    "steps": ("1", "1", "time steps taken so far"),
    "solver_iterations": ("1", "1", "mean pressure-solver iterations per step since the previous frame"),
    "solver_iterations_max": ("1", "1", "most pressure-solver iterations in one step since the previous frame"),
    "density_error": ("1", "1", "mean relative density error (SPH); missing for the grid backend"),
    "particle_count": ("1", "1", "number of fluid particles"),
    "wall_clock": ("s", "s", "wall-clock seconds since the run started"),
    "retries": ("1", "1", "retries after an instability so far (--on-unstable retry); each is in the history"),
}
FIELD_GROUPS = {"eta": (N.ETA, N.CROSSINGS), "h": (N.H,), "velocity": (N.U, N.V, N.W),
                "phi": (N.PHI,), "pressure": (N.PRESSURE,)}  # fmt: skip
# local tank coordinates in m: CF's projection coordinates are the nearest standard names
# (they also keep CF checkers from taking x and y for longitude and latitude)
HORIZONTAL_STANDARD_NAMES = {N.X: "projection_x_coordinate", N.Y: "projection_y_coordinate"}


def _why(path, exc):
    """A write error in words: HDF5 reports a full disk or a file-size limit as a bare 'HDF error'."""
    import resource
    import shutil

    reasons = []
    try:
        if shutil.disk_usage(Path(path).resolve().parent).free < 16 * 2**20:
            reasons.append("the disk is full")
    except OSError:
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY:
        reasons.append(f"files are limited to {soft} bytes here (ulimit -f)")
    detail = getattr(exc, "strerror", None) or str(exc)
    return " or ".join(reasons) + f" ({detail})" if reasons else detail


def _close_quietly(ds):
    try:
        ds.close()
    except (OSError, RuntimeError):
        pass  # the write already failed; that error is the one to report


def _close(ds, path):
    try:
        ds.close()
    except (OSError, RuntimeError) as exc:
        raise UserError(f"closing {path} failed: {_why(path, exc)}") from None


def _to_file_order(a):
    """(nx, ny, nz) solver order to CF (z, y, x); (nx, ny) to (y, x); NaN becomes missing."""
    a = np.ascontiguousarray(np.asarray(a).T)
    return np.ma.masked_invalid(a) if a.dtype.kind == "f" else a


def _time_coordinate(ds, name, long_name, axis=True):
    """A time coordinate; ``axis`` False for the gauges' own clock, which CF identifies by its
    units alone (CF 4.4), so that the frames' time is the file's one T axis (xgcm, cf-xarray)."""
    t = ds.createVariable(name, "f8", (name,))
    if axis:
        t.standard_name = "time"
        t.axis = "T"
    t.long_name = long_name
    t.units = TIME_UNITS
    t.units_metadata = TIME_UNITS_METADATA
    t.calendar = CALENDAR
    return t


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

    def __init__(self, path, case, backend, device, fields, warp_version="", command=None, resume=None):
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
        self._next = {"frame": 0, "gauge": 0, "obs": 0}
        if resume is not None:
            self._reopen(resume, f"{now} {command} (resumed)")
            return
        try:
            ds = netCDF4.Dataset(self.path, "w", format="NETCDF4")
        except OSError as exc:
            raise UserError(f"cannot write output file {self.path}: {exc.strerror or exc}") from None
        try:
            self._define(ds, backend, device, warp_version, f"{now} {command}")
            ds.close()
        except (OSError, RuntimeError) as exc:
            # nothing half-made stays under the final name
            _close_quietly(ds)
            self.path.unlink(missing_ok=True)
            raise UserError(f"cannot write output file {self.path}: {_why(self.path, exc)}") from None

    def _reopen(self, position, history):
        """Continue a file from a checkpoint's ``position()``: later frames are written over."""
        try:
            ds = netCDF4.Dataset(self.path, "a")
        except OSError as exc:
            raise UserError(f"cannot reopen output file {self.path} to resume: {exc.strerror or exc}") from None
        try:
            stored = getattr(ds, "case", None)
            if stored is None or stored.strip() != self.case.to_toml().strip():
                raise UserError(f"{self.path} holds another case than the checkpoint's; give --out the run's own file")
            if len(ds.dimensions[N.TIME]) < position["frame"]:
                raise UserError(f"{self.path} has fewer frames than the checkpoint expects: it is not the run's file")
            ds.history = f"{ds.history}\n{history}"
        finally:
            ds.close()
        self._next = dict(position)

    def _check_room(self, frame, particles):
        """Stop before a frame that might not fit: HDF5 leaves a file it failed to extend
        unreadable, so a full disk or a file-size limit must be met before the write."""
        import resource
        import shutil

        need = sum(np.asarray(frame[name]).nbytes for name in self.variables) + 8 * 64 * len(DIAGNOSTICS)
        need += sum(np.asarray(e).nbytes + 8 for e in self._gauge_eta)
        if particles is not None and "particles" in self.fields:
            need += particles["position"].nbytes + particles["velocity"].nbytes
        need = int(1.1 * need) + 2**15  # uncompressed and a tenth, plus room for HDF5 metadata
        n = self._next["frame"]
        free = shutil.disk_usage(self.path.resolve().parent).free
        size = self.path.stat().st_size
        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if need > free:
            why = f"the disk has {free / 2**20:.1f} MiB free and a frame may need {need / 2**20:.1f} MiB"
        elif soft != resource.RLIM_INFINITY and size + need > soft:
            why = f"files are limited to {soft} bytes here (ulimit -f); the file has {size} and a frame may add {need}"
        else:
            return
        raise UserError(f"stopping before frame {n} of {self.path}: {why}; the file keeps the {n} frame(s) "
                        "written so far (free some space, or write fewer fields with output.fields)")

    def rewind(self, position, note):
        """Go back to a ``position()`` (a retry after an instability): buffered gauge samples
        are dropped, later frames will be written over, and ``note`` goes into the history."""
        self._gauge_t.clear()
        self._gauge_eta.clear()
        self._next = dict(position)
        try:
            ds = netCDF4.Dataset(self.path, "a")
        except OSError as exc:
            raise UserError(f"cannot append to output file {self.path}: {exc.strerror or exc}") from None
        try:
            stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
            ds.history = f"{ds.history}\n{stamp} {note}"
        finally:
            ds.close()

    def position(self):
        """Where the next frame, gauge sample and particle go (for checkpoints)."""
        return dict(self._next)

    # ---- file layout -------------------------------------------------------------

    def _define(self, ds, backend, device, warp_version, history):
        spec = self.case.spec
        dom = spec.domain
        two_d = dom.dimensions == 2
        ds.Conventions = "CF-1.12"
        ds.title = spec.title or self.case.name
        ds.institution = "gridwaves"
        ds.source = f"gridwaves {__version__}, backend {backend}, warp-lang {warp_version}, device {device}"
        ds.history = history
        ds.references = "seed paper: controllable swells and breaking waves as a body force; see docs/wave_model.md"
        ds.comment = (
            "2D cases have y of length 1 (at y = 0). z is height above the tank floor; still water at "
            "still_water_level. See docs/output_format.md."
        )
        ds.case = self.case.to_toml()
        ds.case_name = self.case.name
        ds.backend = backend
        ds.dimensions_of_case = dom.dimensions
        ds.still_water_level = spec.water.level

        ds.createDimension(N.TIME, None)
        ds.createDimension(N.BOUNDS, 2)
        h = dom.cell_size
        for name, n, axis, extra in (
            (N.X, self.nx, "X", dict(long_name="x at cell centres (along the tank)")),
            (N.Y, self.ny, "Y", dict(long_name="y at cell centres (across the tank)")),
            (N.Z, self.nz, "Z", dict(long_name="height above the tank floor at cell centres", positive="up")),
        ):
            ds.createDimension(name, n)
            c = ds.createVariable(name, "f8", (name,))
            b = ds.createVariable(f"{name}_bnds", "f8", (name, N.BOUNDS))
            if name == N.Y and two_d:
                c[:] = [0.0]
                b[:] = [[-0.5 * h, 0.5 * h]]
            else:
                c[:] = (np.arange(n) + 0.5) * h
                b[:] = np.stack([np.arange(n) * h, (np.arange(n) + 1) * h], axis=1)
            c.units = "m"
            c.axis = axis
            c.bounds = f"{name}_bnds"
            if name in HORIZONTAL_STANDARD_NAMES:
                c.standard_name = HORIZONTAL_STANDARD_NAMES[name]
            for k, v in extra.items():
                setattr(c, k, v)

        _time_coordinate(ds, N.TIME, "simulated time")

        from ..geometry import bed_elevation_map, solid_distance

        xs = (np.arange(self.nx) + 0.5) * h
        ys = (np.arange(self.ny) + 0.5) * h if not two_d else np.zeros(1)
        zs = (np.arange(self.nz) + 0.5) * h
        bed = ds.createVariable(N.BED, "f4", (N.Y, N.X))
        bed[:] = bed_elevation_map(self.case, xs, ys)
        bed.long_name = "bed elevation above the tank floor"
        bed.units = "m"
        Z, Y, X = np.meshgrid(zs, ys, xs, indexing="ij")
        mask = ds.createVariable(N.SOLID, "i1", (N.Z, N.Y, N.X), compression="zlib", complevel=4)
        mask[:] = (solid_distance(self.case, X, Y, Z) < 0).astype(np.int8)
        mask.long_name = "cell centre inside a solid (bed or block)"
        mask.flag_values = np.array([0, 1], dtype=np.int8)
        mask.flag_meanings = "fluid_or_air solid"

        for name in self.variables:
            dims, dtype, attrs = {**SURFACE_VARIABLES, **VOLUME_VARIABLES}[name]
            chunks = (1,) + tuple(len(ds.dimensions[d]) for d in dims[1:])
            # crossings are defined in every column, so they need no missing value
            fill = netCDF4.default_fillvals[dtype] if dtype == "f4" else False
            var = ds.createVariable(name, dtype, dims, compression="zlib", complevel=4, shuffle=True,
                                    chunksizes=chunks, fill_value=fill)  # fmt: skip
            for k, v in attrs.items():
                setattr(var, k, v)
            if name == N.PHI:
                var.units = PHI_UNITS.get(backend, "1")

        for name, (units3, units2, long_name) in DIAGNOSTICS.items():
            var = ds.createVariable(name, "f8", (N.TIME,), fill_value=netCDF4.default_fillvals["f8"])
            var.units = units2 if two_d else units3
            var.long_name = long_name

        gauges = spec.output.gauges
        if gauges:
            ds.createDimension(N.STATION, len(gauges))
            ds.createDimension(N.GAUGE_TIME, None)
            sid = ds.createVariable(N.STATION_NAME, str, (N.STATION,))
            for i in range(len(gauges)):
                sid[i] = f"gauge{i}"
            sid.cf_role = "timeseries_id"
            sid.long_name = "gauge name"
            for k, name in enumerate((N.STATION_X, N.STATION_Y)):
                v = ds.createVariable(name, "f8", (N.STATION,))
                v[:] = [g[k] if k < len(g) else 0.0 for g in gauges]
                # no standard name: x and y are the file's X and Y axes (cf-xarray's ds.cf["X"])
                v.units = "m"
                v.long_name = f"gauge {'xy'[k]} (m, as the x and y coordinates)"
            _time_coordinate(ds, N.GAUGE_TIME, "simulated time of each gauge sample (every step)", axis=False)
            # the unlimited element dimension must lead (CF 9.3.1)
            ge = ds.createVariable(N.GAUGE_ETA, "f4", (N.GAUGE_TIME, N.STATION), chunksizes=(1024, len(gauges)),
                                   fill_value=netCDF4.default_fillvals["f4"])  # fmt: skip
            ge.standard_name = "sea_surface_height_above_mean_sea_level"
            ge.long_name = "free-surface elevation at the gauges, every time step"
            ge.units = "m"
            ge.coordinates = f"{N.STATION_X} {N.STATION_Y} {N.STATION_NAME}"
            # featureType is a file-wide attribute in CF and this file also holds gridded
            # fields, so the gauges name their feature type in an attribute of their own
            ds.gauge_feature_type = f"timeSeries ({N.STATION}, {N.GAUGE_TIME})"

        if "particles" in self.fields:
            ds.createDimension(N.OBS, None)
            for axis, name in zip("xyz", N.PARTICLE_POSITION):
                v = ds.createVariable(name, "f4", (N.OBS,), compression="zlib", chunksizes=(65536,))
                v.units = "m"
                v.long_name = f"particle {axis} position"
            for axis, name, std in zip("uvw", N.PARTICLE_VELOCITY, ("sea_water_x_velocity", "sea_water_y_velocity",
                                                                     "upward_sea_water_velocity")):  # fmt: skip
                v = ds.createVariable(name, "f4", (N.OBS,), compression="zlib", chunksizes=(65536,))
                v.units = "m s-1"
                v.standard_name = std
                v.long_name = f"particle {axis} velocity"
            start = ds.createVariable(N.FRAME_START, "i8", (N.TIME,))
            start.long_name = "index along obs of the frame's first particle"
            count = ds.createVariable(N.FRAME_COUNT, "i8", (N.TIME,))
            count.long_name = "number of particles in the frame"
            # a CF count variable: each frame's particles are one contiguous block of obs
            count.sample_dimension = N.OBS
            ds.particle_layout = (
                "contiguous ragged array by frame: frame n holds obs frame_start[n] .. frame_start[n] + "
                "frame_count[n] - 1"
            )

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
                (nx, ny, nz) for volume variables; keys from the case's fields. NaN
                is stored as missing.
            diagnostics: dict with keys of ``DIAGNOSTICS`` (missing ones are filled).
            particles: dict with "position" and "velocity", (N, 3) arrays, or None
                (stored as a frame of no particles).
        """
        self._check_room(frame, particles)
        try:
            ds = netCDF4.Dataset(self.path, "a")
        except OSError as exc:
            raise UserError(f"cannot append to output file {self.path}: {exc.strerror or exc}") from None
        try:
            n = self._next["frame"]
            ds[N.TIME][n] = time
            for name in self.variables:
                ds[name][n] = _to_file_order(frame[name])
            for name in DIAGNOSTICS:
                value = diagnostics.get(name)
                if value is not None and np.isfinite(value):
                    ds[name][n] = value
            if self._gauge_t:
                m = self._next["gauge"]
                k = len(self._gauge_t)
                ds[N.GAUGE_TIME][m : m + k] = self._gauge_t
                ds[N.GAUGE_ETA][m : m + k, :] = np.ma.masked_invalid(np.stack(self._gauge_eta))
                self._gauge_t.clear()
                self._gauge_eta.clear()
                self._next["gauge"] = m + k
            if "particles" in self.fields:
                start = self._next["obs"]
                count = 0
                if particles is not None:
                    pos, vel = particles["position"], particles["velocity"]
                    count = pos.shape[0]
                    for k, name in enumerate(N.PARTICLE_POSITION):
                        ds[name][start : start + count] = pos[:, k]
                    for k, name in enumerate(N.PARTICLE_VELOCITY):
                        ds[name][start : start + count] = vel[:, k]
                ds[N.FRAME_START][n] = start
                ds[N.FRAME_COUNT][n] = count
                self._next["obs"] = start + count
            ds.sync()
            self._next["frame"] = n + 1
        except (OSError, RuntimeError) as exc:
            _close_quietly(ds)
            raise UserError(f"writing frame {n} to {self.path} failed: {_why(self.path, exc)}; "
                            f"the file keeps the {n} frame(s) written before") from None
        _close(ds, self.path)
