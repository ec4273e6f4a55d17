"""Solids from triangle meshes (STL, OBJ, PLY): loading and their signed distance.

A case's ``[[obstacle]]`` names a mesh file; trimesh loads it (any format it reads),
the case's ``scale`` and ``translate`` place it, and it must be watertight, since
inside and outside are only defined for a closed surface. The signed distance to it
comes from Warp's mesh queries (``wp.mesh_query_point_sign_normal``: the closest point
through the mesh's BVH, the sign from the angle-weighted pseudo-normal there), one
``@wp.func`` that the host (``gridwaves.geometry.solid_distance``, from which the
previews and the initial water come), the grid backend's solid nodes and the SPH
backend's wall condition on the device call, so the backends see the same solid.

In a 2D case the mesh is cut by the plane y = ``slice_y``; the distance is the 3D one
there, which is the distance within the slice for a mesh extruded along y (a
breakwater's cross-section), and a bound on it otherwise. A 3D case's bathymetry grid
(``[bed] file``) becomes one more such solid (``MeshSolid``, ``mesh_solids``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from .errors import UserError

wp.set_module_options({"enable_backward": False})

FAR = 1.0e6  # m: every point of a case is closer than this to its meshes


def load_triangles(path, scale=1.0, translate=(0.0, 0.0, 0.0), what="obstacle"):
    """Vertices (n, 3) and triangles (m, 3) of a watertight mesh file, placed in the case's frame (m).

    Raises:
        UserError: the file is missing, not a mesh trimesh reads, empty or not closed.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{what}: mesh file {path} not found")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise UserError(f"{what}: cannot read {path} as a mesh (STL, OBJ, PLY, ...): {exc}") from None
    if len(mesh.faces) == 0:
        raise UserError(f"{what}: {path} has no triangles")
    if not mesh.is_watertight:
        raise UserError(f"{what}: {path} is not watertight (a closed surface is needed to tell inside from "
                        "outside); close its holes, e.g. with trimesh.repair.fill_holes or Blender's 3D-Print tools")  # fmt: skip
    if mesh.volume < 0:
        mesh.invert()  # inward normals: the pseudo-normal sign needs them outward
    verts = np.asarray(mesh.vertices, dtype=float) * scale + np.asarray(translate, dtype=float)
    return verts.astype(np.float32), np.asarray(mesh.faces, dtype=np.int32)


@dataclass(frozen=True)
class MeshSolid:
    """One closed triangle mesh that is a solid of the case: an obstacle's file, or the
    bathymetry grid of a 3D case (``gridwaves.bathymetry``) closed into a solid.

    Attributes:
        source: the file (an absolute path in a loaded case).
        kind: "obstacle" or "bathymetry".
        scale, translate: the obstacle's placement (m).
        slice_y: 2D cases: the plane that cuts the mesh (m).
        variable: bathymetry in NetCDF: the variable holding the bed elevation.
        floor: bathymetry: the bottom of the closed solid (m), below the domain floor.
    """

    source: str
    kind: str = "obstacle"
    scale: float = 1.0
    translate: tuple = (0.0, 0.0, 0.0)
    slice_y: float = 0.0
    variable: str | None = None
    floor: float = -1.0

    def triangles(self):
        """Vertices (n, 3) float32 and triangles (m, 3) int32, in the case's frame (m)."""
        if self.kind == "bathymetry":
            from .bathymetry import heightfield_solid, read_bed_grid

            return heightfield_solid(*read_bed_grid(self.source, 3, self.variable), self.floor)
        return load_triangles(self.source, self.scale, self.translate)


def mesh_solids(case):
    """The case's solids that are meshes: its obstacles, then a 3D case's bathymetry grid."""
    spec = case.spec
    out = [MeshSolid(o.mesh, "obstacle", float(o.scale), tuple(o.translate), float(o.slice_y))
           for o in spec.obstacle]  # fmt: skip
    if spec.bed.file is not None and spec.domain.dimensions == 3:
        out.append(MeshSolid(spec.bed.file, "bathymetry", variable=spec.bed.variable, floor=-spec.domain.cell_size))
    return out


@functools.lru_cache(maxsize=32)
def device_mesh(solid, device):
    """The ``wp.Mesh`` of a ``MeshSolid`` on ``device`` (built once per process and device)."""
    verts, tris = solid.triangles()
    return wp.Mesh(points=wp.array(verts, dtype=wp.vec3, device=device),
                   indices=wp.array(tris.ravel(), dtype=wp.int32, device=device))  # fmt: skip


@wp.func
def mesh_distance(mesh: wp.uint64, p: wp.vec3):
    """Signed distance (m) from p to a closed mesh, negative inside."""
    q = wp.mesh_query_point_sign_normal(mesh, p, FAR)
    if not q.result:
        return FAR
    return q.sign * wp.length(p - wp.mesh_eval_position(mesh, q.face, q.u, q.v))


@wp.kernel
def _distances(mesh: wp.uint64, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = mesh_distance(mesh, points[i])


def obstacle_distance(solid, x, y, z, dimensions):
    """Signed distance (m) to one ``MeshSolid`` at broadcastable x, y, z arrays, negative inside
    (on the host; in 2D, y is the slice's, ``solid.slice_y``)."""
    x, y, z = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, z)))
    if dimensions == 2:
        y = np.full(x.shape, solid.slice_y)
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1).astype(np.float32)
    if len(points) == 0:
        return np.zeros(x.shape)
    mesh = device_mesh(solid, "cpu")
    out = wp.empty(len(points), dtype=float, device="cpu")
    wp.launch(_distances, dim=len(points), inputs=[mesh.id, wp.array(points, dtype=wp.vec3, device="cpu"), out],
              device="cpu")  # fmt: skip
    return out.numpy().astype(float).reshape(x.shape)
