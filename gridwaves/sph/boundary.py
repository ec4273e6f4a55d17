"""Boundary particles for the solids: the domain box, the bed, the static blocks and mesh obstacles.

Interaction (Akinci et al. 2012, "Versatile rigid-fluid coupling for incompressible
SPH", ACM TOG 31(4)): a boundary sample b adds Psi_b = rho0 V_b to the density of the
fluid near it, rho_i = sum_j m_j W_ij + sum_b rho0 V_b W_ib, and its volume enters the
density rate and the pressure force like a fluid particle's. Samples are static; every
solid of a case is.

Sampling: layers at depths s/2, 3s/2, ... below each solid surface (s the particle
spacing), as many as fill the kernel support R of a fluid particle touching the wall
(2 in 3D, 3 in 2D):

- the domain box [0, L] x [0, W] x [0, H] (closed on every side) is wrapped in the fluid
  lattice continued through the walls, so that its flat faces continue the fluid's own
  lattice exactly;
- a block is sampled on its own lattice, stretched to fit its faces exactly;
- the bed polyline z_b(x) (uniform across y) is sampled along each segment's inward
  normal at arc-length spacing about s, with arcs around the vertices where the solid is
  convex, and only where the bed rises above the domain floor;
- a mesh obstacle is filled with the fluid's lattice as deep as the layers, inside its
  surface (its signed distance from ``gridwaves.obstacles``).

Volumes: samples on a lattice (the wall ring, a block) carry the volume of their lattice
cell, V0 for the ring (the fluid's own volume) and V0 (cell / s^d) for a stretched block
lattice: a fluid lattice touching them then has exactly the rest density, at flat walls
and corners alike. The bed samples are irregular (arc lengths, vertex arcs, overlaps with
the walls), so they get Akinci's volume correction: V_b = 1 / delta_b, delta_b = sum_k
W_bk over all boundary samples, makes a sample's volume inversely proportional to the
local sampling density. It is scaled so that a sample in a flat wall of these layers gets
exactly V0:

    V_b = V0 * delta_0 / delta_b,

delta_0 being delta_b of that flat wall. Applied to the lattice samples too it would
leave the first fluid particle at a concave corner 0.9 % under the rest density, which
is enough for the hydrostatic load to push it into the corner (measured).

The pressure of a sample is not mirrored from one fluid particle but extrapolated from
all of its fluid neighbours with the hydrostatic correction of Adami, Hu and Adams (2012)
(pressure.py): with mirroring alone a still tank cannot carry its weight at the walls.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..geometry import bed_distance, solid_distance
from ..obstacles import mesh_solids
from .kernels import SUPPORT_SPACINGS, SphKernel, kernel_values, kernel_w
from .neighbours import CellGrid, cell_of, row_range, search_rows

wp.set_module_options({"enable_backward": False})


def layer_depths(dimensions):
    """Sample depths below a solid surface (in spacings): enough layers to fill the support
    of a fluid particle touching it."""
    return tuple(k + 0.5 for k in range(int(math.ceil(SUPPORT_SPACINGS[dimensions]))))


LATTICE = 1.0  # volume scale (cell / s^d) of a sample on the fluid lattice
CORRECTED = 0.0  # marks an irregular sample whose volume comes from Akinci's correction


@wp.struct
class BoundarySamples:
    """Static boundary samples, sorted by cell."""

    x: wp.array(dtype=wp.vec3)  # positions (m)
    volume: wp.array(dtype=float)  # V_b (m^d)
    xv: wp.array(dtype=wp.vec4)  # (x, V_b), which the neighbour loops gather in one load (gather.load_vec4)


def _axis_sets(extents, spacing, depths):
    """Per axis: the fluid lattice inside [0, extent] and the wall layers on each side."""
    sets = []
    for extent in extents:
        n = int(math.floor(extent / spacing + 1e-6))
        inside = (np.arange(n) + 0.5) * spacing
        below = -np.array(depths[::-1]) * spacing
        above = extent + np.array(depths) * spacing
        sets.append((inside, np.concatenate([below, above])))
    return sets


def domain_samples(extents, spacing, depths):
    """Samples wrapping the box [0, e_0] x ... (one extent per axis), as (n, len(extents)).

    Each outside point is produced once: by the first axis along which it lies outside
    the box (earlier axes inside, later axes anywhere)."""
    sets = _axis_sets(extents, spacing, depths)
    blocks = []
    for a in range(len(extents)):
        axes = []
        for b, (inside, outside) in enumerate(sets):
            if b < a:
                axes.append(inside)
            elif b == a:
                axes.append(outside)
            else:
                axes.append(np.concatenate([inside, outside]))
        grids = np.meshgrid(*axes, indexing="ij")
        blocks.append(np.stack([g.ravel() for g in grids], axis=1))
    return np.concatenate(blocks)


def block_samples(box, spacing, depths):
    """Layers inside an axis-aligned box, on a lattice stretched to fit its faces.

    Returns:
        (points, cell): the samples and their lattice cell volume in units of s^d.
    """
    axes, depth = [], []
    cell = 1.0
    for lo, hi in zip(box.min, box.max):
        n = max(1, round((hi - lo) / spacing))
        i = np.arange(n)
        axes.append(lo + (i + 0.5) * (hi - lo) / n)
        depth.append(np.minimum(i, n - 1 - i))  # layer index from the nearest face
        cell *= (hi - lo) / n / spacing
    grids = np.meshgrid(*axes, indexing="ij")
    layer = np.minimum.reduce(np.meshgrid(*depth, indexing="ij"))
    keep = layer < len(depths)
    return np.stack([g[keep] for g in grids], axis=1), cell


def bed_samples(case, spacing, depths):
    """(x, z) samples of the bed above the domain floor, within [0, length]."""
    spec = case.spec
    length = spec.domain.length
    prof = np.array(spec.bed.profile, dtype=float)
    # hold the profile beyond its ends, as Bed.elevation does, to cover [0, length]
    pts = np.concatenate([[[min(prof[0, 0], 0.0) - 2 * spacing, prof[0, 1]]], prof,
                          [[max(prof[-1, 0], length) + 2 * spacing, prof[-1, 1]]]])  # fmt: skip
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    pts0, seg, seg_len = pts[:-1][seg_len > 0], seg[seg_len > 0], seg_len[seg_len > 0]
    tangent = seg / seg_len[:, None]
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)  # into the solid (below the bed)
    out = []
    for p0, t, n, ln in zip(pts0, tangent, normal, seg_len):
        k = max(1, round(ln / spacing))
        along = (np.arange(k) + 0.5) * ln / k
        for depth in depths:
            out.append(p0 + along[:, None] * t + depth * spacing * n)
    # arcs around vertices where the path turns left, i.e. the solid on its right is convex
    for k in range(len(tangent) - 1):
        t1, t2 = tangent[k], tangent[k + 1]
        turn = t1[0] * t2[1] - t1[1] * t2[0]
        if turn <= 1e-9:
            continue
        vertex = pts0[k + 1]
        a1 = math.atan2(normal[k][1], normal[k][0])
        a2 = math.atan2(normal[k + 1][1], normal[k + 1][0])
        sweep = (a2 - a1) % (2 * math.pi)
        for depth in depths:
            r = depth * spacing
            m = int(math.floor(sweep * r / spacing))
            if m < 1:
                continue
            ang = a1 + sweep * np.arange(1, m + 1) / (m + 1)
            out.append(vertex + r * np.stack([np.cos(ang), np.sin(ang)], axis=1))
    xz = np.concatenate(out) if out else np.zeros((0, 2))
    inside = bed_distance(case, xz[:, 0], xz[:, 1]) < -0.25 * spacing
    keep = inside & (xz[:, 0] >= 0.0) & (xz[:, 0] <= length) & (xz[:, 1] >= 0.0)
    return xz[keep]


def obstacle_samples(case, solid, spacing, depths):
    """Samples filling the shell of a mesh solid (``gridwaves.obstacles.MeshSolid``) as deep as
    the layers: the fluid's lattice points inside it within ``len(depths)`` spacings of its
    surface ((x, z) in 2D)."""
    from ..obstacles import obstacle_distance

    dom = case.spec.domain
    verts, _ = solid.triangles()
    three_d = dom.dimensions == 3
    extents = (dom.length, dom.width, dom.height) if three_d else (dom.length, dom.height)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    if not three_d:
        lo, hi = lo[[0, 2]], hi[[0, 2]]
    axes = []
    for a, b, top in zip(lo, hi, extents):  # the lattice (i + 1/2) s of the fluid, within the domain
        i = np.arange(max(0, math.floor(a / spacing - 0.5)), min(math.ceil(b / spacing + 0.5), round(top / spacing)))
        axes.append((i + 0.5) * spacing)
    pts = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    if not len(pts):
        return pts
    if three_d:
        d = obstacle_distance(solid, pts[:, 0], pts[:, 1], pts[:, 2], 3)
    else:
        d = obstacle_distance(solid, pts[:, 0], 0.0, pts[:, 1], 2)
    return pts[(d < 0.0) & (d > -len(depths) * spacing)]


def sample_solids(case, spacing):
    """Every boundary sample of the case.

    Returns:
        (points, scale): (n, 3) positions (y = 0 in 2D) and (n,) volume scales, the
        lattice cell volume in units of s^d, or CORRECTED for the bed and obstacle samples.
    """
    dom = case.spec.domain
    three_d = dom.dimensions == 3
    extents = (dom.length, dom.width, dom.height) if three_d else (dom.length, dom.height)
    depths = layer_depths(dom.dimensions)
    parts = [(domain_samples(extents, spacing, depths), LATTICE)]
    parts += [block_samples(box, spacing, depths) for box in case.spec.block]
    bed = bed_samples(case, spacing, depths)
    if three_d and len(bed):
        ys = (np.arange(int(math.floor(dom.width / spacing + 1e-6))) + 0.5) * spacing
        bed = np.stack([np.repeat(bed[:, 0], len(ys)), np.tile(ys, len(bed)), np.repeat(bed[:, 1], len(ys))], axis=1)
    parts.append((bed, CORRECTED))
    # off the lattice of the surface they sample, so their volumes come from the correction too
    parts += [(obstacle_samples(case, m, spacing, depths), CORRECTED) for m in mesh_solids(case)]
    pts = np.concatenate([p.reshape(-1, len(extents)) for p, _ in parts])
    scale = np.concatenate([np.full(len(p), c) for p, c in parts])
    if not three_d:
        pts = np.stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]], axis=1)
    # drop samples buried deeper than the layers (a wall under a raised bed, a block in the
    # bed): no fluid particle reaches them
    keep = fluid_region_distance(case, pts) > -len(depths) * spacing
    return pts[keep], scale[keep]


def fluid_region_distance(case, pts):
    """Signed distance (m) to the region water may occupy (inside the domain box, outside the
    bed and blocks), negative in solids; exact in solids near it, a bound deeper in."""
    dom = case.spec.domain
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    walls = [x, dom.length - x, z, dom.height - z]
    if dom.dimensions == 3:
        walls += [y, dom.width - y]
    return np.minimum(np.minimum.reduce(walls), solid_distance(case, x, y, z))


def flat_wall_density(kern: SphKernel, spacing, dimensions, device):
    """delta_0: sum_k W_bk of a sample in the first layer of a flat lattice wall (m^-d)."""
    n = np.arange(-4, 5) * spacing
    if dimensions == 2:
        lateral = np.stack([n, np.zeros_like(n)], axis=1)
    else:
        X, Y = np.meshgrid(n, n, indexing="ij")
        lateral = np.stack([X.ravel(), Y.ravel()], axis=1)
    offsets = []
    for dz in np.arange(len(layer_depths(dimensions))) * spacing:  # its own layer and those below
        offsets.append(np.column_stack([lateral[:, 0], lateral[:, 1] if dimensions == 3 else np.zeros(len(lateral)),
                                        np.full(len(lateral), dz)]))  # fmt: skip
    w, _ = kernel_values(kern, np.concatenate(offsets), device)
    return float(w.sum())


@wp.kernel
def corrected_volumes(
    x: wp.array(dtype=wp.vec3),
    grid: CellGrid,
    kern: SphKernel,
    fluid_volume: float,
    flat_density: float,
    volume: wp.array(dtype=float),
):
    """V_b = V0 delta_0 / delta_b (Akinci et al. 2012, Eq. 4, normalised) for the samples
    marked CORRECTED (volume 0 on entry); lattice samples keep their volume."""
    b = wp.tid()
    if volume[b] > 0.0:
        return
    xb = x[b]
    c = cell_of(grid, xb)
    delta = float(0.0)
    for row in range(search_rows(grid)):
        first, last = row_range(grid, c, row)
        for k in range(first, last):
            delta += kernel_w(xb - x[k], kern)
    volume[b] = fluid_volume * flat_density / delta


def make_boundary(points, scale, spacing, dimensions, kern, fluid_volume, grid, device):
    """Sort the samples ``points`` (from ``sample_solids``, with their volume ``scale``)
    into ``grid`` (a ``UniformGrid``) and give them their volumes.

    Returns:
        BoundarySamples on ``device``; ``grid.start`` then holds their cell ranges and
        ``grid.occupied`` the cells with samples around them.
    """
    pts = np.asarray(points, dtype=np.float32)
    n = len(pts)
    x_unsorted = wp.array(pts, dtype=wp.vec3, device=device)
    grid.sort(x_unsorted, n)
    order = grid.order.numpy()[:n]
    grid.bin(n)
    grid.mark_occupied_blocks()
    samples = BoundarySamples()
    samples.x = wp.array(pts[order], dtype=wp.vec3, device=device)
    samples.volume = wp.array((fluid_volume * np.asarray(scale)[order]).astype(np.float32), dtype=float, device=device)
    delta0 = flat_wall_density(kern, spacing, dimensions, device)
    wp.launch(corrected_volumes, dim=n, inputs=[samples.x, grid.grid, kern, fluid_volume, delta0, samples.volume],
              device=device)  # fmt: skip
    packed = np.column_stack([samples.x.numpy(), samples.volume.numpy()])
    samples.xv = wp.array(packed.reshape(-1, 4), dtype=wp.vec4, device=device)
    return samples
