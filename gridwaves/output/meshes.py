"""Free-surface meshes and particles per frame, as binary PLY files for offline rendering.

``gridwaves run --export-mesh`` writes ``<out stem>_mesh/frame_NNNN.ply``: the water
as a closed triangle mesh, extracted by marching cubes
(``warp.geometry.IsoSurfaceMarchingCubes``) from the free-surface indicator at cell
centres (< 0 in water: the grid backend's level set, the SPH backend's 0.5 - colour),
on the solver's device. Two things make the mesh watertight, so that a renderer can
treat it as a volume of water:

- the field is padded by one layer of cells outside the domain that mirror the
  adjacent cell with a positive sign, so water against a wall is closed exactly at
  the wall (the zero crossing lies midway between the two centres);
- cells inside solids take the absolute value of their indicator, which closes the
  water against the bed and the blocks in the same way.

Triangles wind counter-clockwise seen from the air, so normals point out of the water.
2D cases have no meshes of their own: the x-z slice is extruded across y over
``EXTRUDED_CELLS`` cells, which gives a slab of water for a side-on camera.

``--export-particles`` writes ``<out stem>_particles/frame_NNNN.ply``: the solver's
particles as vertices without faces (FLIP particles of the grid backend, which in
narrow-band mode lie only near the surface; SPH particles).

Vertices of both carry ``speed`` (m/s) and ``red``, ``green``, ``blue`` (the speed in
the previews' colour scale) besides x, y, z; particles also carry their velocity
``vx``, ``vy``, ``vz``. Coordinates are in metres in the case's frame (z up).
docs/rendering.md shows how to load the sequences in Blender and Mitsuba.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError

EXTRUDED_CELLS = 10  # thickness of a 2D case's slab of water, in cells
PLY_TYPES = {"f4": "float", "f8": "double", "u1": "uchar", "i1": "char", "i4": "int", "u4": "uint", "i2": "short",
             "u2": "ushort"}  # fmt: skip
PLY_DTYPES = {name: np.dtype("<" + code) for code, name in PLY_TYPES.items()}


# ---- PLY files -------------------------------------------------------------------------


def write_ply(path, vertex, faces=None):
    """Write a binary little-endian PLY file.

    Args:
        path: the file.
        vertex: ordered dict of vertex property name to a 1D array (float32, uint8, ...),
            all of one length.
        faces: (m, 3) integer array of triangles (vertex indices), or None for a point cloud.
    """
    names = list(vertex)
    count = len(vertex[names[0]])
    table = np.empty(count, dtype=[(n, np.asarray(vertex[n]).dtype.newbyteorder("<")) for n in names])
    for n in names:
        table[n] = vertex[n]
    header = ["ply", "format binary_little_endian 1.0", "comment written by gridwaves", f"element vertex {count}"]
    header += [f"property {PLY_TYPES[table.dtype[n].str[1:]]} {n}" for n in names]
    if faces is not None:
        header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    header.append("end_header")
    try:
        with open(path, "wb") as f:
            f.write(("\n".join(header) + "\n").encode("ascii"))
            f.write(table.tobytes())
            if faces is not None:
                rows = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
                rows["n"] = 3
                rows["v"] = faces
                f.write(rows.tobytes())
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}") from None


def read_ply(path):
    """Read a binary little-endian PLY file as ``write_ply`` writes it.

    Returns:
        (vertex, faces): a dict of vertex property arrays, and an (m, 3) int array of
        triangles or None when the file has no faces.
    """
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply" or f.readline().strip() != b"format binary_little_endian 1.0":
            raise UserError(f"{path} is not a binary little-endian PLY file")
        elements, current = [], None
        while (line := f.readline().decode("ascii").split()) != ["end_header"]:
            if line[0] == "element":
                current = (line[1], int(line[2]), [])
                elements.append(current)
            elif line[0] == "property":
                current[2].append(tuple(line[1:]))
        out = {}
        for name, count, props in elements:
            if props and props[0][0] == "list":
                rows = np.frombuffer(f.read(count * 13), dtype=[("n", "u1"), ("v", "<i4", (3,))], count=count)
                out[name] = rows["v"].copy()
            else:
                dtype = [(p[1], PLY_DTYPES[p[0]]) for p in props]
                out[name] = np.frombuffer(f.read(count * np.dtype(dtype).itemsize), dtype=dtype, count=count)
    vertex = out["vertex"]
    return {n: vertex[n].copy() for n in vertex.dtype.names}, out.get("face")


def speed_colours(speed, vmax):
    """(n, 3) uint8 colours of speeds (m/s) in the previews' colour scale from 0 to ``vmax``."""
    import matplotlib

    from .previews import COLOURMAP

    rgb = matplotlib.colormaps[COLOURMAP](np.clip(np.nan_to_num(speed, nan=0.0) / vmax, 0.0, 1.0))[:, :3]
    return np.round(255.0 * rgb).astype(np.uint8)


def _with_speed(vertex, speed, vmax):
    rgb = speed_colours(speed, vmax)
    vertex.update(speed=speed.astype(np.float32), red=rgb[:, 0], green=rgb[:, 1], blue=rgb[:, 2])
    return vertex


# ---- the free surface ------------------------------------------------------------------------


def closed_field(indicator, solid, extrude=1):
    """The indicator prepared for a watertight mesh: solids and a one-cell border outside the domain
    take the mirrored (positive) value of their neighbour, so water ends exactly at them.

    Args:
        indicator: (nx, ny, nz) NumPy array, < 0 in water.
        solid: (nx, ny, nz) booleans, cell centres inside solids.
        extrude: repeat the field this many times along y (2D slices, ny = 1).

    Returns:
        (nx + 2, ny * extrude + 2, nz + 2) float32 array.
    """
    phi = np.where(solid, np.abs(indicator), indicator).astype(np.float32)
    if extrude > 1:
        phi = np.repeat(phi, extrude, axis=1)
    padded = np.pad(phi, 1, mode="edge")
    border = np.ones(padded.shape, dtype=bool)
    border[1:-1, 1:-1, 1:-1] = False
    padded[border] = np.abs(padded[border])
    return padded


def surface_mesh(indicator, solid, cell, dimensions, device=None):
    """The water's closed surface by marching cubes.

    Args:
        indicator: (nx, ny, nz) indicator at cell centres, < 0 in water (NumPy or Warp).
        solid: (nx, ny, nz) booleans, cell centres inside solids.
        cell: cell size (m).
        dimensions: 2 or 3; a 2D slice is extruded over ``EXTRUDED_CELLS`` cells in y.
        device: Warp device to run on; default the indicator's, or the CPU for NumPy.

    Returns:
        (vertices, triangles): (n, 3) float32 positions in m and (m, 3) int32 indices.
    """
    import warp as wp
    import warp.geometry

    if isinstance(indicator, wp.array):
        device = device or indicator.device
        indicator = indicator.numpy()
    device = device or "cpu"
    field = closed_field(np.asarray(indicator), solid, EXTRUDED_CELLS if dimensions == 2 else 1)
    n = np.array(field.shape) - 2
    # node k of the padded field is the centre of cell k - 1
    lower = tuple(float(v) for v in -0.5 * cell * np.ones(3))
    upper = tuple(float(v) for v in (n + 0.5) * cell)
    verts, tris = warp.geometry.IsoSurfaceMarchingCubes.extract(
        wp.array(field, dtype=wp.float32, device=device), 0.0, lower=lower, upper=upper
    )
    return verts.numpy().reshape(-1, 3), tris.numpy().reshape(-1, 3)


def nearest_wet_cells(vertices, wet, cell):
    """For each mesh vertex, the (i, j, k) index arrays of the nearest water cell.

    Args:
        vertices: (n, 3) positions (m); a 2D case's extruded y must be flattened to 0.
        wet: (nx, ny, nz) booleans, True in water cells (at least one).
        cell: cell size (m).
    """
    from scipy.ndimage import distance_transform_edt

    # for every cell, the index of the nearest wet cell
    nearest = distance_transform_edt(~wet, return_distances=False, return_indices=True)
    shape = np.array(wet.shape)
    ijk = np.clip(np.floor(vertices / cell).astype(int), 0, shape - 1)
    return tuple(nearest[a][ijk[:, 0], ijk[:, 1], ijk[:, 2]] for a in range(3))


def vertex_speed(vertices, speed, cell):
    """Speed (m/s) at mesh vertices: that of the nearest water cell.

    Args:
        vertices: (n, 3) positions (m); a 2D case's extruded y is ignored.
        speed: (nx, ny, nz) speed at cell centres, NaN off water.
        cell: cell size (m).
    """
    wet = np.isfinite(speed)
    if not wet.any():
        return np.zeros(len(vertices), dtype=np.float32)
    return speed[nearest_wet_cells(vertices, wet, cell)].astype(np.float32)


def speed_surface(indicator, speed, solid, domain, device=None):
    """The free surface (``surface_mesh``) with the water's speed at its vertices (``vertex_speed``).

    Args:
        indicator: (nx, ny, nz) indicator, < 0 in water (NumPy or Warp).
        speed: (nx, ny, nz) speed at cell centres (m/s), NaN off water.
        solid: (nx, ny, nz) booleans, cell centres inside solids.
        domain: the case's ``Domain``.
        device: Warp device for the marching cubes (default as ``surface_mesh``).

    Returns:
        (vertices, triangles, vertex speeds).
    """
    verts, tris = surface_mesh(indicator, solid, domain.cell_size, domain.dimensions, device)
    flat = verts.copy()
    if domain.dimensions == 2:
        flat[:, 1] = 0.0  # every slab vertex samples the one slice
    return verts, tris, vertex_speed(flat, speed, domain.cell_size)


# ---- the on_frame callbacks ------------------------------------------------------------------


def _folder(path):
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create the folder {path}: {exc.strerror or exc}") from None
    return path


class MeshExport:
    """Callback (every frame) writing the free surface of every frame as ``frame_NNNN.ply``.

    Args:
        case: the ``Case`` being run.
        folder: where the files go (created), e.g. ``<out stem>_mesh``.
    """

    def __init__(self, case, folder):
        from .previews import solid_cells, speed_scale

        self.case = case
        self.folder = _folder(folder)
        self.solid = solid_cells(case)
        self.vmax = speed_scale(case)

    def __call__(self, sim):
        u, v, w = sim.velocity()
        verts, tris, speed = speed_surface(sim.indicator(on_device=True), np.sqrt(u * u + v * v + w * w), self.solid,
                                           self.case.spec.domain, sim.device)  # fmt: skip
        vertex = {"x": verts[:, 0], "y": verts[:, 1], "z": verts[:, 2]}
        write_ply(self.folder / f"frame_{sim.frame_index:04d}.ply", _with_speed(vertex, speed, self.vmax), tris)


class ParticleExport:
    """Callback (every frame) writing the solver's particles of every frame as ``frame_NNNN.ply``.

    Args:
        case: the ``Case`` being run.
        folder: where the files go (created), e.g. ``<out stem>_particles``.
    """

    def __init__(self, case, folder):
        from .previews import speed_scale

        self.folder = _folder(folder)
        self.vmax = speed_scale(case)

    def __call__(self, sim):
        p = sim.particles()
        pos = np.asarray(p["position"], dtype=np.float32).reshape(-1, 3)
        vel = np.asarray(p["velocity"], dtype=np.float32).reshape(-1, 3)
        vertex = {"x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2]}
        speed = np.linalg.norm(vel, axis=1)
        write_ply(self.folder / f"frame_{sim.frame_index:04d}.ply", _with_speed(vertex, speed, self.vmax))
