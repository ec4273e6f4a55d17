"""The solids as a signed distance on the device, and the kinematic wall condition.

``solid_distance_at`` is the Warp twin of ``gridwaves.geometry.solid_distance`` with the
domain walls added (the box [0, L] x [0, W] x [0, H] is closed): the distance (m) to the
nearest wall, bed, block or mesh obstacle, negative inside a solid. A test checks the two agree.

Why a kinematic condition besides the boundary particles: the boundary particles push
on a fluid particle only through its density, once rho_i > rho0. A particle with a full
neighbourhood is held at its rest distance s/2 from a wall that way; a particle with a
deficient one (a thin film, the tip of a surge, a drop) is not, and sinks until the
boundary samples make up its missing neighbours, which for a particle alone is when its
centre reaches the surface. So as the positions are updated, a particle that would
come closer to a solid than ``clearance`` in this step loses the velocity that takes it
there (free slip: only the normal component changes):

    d(x + dt v) < clearance   ->   v += ((clearance - d(x + dt v)) / dt) n(x + dt v),

with d the signed distance and n its gradient (central differences), which moves the end
point of the step back out along the normal; repeated once more for corners. Particles
held by pressure never reach the clearance; the count of corrected particles is a diagnostic.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..body_force import CLOCK_DT
from ..obstacles import device_mesh, mesh_distance, mesh_solids
from .integration import WALL_CONTACTS

wp.set_module_options({"enable_backward": False})

CLEARANCE = 0.1  # closest approach of a particle centre to a solid, in spacings
CORNER_PASSES = 4  # end-point corrections; at a corner each pass removes 1 - 1/sqrt(2) of the overlap or more
FAR = 2.0  # the bed polyline is held beyond its ends this many domain sizes away (float32: not further)


@wp.struct
class Solids:
    extent: wp.vec3  # (L, W, H) of the domain box (m); W unused in 2D
    three_d: int  # 1 in 3D: y walls and y extents of blocks count
    bed: wp.array(dtype=wp.vec2)  # bed polyline (x, z), held beyond its ends
    block_lo: wp.array(dtype=wp.vec3)
    block_hi: wp.array(dtype=wp.vec3)
    meshes: wp.array(dtype=wp.uint64)  # the obstacles' wp.Mesh ids (gridwaves.obstacles)
    mesh_slice_y: wp.array(dtype=float)  # 2D: the y at which each mesh is cut


@wp.func
def bed_elevation(bed: wp.array(dtype=wp.vec2), x: float):
    """z_b(x), piecewise linear (numpy.interp semantics at vertical steps: the right value)."""
    n = bed.shape[0]
    z = bed[0][1]
    for k in range(n - 1):
        a = bed[k]
        b = bed[k + 1]
        if x >= a[0] and x <= b[0]:
            if b[0] > a[0]:
                z = a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0])
            else:
                z = b[1]
    if x > bed[n - 1][0]:
        z = bed[n - 1][1]
    return z


@wp.func
def bed_distance(bed: wp.array(dtype=wp.vec2), x: float, z: float):
    """Signed distance to the bed polyline, negative below it (geometry.bed_distance)."""
    best = float(1.0e30)
    p = wp.vec2(x, z)
    for k in range(bed.shape[0] - 1):
        a = bed[k]
        e = bed[k + 1] - a
        l2 = wp.dot(e, e)
        if l2 > 0.0:
            u = wp.clamp(wp.dot(p - a, e) / l2, 0.0, 1.0)
            best = wp.min(best, wp.length(p - (a + u * e)))
    if z < bed_elevation(bed, x):
        best = -best
    return best


@wp.func
def box_distance(lo: wp.vec3, hi: wp.vec3, p: wp.vec3, three_d: int):
    """Signed distance to an axis-aligned box (geometry.box_distance); y ignored in 2D."""
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    qx = wp.abs(p[0] - c[0]) - h[0]
    qz = wp.abs(p[2] - c[2]) - h[2]
    qy = float(-1.0e30)
    if three_d == 1:
        qy = wp.abs(p[1] - c[1]) - h[1]
    outside = wp.sqrt(wp.max(qx, 0.0) ** 2.0 + wp.max(qy, 0.0) ** 2.0 + wp.max(qz, 0.0) ** 2.0)
    return outside + wp.min(wp.max(wp.max(qx, qy), qz), 0.0)


@wp.func
def solid_distance_at(solids: Solids, p: wp.vec3):
    """Distance (m) to the nearest wall, bed, block or mesh obstacle; negative inside a solid."""
    e = solids.extent
    d = wp.min(wp.min(p[0], e[0] - p[0]), wp.min(p[2], e[2] - p[2]))
    if solids.three_d == 1:
        d = wp.min(d, wp.min(p[1], e[1] - p[1]))
    d = wp.min(d, bed_distance(solids.bed, p[0], p[2]))
    for k in range(solids.block_lo.shape[0]):
        d = wp.min(d, box_distance(solids.block_lo[k], solids.block_hi[k], p, solids.three_d))
    for k in range(solids.meshes.shape[0]):
        q = p
        if solids.three_d == 0:
            q = wp.vec3(p[0], solids.mesh_slice_y[k], p[2])
        d = wp.min(d, mesh_distance(solids.meshes[k], q))
    return d


@wp.func
def solid_normal(solids: Solids, p: wp.vec3, step: float):
    """Unit gradient of the distance (away from the solid), by central differences."""
    gx = solid_distance_at(solids, p + wp.vec3(step, 0.0, 0.0)) - solid_distance_at(solids, p - wp.vec3(step, 0.0, 0.0))
    gz = solid_distance_at(solids, p + wp.vec3(0.0, 0.0, step)) - solid_distance_at(solids, p - wp.vec3(0.0, 0.0, step))
    gy = float(0.0)
    if solids.three_d == 1:
        gy = solid_distance_at(solids, p + wp.vec3(0.0, step, 0.0)) - solid_distance_at(solids, p - wp.vec3(0.0, step, 0.0))
    g = wp.vec3(gx, gy, gz)
    n = wp.length(g)
    if n > 0.0:
        return g / n
    return g


@wp.kernel
def drift_clear_of_solids(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    solids: Solids,
    clock: wp.array(dtype=float),
    clearance: float,
    step: float,
    counters: wp.array(dtype=int),
):
    """The drift x += dt v, with the kinematic wall condition of the module docstring
    applied first at the end point x + dt v and repeated so that a corner (two solids)
    is left too; counts the corrected particles. One kernel for both: each is a pass over
    the particles alone, and the drift needs the corrected velocity."""
    i = wp.tid()
    p = x[i]
    u = v[i]
    dt = clock[CLOCK_DT]
    if solid_distance_at(solids, p) - dt * wp.length(u) <= clearance:  # it can reach the clearance in this step
        corrected = int(0)
        for _ in range(CORNER_PASSES):
            q = p + dt * u
            d = solid_distance_at(solids, q)
            if d < clearance:
                u = u + ((clearance - d) / dt) * solid_normal(solids, q, step)
                corrected = 1
        if corrected == 1:
            v[i] = u
            wp.atomic_add(counters, WALL_CONTACTS, 1)
    x[i] = p + dt * u


@wp.kernel
def distances(points: wp.array(dtype=wp.vec3), solids: Solids, out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = solid_distance_at(solids, points[i])


def make_solids(case, device) -> Solids:
    """The case's walls, bed, blocks and mesh obstacles on ``device``."""
    spec = case.spec
    dom = spec.domain
    three_d = dom.dimensions == 3
    solids = Solids()
    solids.extent = wp.vec3(dom.length, dom.width if three_d else 0.0, dom.height)
    solids.three_d = 1 if three_d else 0
    prof = np.array(spec.bed.profile, dtype=float)
    far = FAR * (dom.length + dom.height)
    bed = np.concatenate([[[prof[0, 0] - far, prof[0, 1]]], prof, [[prof[-1, 0] + far, prof[-1, 1]]]])
    solids.bed = wp.array(bed.astype(np.float32), dtype=wp.vec2, device=device)
    lo, hi = [], []
    for box in spec.block:
        if three_d:
            lo.append(box.min)
            hi.append(box.max)
        else:
            lo.append((box.min[0], 0.0, box.min[1]))
            hi.append((box.max[0], 0.0, box.max[1]))
    solids.block_lo = wp.array(np.array(lo, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    solids.block_hi = wp.array(np.array(hi, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    # device_mesh keeps each wp.Mesh alive for the process, so the ids stay valid
    meshes = mesh_solids(case)
    ids = [device_mesh(m, str(device)).id for m in meshes]
    solids.meshes = wp.array(np.array(ids, dtype=np.uint64), dtype=wp.uint64, device=device)
    solids.mesh_slice_y = wp.array(np.array([m.slice_y for m in meshes], dtype=np.float32), dtype=float,
                                   device=device)  # fmt: skip
    return solids


def solid_distances(solids: Solids, points, device):
    """``solid_distance_at`` at an (n, 3) array of points (NumPy), for checks."""
    p = wp.array(np.asarray(points, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    out = wp.zeros(p.shape[0], dtype=float, device=device)
    wp.launch(distances, dim=p.shape[0], inputs=[p, solids, out], device=device)
    return out.numpy()
