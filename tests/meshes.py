"""Closed test meshes written with trimesh: a prism extruded along y and a rotated box."""

import numpy as np
import trimesh


def prism(polygon_xz, y0, y1):
    """A convex polygon in (x, z), counter-clockwise, extruded from y0 to y1, as a closed trimesh."""
    p = np.asarray(polygon_xz, dtype=float)
    n = len(p)
    verts = np.concatenate([np.column_stack([p[:, 0], np.full(n, y), p[:, 1]]) for y in (y0, y1)])
    faces = [[0, k, k + 1] for k in range(1, n - 1)] + [[n, n + k + 1, n + k] for k in range(1, n - 1)]
    for k in range(n):
        a, b = k, (k + 1) % n
        faces += [[b, a, n + a], [b, n + a, n + b]]
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    return mesh


def half_planes(polygon_xz):
    """(normals, offsets) of a convex counter-clockwise polygon: inside where n . (x, z) < c for all."""
    p = np.asarray(polygon_xz, dtype=float)
    edge = np.roll(p, -1, axis=0) - p
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    return normal, np.sum(normal * p, axis=1)


def depth_in_polygon(polygon_xz, x, z):
    """How far (m) each point (x, z) lies inside a convex polygon (negative outside)."""
    normal, offset = half_planes(polygon_xz)
    return np.min(offset[None, :] - (np.stack([x, z], axis=1) @ normal.T), axis=1)


def rotated_box(centre, half, angle_deg):
    """A box of half-extents ``half`` turned by ``angle_deg`` about z, centred at ``centre``."""
    mesh = trimesh.creation.box(extents=2 * np.asarray(half, dtype=float))
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.radians(angle_deg), [0, 0, 1]))
    mesh.apply_translation(centre)
    return mesh


def depth_in_rotated_box(points, centre, half, angle_deg):
    """How far (m) each point lies inside the box of ``rotated_box`` (negative outside)."""
    a = np.radians(angle_deg)
    q = np.asarray(points, dtype=float) - centre
    local = np.stack([np.cos(a) * q[:, 0] + np.sin(a) * q[:, 1], -np.sin(a) * q[:, 0] + np.cos(a) * q[:, 1], q[:, 2]], 1)
    return np.min(np.asarray(half)[None, :] - np.abs(local), axis=1)


def depth_in_convex_mesh(mesh, points):
    """How far (m) each point lies inside a convex closed trimesh (negative outside), from its face planes."""
    normals, origins = np.asarray(mesh.face_normals), np.asarray(mesh.triangles[:, 0])
    offsets = np.sum(normals * origins, axis=1)
    return np.min(offsets[None, :] - np.asarray(points, dtype=float) @ normals.T, axis=1)
