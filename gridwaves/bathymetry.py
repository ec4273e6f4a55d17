"""Bathymetry from a file: a grid of bed elevation z_b in CSV or NetCDF.

``[bed] file`` names it (docs/geometry.md):

- 2D cases, z_b(x): a CSV of two columns x, z (m; a header line is allowed), or a
  NetCDF variable along one dimension whose coordinate is x. It becomes the bed
  profile (``load_case`` writes the points into the resolved case).
- 3D cases, z_b(x, y): a CSV of three columns x, y, z covering a regular grid (rows in
  any order), or a NetCDF variable of two dimensions whose coordinates are x and y
  (named x and y, or with axis = "X" / "Y"). ``heightfield_solid`` closes the grid
  into a solid mesh, from its surface down to below the domain floor, which both
  backends take as one more mesh solid (``gridwaves.obstacles``). Outside the grid's
  extent the bed is the [bed] profile (flat at z = 0 by default).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import UserError


def _read_csv(path, columns):
    try:
        rows = np.genfromtxt(path, delimiter=",", dtype=float, comments="#")
    except ValueError as exc:
        raise UserError(f"bed.file {path}: not a CSV of numbers: {exc}") from None
    rows = np.atleast_2d(rows)
    rows = rows[~np.all(np.isnan(rows), axis=1)]  # a header line reads as NaN
    if rows.shape[1] != columns or np.isnan(rows).any():
        names = "x, z" if columns == 2 else "x, y, z"
        raise UserError(f"bed.file {path}: expected {columns} columns of numbers ({names} in m)")
    return rows


def _axis_of(var, dim):
    """"X", "Y" or None: which horizontal axis a NetCDF dimension is."""
    name = str(dim).lower()
    coord = var.coords.get(dim)
    axis = str(coord.attrs.get("axis", "")).upper() if coord is not None else ""
    if axis in ("X", "Y"):
        return axis
    return {"x": "X", "y": "Y"}.get(name)


def _read_netcdf(path, dimensions, variable):
    import xarray as xr

    try:
        ds = xr.open_dataset(path)
    except (OSError, ValueError) as exc:
        raise UserError(f"bed.file {path}: not a readable NetCDF file: {exc}") from None
    with ds:
        if variable is None:
            found = [v for v in ds.data_vars if ds[v].ndim == dimensions - 1]
            if len(found) != 1:
                raise UserError(f"bed.file {path}: give bed.variable, the variable of bed elevation (m); "
                                f"{dimensions - 1}D variables here: {', '.join(map(str, found)) or 'none'}")  # fmt: skip
            variable = found[0]
        if variable not in ds:
            raise UserError(f"bed.variable {variable!r}: not in {path}; it has {', '.join(map(str, ds.data_vars))}")
        var = ds[variable].load()
    if var.ndim != dimensions - 1:
        raise UserError(f"bed.variable {variable!r} in {path}: has {var.ndim} dimensions; a {dimensions}D case "
                        f"takes z_b along {'x' if dimensions == 2 else 'x and y'}")  # fmt: skip
    axes = {_axis_of(var, d): d for d in var.dims}
    if dimensions == 2:
        dim = var.dims[0]
        return np.asarray(var[dim].values, dtype=float), np.asarray(var.values, dtype=float)
    if set(axes) != {"X", "Y"}:
        raise UserError(f"bed.variable {variable!r} in {path}: cannot tell x from y in its dimensions {var.dims}; "
                        "name them x and y or give their coordinates axis = \"X\" / \"Y\"")  # fmt: skip
    var = var.transpose(axes["Y"], axes["X"])
    return (np.asarray(var[axes["X"]].values, dtype=float), np.asarray(var[axes["Y"]].values, dtype=float),
            np.asarray(var.values, dtype=float))  # fmt: skip


def read_bed_grid(path, dimensions, variable=None):
    """The bed elevation in a file.

    Args:
        path: a .csv or .nc file.
        dimensions: 2 (z_b(x)) or 3 (z_b(x, y)).
        variable: NetCDF: the variable's name; default the only one of the right rank.

    Returns:
        2D: (x, z), increasing x; 3D: (x (nx,), y (ny,), z (ny, nx)), increasing x and y. In m.

    Raises:
        UserError: a missing or unreadable file, a grid that is not regular, NaN elevations.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"bed.file {path} not found")
    if path.suffix.lower() == ".csv":
        rows = _read_csv(path, dimensions)
        if dimensions == 2:
            out = rows[np.argsort(rows[:, 0], kind="stable")].T
        else:
            xs, ys = np.unique(rows[:, 0]), np.unique(rows[:, 1])
            if len(rows) != len(xs) * len(ys):
                raise UserError(f"bed.file {path}: {len(rows)} rows do not cover a regular grid of "
                                f"{len(xs)} x values by {len(ys)} y values")  # fmt: skip
            z = np.full((len(ys), len(xs)), np.nan)
            z[np.searchsorted(ys, rows[:, 1]), np.searchsorted(xs, rows[:, 0])] = rows[:, 2]
            out = (xs, ys, z)
    elif path.suffix.lower() in (".nc", ".nc4", ".cdf"):
        out = _read_netcdf(path, dimensions, variable)
    else:
        raise UserError(f"bed.file {path}: expected a .csv or .nc file")
    if any(not np.all(np.isfinite(a)) for a in out):
        raise UserError(f"bed.file {path}: has missing (NaN) values; fill them first")
    if dimensions == 3:
        xs, ys, z = out
        if np.any(np.diff(xs) <= 0) or np.any(np.diff(ys) <= 0):
            order_x, order_y = np.argsort(xs), np.argsort(ys)
            xs, ys, z = xs[order_x], ys[order_y], z[np.ix_(order_y, order_x)]
        if len(xs) < 2 or len(ys) < 2 or np.any(np.diff(xs) <= 0) or np.any(np.diff(ys) <= 0):
            raise UserError(f"bed.file {path}: x and y need two or more distinct values each")
        out = (xs, ys, z)
    elif len(out[0]) < 1:
        raise UserError(f"bed.file {path}: no points")
    return out


def heightfield_solid(x, y, z, floor):
    """The bed grid as a closed solid: its surface on top, vertical sides down to ``floor``, a flat base.

    Args:
        x, y: (nx,), (ny,) increasing grid coordinates (m).
        z: (ny, nx) bed elevation (m).
        floor: the base's height (m), below the domain floor so the solid has no gap there.

    Returns:
        (vertices, triangles): (n, 3) float32 and (m, 3) int32, wound with normals outward.
    """
    nx, ny = len(x), len(y)
    X, Y = np.meshgrid(x, y)  # (ny, nx)
    top = np.stack([X.ravel(), Y.ravel(), z.ravel()], axis=1)
    base = np.stack([X.ravel(), Y.ravel(), np.full(X.size, floor)], axis=1)
    verts = np.concatenate([top, base])
    index = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = index[:-1, :-1].ravel(), index[:-1, 1:].ravel(), index[1:, 1:].ravel(), index[1:, :-1].ravel()
    up = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])  # counter-clockwise from above
    faces = [up, up[:, ::-1] + nx * ny]  # the base, seen from below
    # the four sides: each boundary edge of the top, walked counter-clockwise from above, with the base under it
    ring = np.concatenate([index[0, :], index[1:, -1], index[-1, -2::-1], index[-2:0:-1, 0]])
    p, q = ring, np.roll(ring, -1)
    faces += [np.stack([p, p + nx * ny, q + nx * ny], 1), np.stack([p, q + nx * ny, q], 1)]
    return verts.astype(np.float32), np.concatenate(faces).astype(np.int32)
