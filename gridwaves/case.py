"""Case files: the TOML schema, its validation and the resolved case.

A case file describes one scene in SI units: the domain, the still water and the
bed, solid blocks, sponges, the waves, the duration, the output and the settings of
each backend. ``load_case`` parses it once into a frozen ``Case``; every error a
user can make comes back as one ``UserError`` naming the file, the key path and
what is allowed.

Coordinates: x along the tank, y across it (3D only), z up. The domain spans
[0, length] x [0, width] x [0, height]; z = 0 is the domain floor and the still
water surface lies at z = water.level. 2D cases have no y.
"""

from __future__ import annotations

import math
import re
import tomllib
import typing
from pathlib import Path
from typing import Annotated, Literal

import pydantic
from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator, model_serializer, model_validator

from .errors import UserError

# Strict: TOML's true and false are never read as the numbers 1 and 0 (integers still
# pass as floats, as TOML writes them)
PositiveFloat = Annotated[float, Strict(), Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Strict(), Field(ge=0.0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Fraction = Annotated[float, Strict(), Field(allow_inf_nan=False)]
# Warp indexes the grid's cells with 32-bit integers
MAX_CELLS = 2**31 - 1
Point2 = tuple[FiniteFloat, FiniteFloat]
Polyline = tuple[Point2, ...]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


def _check_polyline(points, what, strictly_increasing=True):
    if len(points) < 1:
        raise ValueError(f"{what} needs at least one point")
    xs = [p[0] for p in points]
    for a, b in zip(xs, xs[1:]):
        if (b <= a) if strictly_increasing else (b < a):
            raise ValueError(f"{what} must have strictly increasing first coordinates (got {xs})")
    return points


class Domain(_Table):
    """The computational box and its resolution."""

    dimensions: Literal[2, 3] = Field(description="2 for an x-z slice, 3 for x-y-z")
    length: PositiveFloat = Field(description="extent along x (m)")
    width: NonNegativeFloat = Field(0.0, description="extent along y (m); 3D only")
    height: PositiveFloat = Field(description="extent along z (m)")
    cell_size: PositiveFloat = Field(description="edge of a cubic grid cell (m)")
    gravity: PositiveFloat = Field(9.81, description="gravitational acceleration (m s-2), acting along -z")

    @model_validator(mode="after")
    def _check(self):
        if self.dimensions == 3 and self.width <= 0.0:
            raise ValueError("width: a 3D domain needs width > 0 (m)")
        if self.dimensions == 2 and self.width != 0.0:
            raise ValueError("width: a 2D domain has no width; leave it out or set dimensions = 3")
        for axis, extent in self.extents().items():
            n = round(extent / self.cell_size)
            if n < 4:
                raise ValueError(
                    f"cell_size: {self.cell_size} m gives {n} cells along {axis} "
                    f"(extent {extent} m); at least 4 are needed"
                )
        cells = math.prod(self.shape)
        if cells > MAX_CELLS:
            raise ValueError(f"cell_size: {self.cell_size} m gives {cells:,} cells, more than the {MAX_CELLS:,} "
                             "the solvers can index (32-bit); make cell_size larger")  # fmt: skip
        return self

    def extents(self):
        """Extents by axis name, in m (no y in 2D)."""
        if self.dimensions == 2:
            return {"x": self.length, "z": self.height}
        return {"x": self.length, "y": self.width, "z": self.height}

    @property
    def shape(self):
        """Grid cells (nx, ny, nz); ny = 1 in 2D."""
        nx = max(1, round(self.length / self.cell_size))
        ny = 1 if self.dimensions == 2 else max(1, round(self.width / self.cell_size))
        nz = max(1, round(self.height / self.cell_size))
        return nx, ny, nz


class Water(_Table):
    """Still water and fluid properties."""

    level: NonNegativeFloat = Field(description="still-water surface above the domain floor (m); 0 = no still water")
    density: PositiveFloat = Field(1000.0, description="rest density (kg m-3)")
    viscosity: NonNegativeFloat = Field(1.0e-6, description="kinematic viscosity (m2 s-1)")


class Bed(_Table):
    """Bathymetry: bed elevation z_b(x) as a polyline, uniform across y, or read from a file
    (a 2D case's file becomes the profile; a 3D case's grid is a solid of its own)."""

    profile: Polyline = Field(((0.0, 0.0),), description="(x, z_bed) points (m); held constant beyond the ends")
    file: str | None = Field(None, description="CSV or NetCDF grid of bed elevation instead of profile: z_b(x) in 2D, z_b(x, y) in 3D (docs/geometry.md); relative to the case file's folder")
    variable: str | None = Field(None, description="NetCDF: the variable of bed elevation (m); default the only one of the right rank")

    @field_validator("profile")
    @classmethod
    def _check_profile(cls, v):
        # Equal x values are allowed so that a profile can describe a vertical step.
        return _check_polyline(v, "profile", strictly_increasing=False)

    def elevation(self, x):
        """Bed elevation (m) at x (m); x may be an array."""
        import numpy as np

        xs = np.array([p[0] for p in self.profile], dtype=float)
        zs = np.array([p[1] for p in self.profile], dtype=float)
        return np.interp(x, xs, zs)


class Box(_Table):
    """An axis-aligned box: (x, z) corners in 2D, (x, y, z) in 3D (m)."""

    min: tuple[FiniteFloat, ...] = Field(description="lowest corner (m)")
    max: tuple[FiniteFloat, ...] = Field(description="highest corner (m)")

    @model_validator(mode="after")
    def _check(self):
        if len(self.min) != len(self.max):
            raise ValueError("min and max must have the same number of coordinates")
        if any(b <= a for a, b in zip(self.min, self.max)):
            raise ValueError(f"max must exceed min on every axis (min {list(self.min)}, max {list(self.max)})")
        return self


class Obstacle(_Table):
    """A solid from a closed triangle mesh (STL, OBJ, PLY or any format trimesh reads), placed
    by ``scale`` then ``translate``; a 2D case uses its section by the plane y = ``slice_y``."""

    mesh: str = Field(description="mesh file; a relative path is relative to the case file's folder")
    scale: PositiveFloat = Field(1.0, description="factor from the file's units to m")
    translate: tuple[FiniteFloat, FiniteFloat, FiniteFloat] = Field((0.0, 0.0, 0.0), description="(x, y, z) offset (m), after scaling")
    slice_y: FiniteFloat = Field(0.0, description="2D cases: the plane y = slice_y (m, in the mesh's placed frame) that cuts it")


class Sponge(_Table):
    """An absorbing zone lining one wall: velocity relaxes to rest at a rate that
    rises from 0 at the zone's inner edge to ``rate`` at the wall (quadratically)."""

    side: Literal["x_min", "x_max", "y_min", "y_max"] = Field(description="the wall it lines")
    width: PositiveFloat = Field(description="thickness of the zone (m)")
    rate: PositiveFloat = Field(10.0, description="relaxation rate at the wall (s-1)")


class Solitary(_Table):
    """Initial condition: a solitary wave of height ``height`` with its crest at ``x``,
    travelling towards +x (first-order Boussinesq shape and velocity)."""

    height: PositiveFloat = Field(description="crest height above still water (m)")
    x: FiniteFloat = Field(description="crest position at t = 0 (m)")


class Curves(_Table):
    """Time curves: (time since the wave's start_time in s, factor) polylines that
    scale one parameter each; the factor is held beyond the ends."""

    height: Polyline | None = Field(None, description="factor on H")
    depth: Polyline | None = Field(None, description="factor on d")
    celerity: Polyline | None = Field(None, description="factor on c; the crest moves by its integral")
    lambda_x: Polyline | None = Field(None, description="factor on lambda_x")
    lambda_z: Polyline | None = Field(None, description="factor on lambda_z")

    @field_validator("*")
    @classmethod
    def _check_curve(cls, v, info):
        if v is None:
            return v
        _check_polyline(v, f"curve '{info.field_name}'")
        if info.field_name in ("height", "depth") and any(p[1] < 0 for p in v):
            raise ValueError(f"curve '{info.field_name}': factors must be >= 0")
        return v


# the wave parameters a time curve can scale, as the device record of a wave names its curves
CURVE_PARAMETERS = tuple(Curves.model_fields)


class WaveSpec(_Table):
    """One wave of the force model (see docs/wave_model.md). All lengths in m,
    times in s, the direction in degrees."""

    name: str = Field("", description="a label for output and logs")
    height: PositiveFloat = Field(description="H, wave height (m)")
    depth: PositiveFloat | None = Field(None, description="d (m); default: still-water depth at the shoaling point")
    celerity: FiniteFloat | None = Field(None, description="c, crest speed (m s-1); negative travels backwards")
    omega: FiniteFloat | None = Field(None, description="the paper's omega: crest advance per step (m)")
    omega_dt: PositiveFloat | None = Field(None, description="the step (s) that omega refers to")
    lambda_x: FiniteFloat = Field(1.0, description="scale of the horizontal force (s-1)")
    lambda_z: NonNegativeFloat = Field(32.5, description="scale of the vertical force (s-2)")
    x_shoal: FiniteFloat = Field(0.0, description="shoaling point along the direction of travel (m)")
    x_break: FiniteFloat | None = Field(None, description="breaking point along the direction of travel (m)")
    break_time: PositiveFloat | None = Field(None, description="time after start_time at which it breaks (s)")
    start_time: NonNegativeFloat = Field(0.0, description="when the wave's force starts (s)")
    direction: Annotated[float, Strict(), Field(ge=-360.0, le=360.0)] = Field(
        0.0, description="theta, from +x towards +y (degrees); -360 to 360")
    origin: Point2 = Field((0.0, 0.0), description="(x0, y0) of the wave's frame (m)")
    crest_width: PositiveFloat | None = Field(None, description="lateral extent of the crest (m); default unlimited")
    crest_edge: NonNegativeFloat | None = Field(None, description="taper at each end of the crest (m); default d")
    crest_profile: Polyline | None = Field(None, description="(lateral offset, factor on H) along the crest")
    curves: Curves = Field(Curves(), description="time curves scaling parameters, see [wave.curves]")

    @model_validator(mode="after")
    def _check(self):
        if self.celerity is None and self.omega is None:
            raise ValueError("give celerity (m/s), or omega together with omega_dt")
        if self.celerity is not None and self.omega is not None:
            raise ValueError("give celerity or omega, not both")
        if self.omega is not None and self.omega_dt is None:
            raise ValueError("omega needs omega_dt, the time step (s) it was tuned for (the paper used 0.001)")
        if self.omega is None and self.omega_dt is not None:
            raise ValueError("omega_dt only goes with omega")
        if self.speed == 0.0:
            raise ValueError(f"{'celerity' if self.celerity is not None else 'omega'}: must not be 0 "
                             "(a crest that stands still never travels or breaks)")  # fmt: skip
        if self.x_break is not None and self.break_time is not None:
            raise ValueError("give x_break or break_time, not both")
        if self.crest_profile is not None:
            _check_polyline(self.crest_profile, "crest_profile")
            if any(p[1] < 0 for p in self.crest_profile):
                raise ValueError("crest_profile: factors on H must be >= 0")
        if self.crest_width is not None and self.crest_edge is not None and 2 * self.crest_edge > self.crest_width:
            raise ValueError("crest_edge: the two tapers (2 x crest_edge) must fit in crest_width")
        return self

    @property
    def speed(self):
        """The celerity c in m/s (from omega / omega_dt when given that way)."""
        return self.celerity if self.celerity is not None else self.omega / self.omega_dt


class Time(_Table):
    """Duration and time stepping."""

    duration: PositiveFloat = Field(description="simulated time (s)")
    cfl: PositiveFloat = Field(0.8, description="largest advance per step, in cells (grid) or particle spacings (sph)")
    max_dt: PositiveFloat = Field(0.005, description="largest time step (s)")
    min_dt: PositiveFloat = Field(1.0e-6, description="a step below this is reported as an instability (s)")

    @model_validator(mode="after")
    def _check(self):
        if self.min_dt > self.max_dt:
            raise ValueError(f"min_dt: {self.min_dt} s is above max_dt ({self.max_dt} s)")
        return self


FIELD_NAMES = ("eta", "h", "velocity", "face_velocity", "phi", "pressure", "particles")


class Plane(_Table):
    """A plane of cells: one of x, y, z given (m); the layer of cells whose centres are nearest to it."""

    x: FiniteFloat | None = Field(None, description="the plane x = const (m)")
    y: FiniteFloat | None = Field(None, description="the plane y = const (m); 3D only")
    z: FiniteFloat | None = Field(None, description="the plane z = const (m)")

    @model_validator(mode="after")
    def _check(self):
        given = [a for a in "xyz" if getattr(self, a) is not None]
        if len(given) != 1:
            raise ValueError(f"give one of x, y, z (got {', '.join(given) or 'none'})")
        return self

    @property
    def axis(self):
        """The axis the plane is normal to, and its coordinate (m)."""
        return next((a, getattr(self, a)) for a in "xyz" if getattr(self, a) is not None)


# keys of the case's output that concern the whole run (its main file), not one output
RUN_OUTPUT_KEYS = ("gauges", "probes", "max_speed")
# keys only a later [[output]] table takes: the main file covers the whole tank, instantaneously
SCHEDULE_KEYS = ("name", "region", "slice", "average")
AVERAGED_FIELDS = ("eta", "h", "velocity", "face_velocity", "phi", "pressure")


class Output(_Table):
    """What is written, and when: the run's file (`[output]`, or the first of several
    `[[output]]` tables); each later `[[output]]` table is another file, `<out
    stem>_<name>.nc`, with its own fields, interval, region or slice, and time average
    (docs/output_format.md)."""

    interval: PositiveFloat = Field(0.05, description="simulated time between frames (s)")
    fields: tuple[Literal[FIELD_NAMES], ...] = Field(("eta", "h", "velocity"), description="fields written per frame")
    gauges: tuple[tuple[FiniteFloat, ...], ...] = Field((), description="(x) or (x, y) points (m): eta after every step, in the output's group 'series'; first output only")
    probes: tuple[tuple[FiniteFloat, ...], ...] = Field((), description="(x, z) or (x, y, z) points (m): velocity and pressure after every step, in the output's group 'series'; first output only")
    max_speed: PositiveFloat = Field(50.0, description="a speed above this is reported as an instability (m s-1); first output only")
    name: str | None = Field(None, description="later [[output]] tables: the file <out stem>_<name>.nc (letters, digits, _ and -)")
    region: Box | None = Field(None, description="later [[output]] tables: only the cells whose centres lie in this box (min, max corners, m)")
    slice: Plane | None = Field(None, description="later [[output]] tables: only the plane of cells nearest to x, y or z = const, e.g. {y = 0.5} (m)")
    average: Annotated[bool, Strict()] = Field(False, description="later [[output]] tables: each frame is the mean over the steps of its interval (weighted by their lengths)")


def _is_set(table, key):
    """Whether a table's key holds other than its default (a resolved case writes defaults out)."""
    return getattr(table, key) != type(table).model_fields[key].default


class _WindowError(ValueError):
    def __init__(self, key, msg):
        self.key = key
        super().__init__(msg)


def check_output_window(domain, output):
    """An output's region, slice, fields and average fit together and the domain.

    Raises:
        ValueError: what is wrong, with ``key`` the offending key path inside the output table.
    """
    nd = domain.dimensions
    axes = ("x", "z") if nd == 2 else ("x", "y", "z")
    extents = {a: getattr(domain, {"x": "length", "y": "width", "z": "height"}[a]) for a in axes}
    if output.region is not None and output.slice is not None:
        raise _WindowError(("slice",), "give region or slice, not both (a slice is a region one cell thick)")
    if output.region is not None:
        box = output.region
        if len(box.min) != nd:
            raise _WindowError(("region", "min"), f"a {nd}D case takes {'(x, z)' if nd == 2 else '(x, y, z)'} corners")
        h = domain.cell_size
        for a, lo, hi in zip(axes, box.min, box.max):
            n = round(extents[a] / h)
            if not any(lo <= (i + 0.5) * h <= hi for i in range(n)):
                raise _WindowError(("region",), f"no cell centre lies within [{lo}, {hi}] along {a} "
                                   f"(centres at {0.5 * h:g}, {1.5 * h:g}, ... {(n - 0.5) * h:g} m)")  # fmt: skip
    if output.slice is not None:
        axis, at = output.slice.axis
        if axis not in axes:
            raise _WindowError(("slice", axis), "a 2D case has no y: slice along x or z")
        if not 0.0 <= at <= extents[axis]:
            raise _WindowError(("slice", axis), f"{at} m is outside the domain [0, {extents[axis]}]")
    if "particles" in output.fields and (output.region is not None or output.slice is not None or output.average):
        raise _WindowError(("fields",), "particles are written whole and as they are: leave them out of an output "
                           "with a region, a slice or an average")  # fmt: skip
    if output.average:
        for name in output.fields:
            if name not in AVERAGED_FIELDS:
                raise _WindowError(("fields",), f"{name!r} cannot be averaged; averaged outputs take "
                                   f"{', '.join(AVERAGED_FIELDS)}")  # fmt: skip


class GridSettings(_Table):
    """Settings of the FLIP/level-set grid backend."""

    flip_ratio: Annotated[Fraction, Field(ge=0.0, le=1.0)] = Field(0.97, description="FLIP share of the FLIP/PIC blend")
    transfer: Literal["flip", "apic"] = Field("flip", description="particle-grid transfer")
    particles_per_cell: int | None = Field(None, ge=1, le=64, strict=True, description="default 2^dimensions")
    tolerance: Annotated[Fraction, Field(gt=0.0, lt=1.0)] = Field(1.0e-5, description="pressure relative residual")
    max_iterations: int = Field(500, ge=1, strict=True, description="pressure solver iteration limit")
    pressure_solver: Literal["auto", "mgpcg", "amg"] = Field(
        "auto", description="auto: Warp MGPCG on any device; amg: scipy CG with a pyamg preconditioner (CPU)"
    )
    narrow_band: Literal["auto", "on", "off"] = Field("auto", description="particles only near the surface; auto: on in 3D where the still water is at least 10 band depths deep (gridwaves check says what it chose)")
    band_cells: int = Field(4, ge=2, le=32, strict=True, description="narrow-band depth below the surface (cells)")


class SphSettings(_Table):
    """Settings of the SPH backend."""

    spacing: PositiveFloat | None = Field(None, description="particle spacing (m); default domain.cell_size / 2")
    solver: Literal["dfsph", "iisph"] = Field("dfsph", description="pressure solver")
    density_tolerance: Annotated[Fraction, Field(gt=0.0, lt=0.1)] = Field(
        5.0e-4, description="mean density error to reach (fraction) in a step of time.max_dt; a shorter step dt solves to this times dt / max_dt"
    )
    max_iterations: int = Field(1000, ge=1, strict=True, description="pressure iteration limit per step (a deep column at a fine spacing needs hundreds in a transient: Jacobi carries pressure about one neighbour ring per iteration)")
    viscosity: NonNegativeFloat = Field(0.01, description="XSPH velocity smoothing factor")


class CaseSpec(_Table):
    """A whole case file."""

    title: str = Field("", description="a name for the scene")
    description: str = Field("", description="free text")
    seed: int = Field(1, ge=0, strict=True, description="seed of the random particle jitter")
    domain: Domain = Field(description="the box and its grid")
    water: Water = Field(description="still water and fluid properties")
    bed: Bed = Field(Bed(), description="bathymetry; flat at z = 0 by default")
    block: tuple[Box, ...] = Field((), description="static solid boxes")
    obstacle: tuple[Obstacle, ...] = Field((), description="static solids from mesh files")
    column: tuple[Box, ...] = Field((), description="extra boxes of water at t = 0 (a dam break)")
    solitary: tuple[Solitary, ...] = Field((), description="solitary waves at t = 0")
    sponge: tuple[Sponge, ...] = Field((), description="absorbing zones along walls")
    wave: tuple[WaveSpec, ...] = Field((), description="waves of the force model")
    time: Time = Field(description="duration and time stepping")
    output: Output = Field(Output(), description="frames, fields and gauges: a table, or several [[output]] tables")
    outputs: tuple[Output, ...] = Field((), description="the [[output]] tables after the first (written as [[output]])")
    grid: GridSettings = Field(GridSettings(), description="grid backend settings")
    sph: SphSettings = Field(SphSettings(), description="SPH backend settings")

    @model_validator(mode="before")
    @classmethod
    def _split_outputs(cls, data):
        """``[[output]]`` tables: the first is ``output``, the rest ``outputs``."""
        if isinstance(data, dict):
            if "outputs" in data:
                raise _LocatedError(("outputs",), "unknown key; several outputs are [[output]] tables")
            tables = data.get("output")
            if isinstance(tables, list):
                if not tables:
                    raise _LocatedError(("output",), "an empty list: give [output] or [[output]] tables")
                data = {**data, "output": tables[0], "outputs": tuple(tables[1:])}
        return data

    @model_serializer(mode="wrap")
    def _join_outputs(self, handler):
        data = handler(self)
        more = data.pop("outputs", ())
        # each table with the keys it takes (the defaults of the others would read as set)
        data["output"] = {k: v for k, v in data["output"].items() if k not in SCHEDULE_KEYS}
        if more:
            data["output"] = [data["output"], *({k: v for k, v in o.items() if k not in RUN_OUTPUT_KEYS} for o in more)]
        return data

    @model_validator(mode="after")
    def _check_outputs(self):
        for key in SCHEDULE_KEYS:
            if _is_set(self.output, key):
                raise _LocatedError(("output", key), "only a later [[output]] table takes it: the first output is the "
                                    "run's file, of the whole tank; add a second [[output]] table with a name")  # fmt: skip
        names = set()
        for k, o in enumerate(self.outputs, start=1):
            for key in RUN_OUTPUT_KEYS:
                if _is_set(o, key):
                    raise _LocatedError(("output", k, key), "belongs in the first [[output]] table (the run's file)")
            if o.name is None or not o.name.replace("_", "a").replace("-", "a").isalnum() or not o.name.isascii():
                raise _LocatedError(("output", k, "name"), f"give each later [[output]] table a name of letters, "
                                    f"digits, _ and -, for its file <out stem>_<name>.nc (got {o.name!r})")  # fmt: skip
            if o.name in names:
                raise _LocatedError(("output", k, "name"), f"{o.name!r} names two outputs")
            names.add(o.name)
            try:
                check_output_window(self.domain, o)
            except ValueError as exc:
                raise _LocatedError(("output", k, *getattr(exc, "key", ())), str(exc)) from None
            if o.interval > self.time.duration:
                raise _LocatedError(("output", k, "interval"), "longer than time.duration: no frame would be written")
        return self

    @model_validator(mode="after")
    def _check_geometry(self):
        dom = self.domain
        nd = dom.dimensions
        hi = (dom.length, dom.height) if nd == 2 else (dom.length, dom.width, dom.height)
        axes = ("x", "z") if nd == 2 else ("x", "y", "z")
        coord = "(x, z)" if nd == 2 else "(x, y, z)"
        for kind in ("block", "column"):
            for i, box in enumerate(getattr(self, kind)):
                if len(box.min) != nd:
                    raise _LocatedError((kind, i, "min"), f"a {nd}D case takes {coord} corners")
                for a, lo_, hi_, top in zip(axes, box.min, box.max, hi):
                    if lo_ < 0.0 or hi_ > top:
                        raise _LocatedError(
                            (kind, i), f"box extends outside the domain along {a}: [{lo_}, {hi_}] not within [0, {top}]"
                        )
        if self.water.level >= dom.height:
            raise _LocatedError(("water", "level"), f"{self.water.level} m is not below the domain top "
                                f"({dom.height} m): the water needs air above it")  # fmt: skip
        for i, s in enumerate(self.solitary):
            if not 0.0 <= s.x <= dom.length:
                raise _LocatedError(("solitary", i, "x"),
                                    f"the crest at {s.x} m is outside the domain [0, {dom.length}]")  # fmt: skip
            depth = self.water.level - float(self.bed.elevation(s.x))
            if depth <= 0.0:
                raise _LocatedError(("solitary", i), f"no still water under the crest at x = {s.x} m (water.level "
                                    f"{self.water.level} m, bed {self.bed.elevation(s.x):.4g} m): a solitary wave "
                                    "needs a depth > 0")  # fmt: skip
        for i, g in enumerate(self.output.gauges):
            want = 1 if nd == 2 else 2
            if len(g) != want:
                raise _LocatedError(("output", "gauges", i), f"a {nd}D case takes gauges as {'(x)' if nd == 2 else '(x, y)'}")
            if not 0.0 <= g[0] <= dom.length or (nd == 3 and not 0.0 <= g[1] <= dom.width):
                raise _LocatedError(("output", "gauges", i), f"gauge {list(g)} is outside the domain")
        for i, p in enumerate(self.output.probes):
            if len(p) != nd:
                raise _LocatedError(("output", "probes", i), f"a {nd}D case takes probes as {coord}")
            if any(not 0.0 <= v <= top for v, top in zip(p, hi)):
                raise _LocatedError(("output", "probes", i), f"probe {list(p)} is outside the domain")
        for i, s in enumerate(self.sponge):
            if nd == 2 and s.side.startswith("y"):
                raise _LocatedError(("sponge", i, "side"), "a 2D case has no y walls; use x_min or x_max")
            extent = dom.length if s.side.startswith("x") else dom.width
            if s.width >= extent:
                raise _LocatedError(("sponge", i, "width"), f"{s.width} m fills the whole domain ({extent} m)")
        if self.output.interval > self.time.duration:
            raise _LocatedError(("output", "interval"), "longer than time.duration: no frame would be written")
        if self.bed.file is not None:
            if "profile" in self.bed.model_fields_set:
                raise _LocatedError(("bed", "file"), "give bed.profile or bed.file, not both")
            # a 3D grid is a solid of its own, not a profile: the depths the profile would give are unknown
            for i, w in enumerate(self.wave):
                if w.depth is None:
                    raise _LocatedError(("wave", i, "depth"), "give the depth d (m): with a 3D bed.file it is not "
                                                              "taken from the bed")  # fmt: skip
            if self.solitary:
                raise _LocatedError(("solitary",), "solitary waves need a bed profile (their depth comes from it), "
                                                   "not a 3D bed.file")  # fmt: skip
        for i, w in enumerate(self.wave):
            if nd == 2 and (w.direction % 180.0 != 0.0):
                raise _LocatedError(("wave", i, "direction"), "a 2D case takes direction 0 or 180 degrees only")
            if w.crest_width is not None and nd == 2:
                raise _LocatedError(("wave", i, "crest_width"), "a 2D case has no lateral extent")
            if w.depth is not None and w.depth > dom.height:
                raise _LocatedError(("wave", i, "depth"), f"{w.depth} m is deeper than the domain is high "
                                    f"({dom.height} m)")  # fmt: skip
        return self


class _LocatedError(ValueError):
    def __init__(self, loc, msg):
        self.loc = loc
        super().__init__(msg)


def _format_loc(loc):
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _model_at(loc):
    """The schema class found by following ``loc`` from the top, or None."""
    model = CaseSpec
    for part in loc:
        if isinstance(part, int):
            continue
        field = model.model_fields.get(part)
        if field is None:
            return None
        ann = field.annotation
        found = None
        for t in (ann, *typing.get_args(ann)):
            for tt in (t, *typing.get_args(t)):
                if isinstance(tt, type) and issubclass(tt, BaseModel):
                    found = tt
        if found is None:
            return None
        model = found
    return model


def _describe(err):
    loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and ("[" in p or p.startswith("function-"))))
    kind = err["type"]
    got = err.get("input")
    if kind == "extra_forbidden":
        parent = _model_at(loc[:-1])
        allowed = ", ".join(parent.model_fields) if parent else "see docs/case_format.md"
        return _format_loc(loc), f"unknown key '{loc[-1]}'; allowed here: {allowed}"
    if kind == "missing":
        parent = _model_at(loc[:-1])
        desc = ""
        if parent is not None and loc[-1] in parent.model_fields:
            d = parent.model_fields[loc[-1]].description
            desc = f" ({d})" if d else ""
        return _format_loc(loc), f"required key is missing{desc}"
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if kind == "tuple_type" and isinstance(got, dict) and loc and _model_at(loc) is not None:
        return _format_loc(loc), f"a single table where a list of them belongs: write [[{loc[-1]}]], not [{loc[-1]}]"
    shown = str(got).lower() if isinstance(got, bool) else repr(got)  # as TOML writes them
    if kind.endswith("_type") or kind.endswith("_parsing") or kind in ("literal_error",):
        msg = f"{msg} (got {shown})"
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal", "finite_number"):
        msg = f"{msg} (got {shown})"
    return _format_loc(loc), msg


def _format_validation(path, exc):
    lines = []
    for err in exc.errors():
        ctx_err = err.get("ctx", {}).get("error")
        if isinstance(ctx_err, _LocatedError):
            lines.append(f"  {_format_loc(ctx_err.loc)}: {ctx_err}")
            continue
        where, msg = _describe(err)
        # the [[output]] tables after the first are held as outputs[0], ...: say them as written
        where = re.sub(r"^outputs\[(\d+)\]", lambda m: f"output[{int(m[1]) + 1}]", where)
        lines.append(f"  {where}: {msg}")
    return f"case file {path} is invalid:\n" + "\n".join(lines)


def parse_override(text):
    """Split one ``--set KEY=VALUE`` into a key path and a TOML-typed value.

    Keys are dotted, with numbers for list entries: ``wave.0.height=0.3``.
    """
    if "=" not in text:
        raise UserError(f"--set {text!r}: expected KEY=VALUE, e.g. --set domain.cell_size=0.02")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise UserError(f"--set {text!r}: empty key")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value  # a bare word is a string
    path = [int(p) if p.isdigit() else p for p in key.split(".")]
    return path, parsed


def apply_override(raw, path, value, text):
    node = raw
    for i, part in enumerate(path[:-1]):
        nxt = path[i + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise UserError(f"--set {text}: no entry {part} at {_format_loc(path[:i]) or 'top level'}")
            node = node[part]
        else:
            if not isinstance(node, dict):
                raise UserError(f"--set {text}: {_format_loc(path[:i])} is not a table")
            node = node.setdefault(part, [] if isinstance(nxt, int) else {})
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise UserError(f"--set {text}: no entry {last} at {_format_loc(path[:-1])}")
        node[last] = value
    else:
        if not isinstance(node, dict):
            raise UserError(f"--set {text}: {_format_loc(path[:-1])} is not a table")
        node[last] = value


class Case:
    """A validated case: the spec plus where it came from and derived quantities."""

    def __init__(self, spec: CaseSpec, path: Path | None, raw: dict):
        self.spec = spec
        self.path = path
        self.raw = raw

    @property
    def name(self):
        return self.path.stem if self.path else "case"

    @property
    def sph_spacing(self):
        """The SPH particle spacing (m): ``sph.spacing``, by default half the cell size."""
        return self.spec.sph.spacing or self.spec.domain.cell_size / 2

    @property
    def particles_per_cell(self):
        """FLIP particles per grid cell: ``grid.particles_per_cell``, by default 2^dimensions."""
        return self.spec.grid.particles_per_cell or 2**self.spec.domain.dimensions

    def to_toml(self):
        """The fully resolved case (defaults filled in) as TOML text; loads back to the same case."""
        import tomli_w

        data = self.spec.model_dump(mode="json", exclude_none=True)
        return tomli_w.dumps(_toml_ready(data))


def _toml_ready(obj):
    if isinstance(obj, dict):
        return {k: _toml_ready(v) for k, v in obj.items() if not (isinstance(v, (list, tuple)) and len(v) == 0)}
    if isinstance(obj, (list, tuple)):
        return [_toml_ready(v) for v in obj]
    return obj


def validate_raw(raw: dict, source: str = "<case>"):
    """Validate an already-parsed case table; returns the CaseSpec or raises UserError."""
    try:
        return CaseSpec.model_validate(raw)
    except pydantic.ValidationError as exc:
        raise UserError(_format_validation(source, exc)) from None


def load_case(path, overrides=()) -> Case:
    """Read, override and validate a case file.

    Args:
        path: the TOML file, or the name of a shipped case (``plunging_2d``).
        overrides: ``KEY=VALUE`` strings applied on top of the file, in order.

    Returns:
        The validated ``Case``.

    Raises:
        UserError: the file is missing, not TOML, or not a valid case.
    """
    path = Path(path)
    if path.is_dir():
        raise UserError(f"case file {path} is a folder; give a case file (.toml) in it")
    if not path.is_file():
        from .shipped import shipped_file, shipped_names

        shipped = shipped_file("cases", str(path))
        if shipped is None:
            hint = "" if path.suffix == ".toml" else " (case files end in .toml)"
            names = ", ".join(shipped_names("cases"))
            raise UserError(f"case file {path} not found{hint}; shipped cases, by name: {names}")
        path = shipped
    try:
        raw = tomllib.loads(_case_text(path))
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"case file {path} is not valid TOML: {exc}") from None
    except OSError as exc:
        raise UserError(f"case file {path} cannot be read: {exc.strerror or exc}") from None
    for text in overrides:
        key_path, value = parse_override(text)
        apply_override(raw, key_path, value, text)
    _resolve_files(raw, path)
    spec = validate_raw(raw, str(path))
    _check_files(spec, path)
    return Case(spec, path, raw)


def _case_text(path):
    """The text of a case file: UTF-8 (TOML's encoding), a byte-order mark allowed."""
    data = path.read_bytes()
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise UserError(f"case file {path} is UTF-16 text; TOML files are UTF-8: save it as UTF-8")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(f"case file {path} is not UTF-8 text (byte {exc.start} is {data[exc.start]:#04x}); "
                        "TOML files are UTF-8") from None  # fmt: skip


def _resolve_files(raw, path):
    """File paths relative to the case file's folder made absolute, so that the resolved case
    (in an output file, a sweep member) names the same files from anywhere; a 2D case's
    bathymetry file read into its profile, so that the resolved case holds the bed itself."""
    for i, entry in enumerate(raw.get("obstacle", []) if isinstance(raw.get("obstacle"), list) else []):
        if isinstance(entry, dict) and isinstance(entry.get("mesh"), str):
            entry["mesh"] = _absolute(path, entry["mesh"], f"obstacle[{i}].mesh")
    bed = raw.get("bed")
    if isinstance(bed, dict) and isinstance(bed.get("file"), str):
        bed["file"] = _absolute(path, bed["file"], "bed.file")
        domain = raw.get("domain")
        if isinstance(domain, dict) and domain.get("dimensions") == 2 and "profile" not in bed:
            from .bathymetry import read_bed_grid

            x, z = read_bed_grid(bed.pop("file"), 2, bed.pop("variable", None))
            bed["profile"] = [[float(a), float(b)] for a, b in zip(x, z)]


def _absolute(path, name, key):
    """``name`` relative to the folder of the case file ``path``, as an absolute path."""
    try:
        return str((path.parent / name).resolve())
    except (ValueError, OSError) as exc:  # a NUL byte, a loop of links
        raise UserError(f"case file {path}: {key} {name!r} is not a usable file path ({exc})") from None


def _check_files(spec, path):
    """Every mesh file loads as a closed mesh (a run needs them; a case read back from an output file does not)."""
    from .obstacles import load_triangles

    for i, obstacle in enumerate(spec.obstacle):
        load_triangles(obstacle.mesh, obstacle.scale, obstacle.translate, f"case file {path}: obstacle[{i}].mesh")
    if spec.bed.file is not None:
        from .bathymetry import read_bed_grid

        try:
            read_bed_grid(spec.bed.file, 3, spec.bed.variable)
        except UserError as exc:
            raise UserError(f"case file {path}: {exc}") from None


def case_from_toml(text: str, source="<embedded case>") -> Case:
    """A case from TOML text, e.g. the ``case`` attribute of an output file."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{source} is not valid TOML: {exc}") from None
    return Case(validate_raw(raw, source), None, raw)


def solitary_celerity(g, depth, height):
    """Speed of a solitary wave, sqrt(g (d + H)) (m/s)."""
    return math.sqrt(g * (depth + height))


_TABLES = (
    ("(top level)", CaseSpec, "a case file"),
    ("[domain]", Domain, "the box and its grid"),
    ("[water]", Water, "still water and fluid properties"),
    ("[bed]", Bed, "bathymetry"),
    ("[[block]] and [[column]]", Box, "solid blocks; water boxes at t = 0"),
    ("[[obstacle]]", Obstacle, "solids from mesh files"),
    ("[[sponge]]", Sponge, "absorbing zones"),
    ("[[solitary]]", Solitary, "solitary waves at t = 0"),
    ("[[wave]]", WaveSpec, "the wave force model, one table per wave"),
    ("[wave.curves]", Curves, "time curves of a wave"),
    ("[time]", Time, "duration and time stepping"),
    ("[output] or [[output]]", Output, "what is written and when"),
    ("[output.slice]", Plane, "a plane of cells of a later [[output]]"),
    ("[grid]", GridSettings, "FLIP/level-set backend settings"),
    ("[sph]", SphSettings, "SPH backend settings"),
)


def schema_json() -> dict:
    """The case format as a JSON Schema (draft 2020-12), for editors that validate TOML or
    JSON as it is typed (e.g. Taplo, VS Code). The checks across keys (a 3D domain needs a
    width, boxes inside the domain, ...) are only in ``load_case``."""
    schema = CaseSpec.model_json_schema()
    # [output] is one table or several [[output]] tables; "outputs" is only how they are held
    del schema["properties"]["outputs"]
    one = schema["properties"]["output"]
    schema["properties"]["output"] = {"description": one["description"], "anyOf": [
        {"$ref": "#/$defs/Output"}, {"type": "array", "items": {"$ref": "#/$defs/Output"}, "minItems": 1}]}  # fmt: skip
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "gridwaves case file"
    return schema


def schema_markdown() -> str:
    """docs/case_format.md, generated from the schema so the two cannot drift apart."""
    out = [
        "# Case file format",
        "",
        "Generated from `gridwaves/case.py` by `gridwaves schema`; SI units throughout.",
        "x runs along the tank, y across it (3D only), z up; the domain spans [0, length] x",
        "[0, width] x [0, height] and the still water surface lies at z = water.level.",
        "",
    ]
    for title, model, what in _TABLES:
        doc = " ".join((model.__doc__ or what).strip().split("\n\n")[0].split())
        out += [f"## {title}", "", doc, ""]
        out += ["| key | type | default | meaning |", "| --- | --- | --- | --- |"]
        for name, field in model.model_fields.items():
            if model is CaseSpec and name == "outputs":
                continue  # the [[output]] tables after the first: [output] describes them
            if field.is_required():
                default = "required"
            else:
                d = field.default
                default = "" if d is None else (f"`{d!r}`" if not isinstance(d, BaseModel) else "")
            typ = _type_name(field)
            out.append(f"| `{name}` | {typ} | {default} | {field.description or ''} |")
        out.append("")
    return "\n".join(out)


def _type_name(field):
    ann = field.annotation
    names = {float: "number", int: "integer", str: "string", bool: "true or false"}
    if ann in names:
        return names[ann]
    if typing.get_origin(ann) is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(ann))
    args = typing.get_args(ann)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return "table"
    if typing.get_origin(ann) is tuple:
        inner = args[0] if args else None
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            return "array of tables"
        if typing.get_origin(inner) is Literal:
            return "list of " + ", ".join(repr(a) for a in typing.get_args(inner))
        return "list of numbers" if typing.get_origin(inner) is not tuple else "list of points"
    if args:
        base = [a for a in args if a is not type(None)]
        if base and typing.get_origin(base[0]) is tuple:
            return "list of points (optional)"
        if base and isinstance(base[0], type) and issubclass(base[0], BaseModel):
            return "table (optional)"
        if base and base[0] in names:
            return names[base[0]] + (" (optional)" if type(None) in args else "")
        if base and typing.get_origin(base[0]) is Annotated:
            return names.get(typing.get_args(base[0])[0], "number") + (" (optional)" if type(None) in args else "")
        if typing.get_origin(ann) is Annotated:
            return names.get(args[0], "number")
    return "value"
