"""The NetCDF writer both backends use: one schema, CF-1.12 conventions.

Each frame is appended as it is produced, and no instant of the append leaves the file
damaged: HDF5 keeps no journal, and an append rewrites metadata that earlier frames
depend on (object headers, chunk index B-trees, heaps, the superblock) in several
writes, so a kill between two of them left the file unreadable or showed a frame half
written. The file named ``path`` is therefore never written to. Beside it, its spare
copy ``.<name>.spare`` holds the same file as it was before the last change; a change
(a frame, a history line) is made in the spare, after the change before it (which the
spare lacks), the spare is synced and closed and takes the file's name, atomically,
while the old file takes the spare's name (``NetCDFWriter._commit``). Each frame is so
written twice, into either file once; the cost does not grow with the file. The spare
is removed when the writer is, or at the process's end; a killed run leaves it, and the
next writer of the file removes it. A reader opening the file (xarray in a notebook)
finds a complete file, closed, and never stands in the way of the next frame: HDF5 file
locking is off in gridwaves processes (see ``gridwaves/__init__.py``) and an open that
fails anyway is retried for a few seconds. One run writes a file at a time
(``gridwaves.output.guard`` holds a lock file beside it). The series of gauges and
probes (``gridwaves.output.series``), sampled every step, are handed over with each frame
(its ``series`` rows) and written into the file's group ``series``. The writer is called
from one thread at a time (``gridwaves.output.background`` runs every call on its thread).

Particles go to a file of their own per frame, ``<stem>_particle_frames/frame_NNNNNN.nc``,
written under a temporary name and renamed into place before the frame enters the main
file: appended to one long ragged array in the main file, they rewrote chunks holding
earlier frames.

Layout (2D cases have y of length 1, at y = 0, so both dimensionalities read the same):

    dimensions  time (unlimited), z, y, x, nv = 2
    coordinates time, x, y, z (cell centres, with *_bnds)
    static      bed_elevation(y, x), solid_mask(z, y, x)
    per frame   eta, h, surface_crossings (time, y, x); u, v, w, phi, pressure (time, z, y, x);
                diagnostics (time); frame_count (time), the particles in each frame's
                own file (dimension obs; particle_x ... particle_w)
    group series  its own time (unlimited), station, probe: gauge_eta(time, station),
                probe_u ... probe_pressure(time, probe), a CF timeSeries (orthogonal multidimensional)

Missing values (dry columns in eta, air and solid cells in u, v, w, diagnostics a
backend does not have) are stored as ``_FillValue`` and read back as NaN.
docs/output_format.md describes every variable.
"""

from __future__ import annotations

import datetime as _dt
import os
import shutil
import sys
import time as _time
import weakref
from pathlib import Path

import netCDF4
import numpy as np

from .. import __version__
from ..errors import OutputError, UserError
from . import names as N
from ..loads import body_centres, body_names
from .series import PROBE_MEANING, probe_points, series_variables
from .windows import cut

TIME_UNITS = "seconds since 2000-01-01 00:00:00"
CALENDAR = "proleptic_gregorian"
# simulated time has no leap seconds; CF 1.11 recommends saying so
TIME_UNITS_METADATA = "leap_seconds: none"

# the seed paper, by what its text gives (it names no title or authors), and the model's reading of it
REFERENCES = ("Wave force model: the seed paper that presents 'a new method for controlling swells and breaking "
              "waves using fluid solvers' (a wave model describing wave forces, mapped to the fluid; ACM CCS "
              "I.3.7, I.3.8, J.2), as docs/wave_model.md reads it")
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
        comment="mean over the solver steps since the previous frame, weighted by their lengths; in frame 0, "
                "before any step, the initial pressure where the backend has one (sph), else missing (grid)")),
}  # fmt: skip
FACE_COMMENT = ("on the faces normal to the component's axis (SGRID location in 'location'); missing at faces "
                "with no water on either side; the grid backend's own faces, SPH's cell-centre velocity interpolated")
FACE_VARIABLES = {
    N.U_FACE: ((N.TIME, N.Z, N.Y, N.X_FACE), "f4", dict(standard_name="sea_water_x_velocity", units="m s-1",
               long_name="x velocity at the x faces", location="face1", comment=FACE_COMMENT)),
    N.V_FACE: ((N.TIME, N.Z, N.Y_FACE, N.X), "f4", dict(standard_name="sea_water_y_velocity", units="m s-1",
               long_name="y velocity at the y faces", location="face2", comment=FACE_COMMENT)),
    N.W_FACE: ((N.TIME, N.Z_FACE, N.Y, N.X), "f4", dict(standard_name="upward_sea_water_velocity", units="m s-1",
               long_name="upward velocity at the z faces", location="face3", comment=FACE_COMMENT)),
}  # fmt: skip
SCHEMA = {**SURFACE_VARIABLES, **VOLUME_VARIABLES, **FACE_VARIABLES}
# the axis (solver order) each face variable is staggered along
STAGGERED = {N.U_FACE: 0, N.V_FACE: 1, N.W_FACE: 2}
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
                "face_velocity": (N.U_FACE, N.V_FACE, N.W_FACE), "phi": (N.PHI,), "pressure": (N.PRESSURE,)}  # fmt: skip
# local tank coordinates in m: CF's projection coordinates are the nearest standard names
# (they also keep CF checkers from taking x and y for longitude and latitude)
HORIZONTAL_STANDARD_NAMES = {N.X: "projection_x_coordinate", N.Y: "projection_y_coordinate"}


# an open that fails is tried again this many times, the waits doubling from the first
# (about 6 s in all): a reader opening the file, a network file system catching up
OPEN_TRIES = 8
OPEN_FIRST_WAIT = 0.05
PARTICLE_FRAMES = "_particle_frames"
SPARE, SWAP = "spare", "swap"


def _why(path, exc):
    """A write error in words: HDF5 reports a full disk, a file-size limit or a folder
    made read-only as a bare 'HDF error'."""
    import resource

    reasons = []
    folder = Path(path).resolve().parent
    try:
        if shutil.disk_usage(folder).free < 16 * 2**20:
            reasons.append("the disk is full")
    except OSError:
        pass
    if not os.access(folder, os.W_OK):
        reasons.append(f"the folder {folder} is not writable")
    elif Path(path).exists() and not os.access(path, os.W_OK):
        reasons.append(f"{path} is not writable")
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


def open_for_append(path, what="append to", mode="a"):
    """``netCDF4.Dataset(path, mode)``, tried again while it fails (a reader may be opening it).
    The error names the output file (for its spare copy, the file it is the spare of)."""
    wait = OPEN_FIRST_WAIT
    for attempt in range(OPEN_TRIES):
        try:
            return netCDF4.Dataset(path, mode)
        except OSError as exc:
            if attempt == OPEN_TRIES - 1 or isinstance(exc, FileNotFoundError):
                hint = ""
                if "HDF error" in str(exc):
                    hint = ("; another program may hold it open with HDF5 file locking on (set "
                            "HDF5_USE_FILE_LOCKING=FALSE before it loads netCDF4 or h5py)")  # fmt: skip
                raise OutputError(f"cannot {what} output file {_output_of(path)}: {_why(path, exc)}{hint}") from None
            _time.sleep(wait)
            wait *= 2


def aside_path(path, tag):
    """``.<name>.<tag>`` beside the output file ``path``: its spare copy (``SPARE``) and the
    second name its file has during a swap (``SWAP``)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{tag}")


def _output_of(path):
    """The output file whose spare copy is ``path`` (``aside_path``); else ``path``."""
    path = Path(path)
    suffix = f".{SPARE}"
    if path.name.startswith(".") and path.name.endswith(suffix):
        return path.with_name(path.name[1 : -len(suffix)])
    return path


def _identity(path):
    """What tells a file changed: inode, size and modification time; None where there is none."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_size, st.st_mtime_ns


def _swap(spare, path):
    """Exchange the files named ``spare`` and ``path``, ``path`` naming a whole file at every
    instant: the old file takes a second name, the spare is renamed over it (atomic), and the
    old file then takes the spare's name. False where the file system has no hard links: the
    spare is renamed into place and no spare is left."""
    held = aside_path(path, SWAP)
    held.unlink(missing_ok=True)
    try:
        os.link(path, held)
    except OSError:
        os.replace(spare, path)
        return False
    os.replace(spare, path)
    os.replace(held, spare)
    return True


# the spare copies this process writes, by path: the writer that made each (only it removes it)
_SPARES = {}


def _release_spare(spare, owner):
    """Remove a writer's spare copy (the writer is gone, or the process ends)."""
    if _SPARES.get(spare) is owner:
        del _SPARES[spare]
        for name in (spare, spare.with_name(spare.name.removesuffix(SPARE) + SWAP)):
            name.unlink(missing_ok=True)


def particle_frame_path(path, frame):
    """The file of frame ``frame``'s particles: ``<stem>_particle_frames/frame_NNNNNN.nc`` beside ``path``."""
    path = Path(path)
    return path.with_name(path.stem + PARTICLE_FRAMES) / f"frame_{frame:06d}.nc"


def _fsync(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _rename_synced(made, path):
    """Sync the file ``made``, rename it to ``path`` (atomic) and sync the folder, so the
    rename itself reaches the disk."""
    _fsync(made)
    os.replace(made, path)
    _fsync(path.parent)


def write_particle_frame(path, frame, time, particles):
    """Write one frame's particles to their own file, atomically (temporary name, fsync, rename).

    Args:
        path: the run's output file; the particle file goes beside it (``particle_frame_path``).
        frame: the frame index.
        time: simulated time of the frame (s).
        particles: dict with "position" and "velocity", (N, 3) arrays, or None (no particles).

    Returns:
        The number of particles written.
    """
    final = particle_frame_path(path, frame)
    final.parent.mkdir(exist_ok=True)
    tmp = final.with_name(final.name + ".tmp")
    count = 0 if particles is None else int(particles["position"].shape[0])
    ds = netCDF4.Dataset(tmp, "w", format="NETCDF4")
    try:
        ds.Conventions = "CF-1.12"
        ds.title = f"particles of frame {frame} of {Path(path).name}"
        ds.source = f"gridwaves {__version__}"
        ds.history = f"{_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ')} written with frame {frame}"
        ds.frame = frame
        ds.createDimension(N.OBS, count)
        t = ds.createVariable(N.TIME, "f8", ())
        t.standard_name = "time"
        t.units = TIME_UNITS
        t.units_metadata = TIME_UNITS_METADATA
        t.calendar = CALENDAR
        t[...] = time
        columns = [*zip(N.PARTICLE_POSITION, "xyz", (None,) * 3, ("m",) * 3, ("position",) * 3),
                   *zip(N.PARTICLE_VELOCITY, "uvw", ("sea_water_x_velocity", "sea_water_y_velocity",
                                                     "upward_sea_water_velocity"), ("m s-1",) * 3, ("velocity",) * 3)]
        for k, (name, axis, std, units, what) in enumerate(columns):
            v = ds.createVariable(name, "f4", (N.OBS,), compression="zlib", complevel=1, shuffle=True,
                                  chunksizes=(max(1, min(count, 2**20)),))  # fmt: skip
            v.units = units
            v.long_name = f"particle {axis} {what}"
            if std:
                v.standard_name = std
            if count:
                v[:] = particles[what][:, k % 3]
        ds.close()
        _rename_synced(tmp, final)
    except (OSError, RuntimeError):
        _close_quietly(ds)
        tmp.unlink(missing_ok=True)
        raise
    return count


def _to_file_order(a):
    """(nx, ny, nz) solver order to CF (z, y, x); (nx, ny) to (y, x); NaN becomes missing. The
    result is a copy (of its own)."""
    a = np.ascontiguousarray(np.asarray(a).T)
    return np.ma.masked_invalid(a) if a.dtype.kind == "f" else a.copy()


def _add_history(line):
    """A change (``NetCDFWriter._commit``) adding ``line`` to a file's ``history``."""

    def add(ds):
        ds.history = f"{ds.history}\n{line}"

    return add


def append_history(path, line):
    """Add ``line`` to the ``history`` of the file ``path`` as a whole file: made in a copy,
    synced and renamed over it, so a kill leaves the file as it was or with the line (a
    writer of the file sees it changed and copies its spare again). For a change outside
    the writer's own (the live control's), on the writer thread.

    Raises:
        OutputError: the copy or the change failed; the file is as it was.
    """
    path = Path(path)
    made = path.with_name(f".{path.name}.history")
    try:
        shutil.copyfile(path, made)
        ds = open_for_append(made)
        try:
            _add_history(line)(ds)
        finally:
            ds.close()
        _rename_synced(made, path)
    except (OSError, RuntimeError) as exc:
        made.unlink(missing_ok=True)
        raise OutputError(f"adding to the history of {path} failed: {_why(path, exc)}") from None


def time_coordinate(ds, name, long_name):
    """A CF time coordinate ``name`` along its own dimension in ``ds`` (a file or a group)."""
    t = ds.createVariable(name, "f8", (name,))
    t.standard_name = "time"
    t.axis = "T"
    t.long_name = long_name
    t.units = TIME_UNITS
    t.units_metadata = TIME_UNITS_METADATA
    t.calendar = CALENDAR
    return t


def define_series(ds, case):
    """Create the group ``series`` in the open field file ``ds`` for ``case`` (none without gauges or probes)."""
    names = series_variables(case)
    if not names:
        return
    out = case.spec.output
    g = ds.createGroup(N.SERIES)
    g.featureType = "timeSeries"
    g.title = f"time series of {case.name}, sampled after every step"
    g.createDimension(N.SERIES_TIME, None)
    time_coordinate(g, N.SERIES_TIME, "simulated time of each sample (after every step)")
    if out.gauges:
        g.createDimension(N.STATION, len(out.gauges))
        _series_names(g, N.STATION_NAME, N.STATION, "gauge", len(out.gauges))
        for k, name in enumerate((N.STATION_X, N.STATION_Y)):
            v = g.createVariable(name, "f8", (N.STATION,))
            v[:] = [p[k] if k < len(p) else 0.0 for p in out.gauges]
            v.units = "m"
            v.long_name = f"gauge {'xy'[k]}"
        ge = _series_variable(g, N.GAUGE_ETA, N.STATION, len(out.gauges))
        ge.standard_name = "sea_surface_height_above_mean_sea_level"
        ge.long_name = "free-surface elevation at the gauges"
        ge.units = "m"
        ge.coordinates = f"{N.STATION_X} {N.STATION_Y} {N.STATION_NAME}"
    if out.probes:
        points = probe_points(case)
        g.createDimension(N.PROBE, len(points))
        _series_names(g, N.PROBE_NAME, N.PROBE, "probe", len(points))
        for k, name in enumerate(N.PROBE_POSITION):
            v = g.createVariable(name, "f8", (N.PROBE,))
            v[:] = points[:, k]
            v.units = "m"
            v.long_name = f"probe {'xyz'[k]}" + (" (height above the tank floor)" if k == 2 else "")
            if k == 2:
                v.positive = "up"
        for name in (n for n in names if n in PROBE_MEANING):
            v = _series_variable(g, name, N.PROBE, len(points))
            v.standard_name, v.units = PROBE_MEANING[name]
            v.long_name = f"{PROBE_MEANING[name][0].replace('_', ' ')} at the probes (NaN: dry)"
            v.coordinates = " ".join((*N.PROBE_POSITION, N.PROBE_NAME))
            if name == N.PROBE_PRESSURE:
                v.cell_methods = "time: mean (over the step ending at the sample)"
    bodies = body_names(case)
    if bodies:
        _define_bodies(g, case, bodies)


def _define_bodies(g, case, bodies):
    """The bodies' force and moment series in the group ``g`` (``gridwaves.loads``)."""
    two_d = case.spec.domain.dimensions == 2
    g.createDimension(N.BODY, len(bodies))
    sid = g.createVariable(N.BODY_NAME, str, (N.BODY,))
    for i, name in enumerate(bodies):
        sid[i] = name
    sid.cf_role = "timeseries_id"
    sid.long_name = "body name: the blocks, then the mesh obstacles"
    centres = body_centres(case)
    for k, name in enumerate(N.BODY_CENTRE):
        v = g.createVariable(name, "f8", (N.BODY,))
        v[:] = centres[:, k]
        v.units = "m"
        v.long_name = f"{'xyz'[k]} of the body's centre, about which its moment is taken"
    per_width = " per metre of width" if two_d else ""
    for names, what, units in ((N.FORCE, "force", "N m-1" if two_d else "N"),
                               (N.MOMENT, "moment about the body's centre", "N" if two_d else "N m")):  # fmt: skip
        for k, name in enumerate(names):
            v = _series_variable(g, name, N.BODY, len(bodies))
            v.units = units
            v.long_name = f"{'xyz'[k]} component of the water's {what} on the body{per_width}, in the step"
            v.coordinates = " ".join((*N.BODY_CENTRE, N.BODY_NAME))


def _series_names(g, variable, dim, prefix, count):
    sid = g.createVariable(variable, str, (dim,))
    for i in range(count):
        sid[i] = f"{prefix}{i}"
    sid.cf_role = "timeseries_id"
    sid.long_name = f"{prefix} name"


def _series_variable(g, name, dim, count):
    # the unlimited element dimension leads (CF 9.3.1)
    return g.createVariable(name, "f4", (N.SERIES_TIME, dim), chunksizes=(1024, count),
                            fill_value=netCDF4.default_fillvals["f4"])  # fmt: skip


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
        resume: a ``position()`` from a checkpoint: continue the file from there.
        series: keep the case's gauges and probes (``gridwaves.output.series``) in the group ``series``.
        window: the (x, y, z) index ranges of the cells written (``gridwaves.output.windows``);
            None: every cell.
        average: each frame holds the mean over its interval (``time_bnds``), not an instant.
    """

    def __init__(self, path, case, backend, device, fields, warp_version="", command=None, resume=None,
                 series=True, window=None, average=False):  # fmt: skip
        self.path = Path(path)
        self.case = case
        self.fields = tuple(fields)
        self.average = average
        # a crossing count has no mean
        self.variables = [v for f in self.fields for v in FIELD_GROUPS.get(f, ()) if not (average and v == N.CROSSINGS)]
        self.window = window if window is not None else tuple(slice(0, n) for n in case.spec.domain.shape)
        self.series = series_variables(case) if series else []
        self.nx, self.ny, self.nz = (w.stop - w.start for w in self.window)
        command = command or " ".join(["gridwaves"] + sys.argv[1:])
        now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        self._next = {"frame": 0, "series": 0}
        # the spare copy: the file as it was before the last change, which ``_behind`` redoes
        self.spare = aside_path(self.path, SPARE)
        self._behind = []
        self._spare_state = None  # (identity of the file, of the spare) after the last change; None: copy again
        # a spare or swap name a killed run left, or another writer of this process made
        _SPARES.pop(self.spare, None)
        for name in (self.spare, aside_path(self.path, SWAP)):
            name.unlink(missing_ok=True)
        _SPARES[self.spare] = owner = object()
        weakref.finalize(self, _release_spare, self.spare, owner)
        if resume is not None:
            self._reopen(resume, f"{now} {command} (resumed)")
            return
        # the file is made as the spare and copied into place: an existing file stays whole until then
        try:
            ds = netCDF4.Dataset(self.spare, "w", format="NETCDF4")
        except OSError as exc:
            raise UserError(f"cannot write output file {self.path}: {exc.strerror or exc}") from None
        # particle frames of a run this file replaces would read as this run's
        for old in particle_frame_path(self.path, 0).parent.glob("frame_*.nc*"):
            old.unlink()
        made = aside_path(self.path, SWAP)
        try:
            self._define(ds, backend, device, warp_version, f"{now} {command}")
            ds.close()
            shutil.copyfile(self.spare, made)
            _rename_synced(made, self.path)
        except (OSError, RuntimeError) as exc:
            _close_quietly(ds)
            for name in (self.spare, made):
                name.unlink(missing_ok=True)
            raise UserError(f"cannot write output file {self.path}: {_why(self.path, exc)}") from None
        self._spare_state = (_identity(self.path), _identity(self.spare))

    def _reopen(self, position, history):
        """Continue a file from a checkpoint's ``position()``: later frames are written over."""
        ds = open_for_append(self.path, "reopen, to resume,", mode="r")
        try:
            stored = getattr(ds, "case", None)
            if stored is None or stored.strip() != self.case.to_toml().strip():
                raise UserError(f"{self.path} holds another case than the checkpoint's; give --out the run's own file")
            if len(ds.dimensions[N.TIME]) < position["frame"]:
                raise UserError(f"{self.path} has fewer frames than the checkpoint expects: it is not the run's file")
        finally:
            ds.close()
        self._commit(_add_history(history), f"adding to the history of {self.path} failed: {{why}}")
        self._restore(position)

    def _restore(self, position):
        self._next = {"frame": position["frame"], "series": position["series"]}

    def _check_room(self, frame, series, particles):
        """Stop before a frame that might not fit. The file itself is never left half written
        (``_commit``), but a frame refused now is told with its cause, before any of it is made."""
        import resource

        grow = sum(np.asarray(frame[name]).nbytes for name in self.variables) + 8 * 64 * len(DIAGNOSTICS)
        grow += sum(np.asarray(v).nbytes + 8 for _, row in series for v in row.values())
        # uncompressed and a tenth, plus room for HDF5 metadata: the file to come (the spare) is the
        # file and this frame; the disk takes the frame before it too, which the spare lacks
        grow = int(1.1 * grow) + 2**15
        need = 2 * grow
        if particles is not None and "particles" in self.fields:
            need += particles["position"].nbytes + particles["velocity"].nbytes
        n = self._next["frame"]
        free = shutil.disk_usage(self.path.resolve().parent).free
        size = self.path.stat().st_size
        if self._spare_state is None or self._spare_state[0] != _identity(self.path):
            need += size  # the spare is copied from the file first
        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if need > free:
            why = f"the disk has {free / 2**20:.1f} MiB free and a frame may need {need / 2**20:.1f} MiB"
        elif soft != resource.RLIM_INFINITY and size + grow > soft:
            why = f"files are limited to {soft} bytes here (ulimit -f); the file has {size} and a frame may add {grow}"
        else:
            return
        raise OutputError(f"stopping before frame {n} of {self.path}: {why}; the file keeps the {n} frame(s) "
                          "written so far (free some space, or write fewer fields with output.fields)")

    def rewind(self, position, note):
        """Go back to a ``position()`` (a retry after an instability): later frames will be
        written over, and ``note`` goes into the history."""
        self._restore(position)
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        self._commit(_add_history(f"{stamp} {note}"), f"adding to the history of {self.path} failed: {{why}}")

    def position(self):
        """Where the next frame and series sample go (for checkpoints: JSON-ready)."""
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
        ds.references = REFERENCES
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
        for name, w, axis, extra in (
            (N.X, self.window[0], "X", dict(long_name="x at cell centres (along the tank)")),
            (N.Y, self.window[1], "Y", dict(long_name="y at cell centres (across the tank)")),
            (N.Z, self.window[2], "Z", dict(long_name="height above the tank floor at cell centres", positive="up")),
        ):
            cells = np.arange(w.start, w.stop)
            ds.createDimension(name, cells.size)
            c = ds.createVariable(name, "f8", (name,))
            b = ds.createVariable(f"{name}_bnds", "f8", (name, N.BOUNDS))
            if name == N.Y and two_d:
                c[:] = [0.0]
                b[:] = [[-0.5 * h, 0.5 * h]]
            else:
                c[:] = (cells + 0.5) * h
                b[:] = np.stack([cells * h, (cells + 1) * h], axis=1)
            c.units = "m"
            c.axis = axis
            c.bounds = f"{name}_bnds"
            if name in HORIZONTAL_STANDARD_NAMES:
                c.standard_name = HORIZONTAL_STANDARD_NAMES[name]
            for k, v in extra.items():
                setattr(c, k, v)
        if "face_velocity" in self.fields:
            self._define_faces(ds)

        t = time_coordinate(ds, N.TIME, "simulated time" + (" at the end of each frame's interval" if self.average else ""))
        if self.average:
            t.bounds = N.TIME_BOUNDS
            ds.createVariable(N.TIME_BOUNDS, "f8", (N.TIME, N.BOUNDS))

        from ..geometry import bed_elevation_map, solid_distance

        xs, ys, zs = (np.asarray(ds[a][:]) for a in (N.X, N.Y, N.Z))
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
            dims, dtype, attrs = SCHEMA[name]
            chunks = (1,) + tuple(len(ds.dimensions[d]) for d in dims[1:])
            # crossings are defined in every column, so they need no missing value
            fill = netCDF4.default_fillvals[dtype] if dtype == "f4" else False
            var = ds.createVariable(name, dtype, dims, compression="zlib", complevel=4, shuffle=True,
                                    chunksizes=chunks, fill_value=fill)  # fmt: skip
            for k, v in attrs.items():
                setattr(var, k, v)
            if self.average:
                var.cell_methods = "time: mean"
                var.comment = ("mean over the steps of the frame's interval (time_bnds), weighted by their lengths, "
                               "where the value is defined; frame 0 holds the initial state")  # fmt: skip
            if name == N.PHI:
                var.units = PHI_UNITS.get(backend, "1")

        for name, (units3, units2, long_name) in DIAGNOSTICS.items():
            var = ds.createVariable(name, "f8", (N.TIME,), fill_value=netCDF4.default_fillvals["f8"])
            var.units = units2 if two_d else units3
            var.long_name = long_name

        if self.series:
            define_series(ds, self.case)

        if "particles" in self.fields:
            count = ds.createVariable(N.FRAME_COUNT, "i8", (N.TIME,))
            count.long_name = "number of particles in the frame"
            count.units = "1"
            ds.particle_frames = f"{self.path.stem}{PARTICLE_FRAMES}/frame_{{frame:06d}}.nc"
            ds.particle_layout = (
                "each frame's particles are in a file of their own, particle_frames formatted with the frame "
                "index, beside this one: a CF file with dimension obs and particle_x ... particle_w"
            )

    def _define_faces(self, ds):
        """Face coordinates and the SGRID grid topology (SGRID 0.3), by which xgcm finds each
        axis's cell centres and, one more along it, its faces ("padding: none": the faces
        include both walls of the window)."""
        ds.Conventions = "CF-1.12 SGRID-0.3"
        h = self.case.spec.domain.cell_size
        for axis, (name, w) in enumerate(zip((N.X_FACE, N.Y_FACE, N.Z_FACE), self.window)):
            faces = np.arange(w.start, w.stop + 1)
            ds.createDimension(name, faces.size)
            c = ds.createVariable(name, "f8", (name,))
            # 2D: the one cell across sits on y = 0, its faces half a cell either side
            c[:] = (faces - 0.5) * h if axis == 1 and self.case.spec.domain.dimensions == 2 else faces * h
            c.units = "m"
            c.axis = "XYZ"[axis]  # the faces' axis too (cf-xarray says so from the topology anyway)
            if axis < 2:
                c.standard_name = HORIZONTAL_STANDARD_NAMES["xy"[axis]]
            if axis == 2:
                c.positive = "up"
            c.long_name = f"{'xyz'[axis]} at the cell faces normal to {'xyz'[axis]}"
        grid = ds.createVariable(N.GRID_TOPOLOGY, "i4", ())
        grid.cf_role = "grid_topology"
        grid.topology_dimension = 3
        grid.node_dimensions = f"{N.X_FACE} {N.Y_FACE} {N.Z_FACE}"
        # as SGRID's 3D example: a face k dimension is the node dimension along k, the cell
        # dimensions along the other two
        pairs = ((N.X, N.X_FACE), (N.Y, N.Y_FACE), (N.Z, N.Z_FACE))
        grid.volume_dimensions = " ".join(f"{c}: {f} (padding: none)" for c, f in pairs)
        for k in range(3):
            grid.setncattr(f"face{k + 1}_dimensions", " ".join(
                f"{f}: {f}" if a == k else f"{c}: {f} (padding: none)" for a, (c, f) in enumerate(pairs)))  # fmt: skip
        grid.node_coordinates = f"{N.X_FACE} {N.Y_FACE} {N.Z_FACE}"
        grid.long_name = "the grid's cells and faces (staggered, Arakawa C)"

    def cut(self, name, a):
        """The array of variable ``name`` (solver order) cut to this file's window."""
        return cut(a, self.window, STAGGERED.get(name))

    # ---- changing the file: in its spare copy, then swapped in -------------------------

    def _spare_ready(self):
        """Make the spare copy what the file was before its last change (``_behind`` redoes that
        change): as the writer left it, or copied from the file again (the first change of a
        writer that resumes, a failed change, a file changed by another hand)."""
        if self._spare_state is not None and self._spare_state == (_identity(self.path), _identity(self.spare)):
            return
        self._spare_state, self._behind = None, []
        shutil.copyfile(self.path, self.spare)

    def _commit(self, change, failed):
        """Make ``change(ds)`` (an open file; it may be made again) in the file, so that a kill at
        any instant leaves the file as before or with the change, and never half made.

        The change goes into the spare copy, after the change before it (which the spare lacks),
        and the spare, synced, takes the file's name (``_swap``): the file named ``self.path`` is
        never written to. The old file becomes the spare, lacking this change. ``failed``: the
        error's message, with ``{why}`` for the cause.

        Raises:
            OutputError: the change could not be made; the file is as it was.
        """
        try:
            self._spare_ready()
        except OSError as exc:
            self._spare_state = None
            raise OutputError(failed.format(why=f"copying it to {self.spare}: {_why(self.spare, exc)}")) from None
        ds = open_for_append(self.spare)
        try:
            for step in (*self._behind, change):
                step(ds)
            ds.sync()
        except (OSError, RuntimeError) as exc:
            _close_quietly(ds)
            self._spare_state = None  # half changed: copied again before the next change
            raise OutputError(failed.format(why=_why(self.path, exc))) from None
        try:
            ds.close()
            _fsync(self.spare)
            swapped = _swap(self.spare, self.path)
            _fsync(self.path.parent)  # the swap itself reaches the disk
        except (OSError, RuntimeError) as exc:
            self._spare_state = None
            raise OutputError(failed.format(why=_why(self.path, exc))) from None
        self._behind = [change]
        self._spare_state = (_identity(self.path), _identity(self.spare)) if swapped else None

    # ---- appending -----------------------------------------------------------------

    def write_frame(self, time, frame, diagnostics, series=(), particles=None, since=None, cut_already=False,
                    file_order=()):  # fmt: skip
        """Append one frame and close the file again.

        Args:
            time: simulated time (s).
            frame: dict of arrays in solver order, (nx, ny) for surface variables and
                (nx, ny, nz) for volume variables; keys from the case's fields. NaN
                is stored as missing.
            diagnostics: dict with keys of ``DIAGNOSTICS`` (missing ones are filled).
            series: the series' samples since the previous frame, [(time, {name: values})]
                (ignored by a file without the group ``series``).
            particles: dict with "position" and "velocity", (N, 3) arrays, or None
                (stored as a frame of no particles).
            since: an averaged output's start of the frame's interval (s), for ``time_bnds``.
            cut_already: the arrays of ``frame`` are already cut to the writer's window.
            file_order: names of arrays of ``frame`` already cut and in file order ((z, y, x), (y, x)).
        """
        series = list(series) if self.series else []
        self._check_room(frame, series, particles)
        n = self._next["frame"]
        count = None
        if "particles" in self.fields:
            try:
                count = write_particle_frame(self.path, n, time, particles)
            except (OSError, RuntimeError) as exc:
                raise OutputError(f"writing the particles of frame {n} beside {self.path} failed: "
                                  f"{_why(particle_frame_path(self.path, n), exc)}") from None  # fmt: skip
        # the arrays as they go into the file, copies of their own: the spare takes them again
        # with the next change, when the frame's buffers may hold another frame
        fields = {}
        for name in self.variables:
            if name in file_order:
                a = np.asarray(frame[name]).astype(SCHEMA[name][1], copy=False)
                fields[name] = np.ma.masked_invalid(a) if a.dtype.kind == "f" else a.copy()
            else:
                fields[name] = _to_file_order(frame[name] if cut_already else self.cut(name, frame[name]))
        values = {name: diagnostics[name] for name in DIAGNOSTICS
                  if diagnostics.get(name) is not None and np.isfinite(diagnostics[name])}  # fmt: skip
        m = self._next["series"]
        times = [t for t, _ in series]
        rows = {name: np.ma.masked_invalid(np.stack([row[name] for _, row in series])) for name in self.series
                if series}  # fmt: skip
        bounds = [time if since is None else since, time] if self.average else None

        def put(ds):
            ds[N.TIME][n] = time
            if bounds is not None:
                ds[N.TIME_BOUNDS][n, :] = bounds
            for name, a in fields.items():
                ds[name][n] = a
            for name, value in values.items():
                ds[name][n] = value
            if series:
                g, k = ds.groups[N.SERIES], len(series)
                g[N.SERIES_TIME][m : m + k] = times
                for name, a in rows.items():
                    g[name][m : m + k, :] = a
            if count is not None:
                ds[N.FRAME_COUNT][n] = count

        self._commit(put, f"writing frame {n} to {self.path} failed: {{why}}; the file keeps the {n} frame(s) "
                          "written before")  # fmt: skip
        self._next["series"] += len(series)
        self._next["frame"] = n + 1
