"""Boundary particles for the solids: the domain box, the bed and the static blocks.

Interaction (Akinci et al. 2012, "Versatile rigid-fluid coupling for incompressible
SPH", ACM TOG 31(4)): a boundary sample b adds Psi_b = rho0 V_b to the density of the
fluid near it, rho_i = sum_j m_j W_ij + sum_b rho0 V_b W_ib, and takes part in the
pressure force with the fluid particle's own pressure (pressure mirroring). Samples
are static; every solid of a case is.

Sampling: two layers, at depths s/2 and 3s/2 below each solid surface (s the particle
spacing), which fill the kernel support R = 2s of a fluid particle touching the wall:

- the domain box [0, L] x [0, W] x [0, H] (closed on every side) is wrapped in the fluid
  lattice continued through the walls, so that its flat faces continue the fluid's own
  lattice exactly;
- a block is sampled on its own lattice, stretched to fit its faces exactly;
- the bed polyline z_b(x) (uniform across y) is sampled along each segment's inward
  normal at arc-length spacing about s, with arcs around the vertices where the solid is
  convex, and only where the bed rises above the domain floor.

Volume correction: where samples of different surfaces meet (corners, a block on the
bed, polyline vertices) the sampling is irregular. Akinci's volume V_b = 1 / delta_b,
delta_b = sum_k W_bk over the boundary samples k, makes a sample's volume inversely
proportional to the local sampling density. gridwaves scales it so that a sample in a
flat two-layer wall gets exactly the fluid particle volume V0:

    V_b = V0 * delta_0 / delta_b,

delta_0 being delta_b of that flat wall. A fluid lattice touching a flat wall then has
exactly the rest density (raw Akinci volumes give +3 to +5 % there, one surface layer
+55 %); at the corners of a box the first fluid particle sits within -0.9 % (concave)
to +2.2 % (convex) of it (docs/sph_solver.md).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..geometry import bed_distance
from .kernels import SphKernel, kernel_values, kernel_w
from .neighbours import CellGrid, cell_of, row_range, search_rows

wp.set_module_options({"enable_backward": False})

LAYERS = (0.5, 1.5)  # sample depths below the surface, in spacings


@wp.struct
class BoundarySamples:
    """Static boundary samples, sorted by cell."""

    x: wp.array(dtype=wp.vec3)  # positions (m)
    volume: wp.array(dtype=float)  # V_b (m^d)


def _axis_sets(extents, spacing):
    """Per axis: the fluid lattice inside [0, extent] and the two wall layers on each side."""
    sets = []
    for extent in extents:
        n = int(math.floor(extent / spacing + 1e-6))
        inside = (np.arange(n) + 0.5) * spacing
        below = -np.array(LAYERS[::-1]) * spacing
        above = extent + np.array(LAYERS) * spacing
        sets.append((inside, np.concatenate([below, above])))
    return sets


def domain_samples(extents, spacing):
    """Samples wrapping the box [0, e_0] x ... (one extent per axis), as (n, len(extents)).

    Each outside point is produced once: by the first axis along which it lies outside
    the box (earlier axes inside, later axes anywhere)."""
    sets = _axis_sets(extents, spacing)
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


def block_samples(box, spacing):
    """Two layers inside an axis-aligned box, on a lattice stretched to fit its faces."""
    axes, depth = [], []
    for lo, hi in zip(box.min, box.max):
        n = max(1, round((hi - lo) / spacing))
        i = np.arange(n)
        axes.append(lo + (i + 0.5) * (hi - lo) / n)
        depth.append(np.minimum(i, n - 1 - i))  # layer index from the nearest face
    grids = np.meshgrid(*axes, indexing="ij")
    layer = np.minimum.reduce(np.meshgrid(*depth, indexing="ij"))
    keep = layer < len(LAYERS)
    return np.stack([g[keep] for g in grids], axis=1)


def bed_samples(case, spacing):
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
        for depth in LAYERS:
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
        for depth in LAYERS:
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


def sample_solids(case, spacing):
    """Every boundary sample of the case as an (n, 3) array (y = 0 in 2D)."""
    dom = case.spec.domain
    if dom.dimensions == 2:
        xz = [domain_samples((dom.length, dom.height), spacing), bed_samples(case, spacing)]
        xz += [block_samples(box, spacing) for box in case.spec.block]
        xz = np.concatenate(xz)
        return np.stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]], axis=1)
    parts = [domain_samples((dom.length, dom.width, dom.height), spacing)]
    parts += [block_samples(box, spacing) for box in case.spec.block]
    bed = bed_samples(case, spacing)
    if len(bed):
        ys = (np.arange(int(math.floor(dom.width / spacing + 1e-6))) + 0.5) * spacing
        X = np.repeat(bed[:, 0], len(ys))
        Z = np.repeat(bed[:, 1], len(ys))
        Y = np.tile(ys, len(bed))
        parts.append(np.stack([X, Y, Z], axis=1))
    return np.concatenate(parts)


def flat_wall_density(kern: SphKernel, spacing, dimensions, device):
    """delta_0: sum_k W_bk of a sample in a flat two-layer wall on the lattice (m^-d)."""
    n = np.arange(-3, 4) * spacing
    if dimensions == 2:
        lateral = np.stack([n, np.zeros_like(n)], axis=1)
    else:
        X, Y = np.meshgrid(n, n, indexing="ij")
        lateral = np.stack([X.ravel(), Y.ravel()], axis=1)
    offsets = []
    for dz in (0.0, spacing):  # its own layer and the other one
        offsets.append(np.column_stack([lateral[:, 0], lateral[:, 1] if dimensions == 3 else np.zeros(len(lateral)),
                                        np.full(len(lateral), dz)]))  # fmt: skip
    w, _ = kernel_values(kern, np.concatenate(offsets), device)
    return float(w.sum())


@wp.kernel
def corrected_volumes(
    x: wp.array(dtype=wp.vec3), grid: CellGrid, kern: SphKernel, flat_volume: float, volume: wp.array(dtype=float)
):
    """V_b = V0 delta_0 / delta_b, with ``flat_volume`` = V0 delta_0 (Akinci et al. 2012, Eq. 4, normalised)."""
    b = wp.tid()
    xb = x[b]
    c = cell_of(grid, xb)
    delta = float(0.0)
    for row in range(search_rows(grid)):
        first, last = row_range(grid, c, row)
        for k in range(first, last):
            delta += kernel_w(xb - x[k], kern)
    volume[b] = flat_volume / delta


def make_boundary(case, spacing, kern, fluid_volume, grid, device):
    """Sample the case's solids, sort the samples into ``grid`` (a ``UniformGrid``) and
    give them corrected volumes.

    Returns:
        BoundarySamples on ``device``; ``grid.start`` then holds their cell ranges.
    """
    pts = sample_solids(case, spacing).astype(np.float32)
    n = len(pts)
    x_unsorted = wp.array(pts, dtype=wp.vec3, device=device)
    grid.sort(x_unsorted, n)
    order = grid.order.numpy()[:n]
    grid.bin(n)
    samples = BoundarySamples()
    samples.x = wp.array(pts[order], dtype=wp.vec3, device=device)
    samples.volume = wp.zeros(n, dtype=float, device=device)
    delta0 = flat_wall_density(kern, spacing, case.spec.domain.dimensions, device)
    wp.launch(corrected_volumes, dim=n, inputs=[samples.x, grid.grid, kern, fluid_volume * delta0, samples.volume],
              device=device)  # fmt: skip
    return samples
