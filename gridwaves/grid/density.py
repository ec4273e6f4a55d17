"""Particle density correction: keeps FLIP particles from packing together.

The pressure projection makes the grid velocity divergence-free, but FLIP particles
carry noise the grid does not see, and under strong forcing they drift together
(measured: the 2D plunging breaker at 5 cells per depth lost 38% of its level-set
volume in 30 s with its particles sinking, where PIC lost 1.2%). As in implicit
density projection (Kugelstadt et al. 2019, "Implicit density projection for volume
conserving liquids"), the particles' density on the grid rho (1 where a cell holds
its 2^dim particles) drives a second Poisson solve with the pressure system's own
matrix,

    A q = dx^2 (rho - 1),      d = -grad q,      x_p += d(x_p),

with rho - E in place of rho - 1 next to the surface, E the density the splatting kernel
gives a uniformly filled water region at the level set's distance from the surface:
a displacement that spreads packed particles apart and fills thinned regions (the free
surface, q = 0, may move; closed faces do not), relaxed by RELAXATION per step, for
errors beyond TOLERATED, and at most MAX_SHIFT cells per face: a dense cluster is spread
over several corrections instead of throwing its neighbours through a wall in one.

The sum of the right-hand side is the volume the correction pushes out through the free
surface (in cells, over RELAXATION). In narrow-band mode, where the particles fill only
a band, that sum is set to the water's drift from its target instead (``anchor_rhs``).
"""

from __future__ import annotations

import warp as wp

from .. import reduce
from .boundaries import push_out_of_solids
from .layout import Grid, sample, sample_velocity
from .levelset import mirror_index
from .tiles import Tiling, tile_cell

wp.set_module_options({"enable_backward": False})

RELAXATION = 0.5
TOLERATED = 0.1  # density errors up to this are left alone
MAX_SHIFT = 0.5  # cells a face may move particles per correction: none crosses a wall
MAX_ANCHOR = TOLERATED  # largest density the volume anchor adds to a cell per correction


@wp.kernel
def splat_density(g: Grid, per_cell: float, x: wp.array(dtype=wp.vec3), density: wp.array3d(dtype=float)):
    """Trilinear weights of each particle at the cell centres around it, over particles per cell."""
    p = wp.tid()
    q = x[p] * g.inv_dx - wp.vec3(0.5)
    i0 = int(wp.floor(q[0]))
    j0 = int(wp.floor(q[1]))
    k0 = int(wp.floor(q[2]))
    fx = q[0] - float(i0)
    fy = q[1] - float(j0)
    fz = q[2] - float(k0)
    nj = 2
    if g.dim == 2:
        nj = 1
        j0 = 0
        fy = 0.0
    for a in range(2):
        i = i0 + a
        wx = wp.where(a == 0, 1.0 - fx, fx)
        for b in range(nj):
            j = j0 + b
            wy = wp.where(b == 0, 1.0 - fy, fy)
            for c in range(2):
                k = k0 + c
                wz = wp.where(c == 0, 1.0 - fz, fz)
                # beyond a tank wall the weight goes to the mirror cell inside, as if the
                # wall reflected the particles: a full cell by a wall then reads 1
                wp.atomic_add(density, mirror_index(i, g.nx), mirror_index(j, g.ny), mirror_index(k, g.nz),
                              wx * wy * wz / per_cell)  # fmt: skip


@wp.func
def expected_density(s: float):
    """What the splatting kernel gives at a cell centre s cells below a flat free surface
    (the integral of the tent over the water): 1 deep down, 7/8 with the surface on the
    cell's top face, 1/2 at its centre, 0 a cell above."""
    if s <= -1.0:
        return 0.0
    if s < 0.0:
        return 0.5 * (1.0 + s) * (1.0 + s)
    if s < 1.0:
        return 1.0 - 0.5 * (1.0 - s) * (1.0 - s)
    return 1.0


@wp.func
def touches_solid(g: Grid, wu: wp.array3d(dtype=float), wv: wp.array3d(dtype=float), ww: wp.array3d(dtype=float),
                  i: int, j: int, k: int):  # fmt: skip
    """A face of the cell is closed, wholly or in part, by the bed or a block (not a tank wall)."""
    t = False
    if (i > 0 and wu[i, j, k] < 1.0) or (i < g.nx - 1 and wu[i + 1, j, k] < 1.0):
        t = True
    if (k > 0 and ww[i, j, k] < 1.0) or (k < g.nz - 1 and ww[i, j, k + 1] < 1.0):
        t = True
    if g.dim == 3:
        if (j > 0 and wv[i, j, k] < 1.0) or (j < g.ny - 1 and wv[i, j + 1, k] < 1.0):
            t = True
    return t


@wp.func
def corrected(active: wp.array3d(dtype=wp.int8), phi: wp.array3d(dtype=float), deepest: float, i: int, j: int, k: int):
    """The cells whose density the correction reads: water above ``deepest`` (below the
    narrow band's floor the water has no particles by design)."""
    return active[i, j, k] == wp.int8(1) and phi[i, j, k] > -deepest


@wp.kernel
def band_unknowns(phi: wp.array3d(dtype=float), floor: float, active: wp.array3d(dtype=wp.int8),
                  out: wp.array3d(dtype=wp.int8)):  # fmt: skip
    """The correction's unknowns in narrow-band mode: the water cells above the band's floor.
    The cells below are closed to it, as a wall is (the pressure system gives an inactive
    water neighbour no coupling), so the correction moves particles within the band and
    its surface, and takes none from the floor, where the band would refill them."""
    i, j, k = wp.tid()
    out[i, j, k] = wp.where(active[i, j, k] == wp.int8(1) and phi[i, j, k] > -floor, wp.int8(1), wp.int8(0))


@wp.kernel
def water_fraction(g: Grid, t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
                   phi: wp.array3d(dtype=float), nodes: wp.array3d(dtype=float),
                   out: wp.array3d(dtype=float)):  # fmt: skip
    """The water volume's integrand in cells: clamp(1/2 - phi/dx, 0, 1), 0 in solids (as
    the solver's diagnostics count it). Over the wet tiles; the caller zeroes ``out``."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok:
        return
    xc = wp.vec3((float(i) + 0.5) * g.dx, (float(j) + 0.5) * g.dx, (float(k) + 0.5) * g.dx)
    if g.dim == 2:
        xc = wp.vec3(xc[0], 0.5 * g.dx, xc[2])
    f = wp.clamp(0.5 - phi[i, j, k] * g.inv_dx, 0.0, 1.0)
    out[i, j, k] = wp.where(sample(nodes, g, 4, xc) < 0.0, 0.0, f)


@wp.kernel
def corrected_cells(t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
                    active: wp.array3d(dtype=wp.int8), phi: wp.array3d(dtype=float), deepest: float,
                    out: wp.array3d(dtype=float)):  # fmt: skip
    """1 in the cells the correction reads (all water: in the wet tiles); the caller zeroes ``out``."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok:
        return
    out[i, j, k] = wp.where(corrected(active, phi, deepest, i, j, k), 1.0, 0.0)


@wp.kernel
def compression_rhs(g: Grid, t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
                    relaxation: float, deepest: float, active: wp.array3d(dtype=wp.int8),
                    phi: wp.array3d(dtype=float),
                    wu: wp.array3d(dtype=float), wv: wp.array3d(dtype=float), ww: wp.array3d(dtype=float),
                    density: wp.array3d(dtype=float), b: wp.array3d(dtype=float)):  # fmt: skip
    """b = relaxation dx^2 (rho - E), over the wet tiles only: b is 0 in every other cell,
    as none of them holds water."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok:
        return
    e = float(0.0)
    if corrected(active, phi, deepest, i, j, k):
        e = density[i, j, k] - expected_density(-phi[i, j, k] * g.inv_dx)
        if touches_solid(g, wu, wv, ww, i, j, k):
            e = wp.max(e, 0.0)  # the kernel reaches into the solid, where no particle can be
        # leave the seeding's jitter alone (a few percent per cell): stirring it up would
        # set still water moving
        e = wp.sign(e) * wp.max(wp.abs(e) - TOLERATED, 0.0)
    b[i, j, k] = relaxation * g.dx * g.dx * e


@wp.kernel
def anchor_rhs(g: Grid, t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
               relaxation: float, deepest: float, active: wp.array3d(dtype=wp.int8), phi: wp.array3d(dtype=float),
               anchor: wp.array(dtype=wp.float64), excess: wp.array(dtype=wp.float64),
               b: wp.array3d(dtype=float)):  # fmt: skip
    """Make b sum to the volume's drift: ``anchor`` = [target volume, volume, cells read], in
    cells, and ``excess`` the sum of b. Each cell read takes a share of the drift,
    (target - volume) / cells (at most MAX_ANCHOR), less its share of the density terms'
    sum, so the correction pushes the drift through the surface and moves no other water
    in or out (nothing where no cell is counted)."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok or anchor[2] <= wp.float64(0.0):
        return
    if corrected(active, phi, deepest, i, j, k):
        drift = wp.clamp(float((anchor[0] - anchor[1]) / anchor[2]), -MAX_ANCHOR, MAX_ANCHOR)
        b[i, j, k] += relaxation * g.dx * g.dx * drift - float(excess[0] / anchor[2])


@wp.kernel
def limit_shift(g: Grid, t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
                shift: wp.array3d(dtype=float)):  # fmt: skip
    """Clamp a face's displacement to MAX_SHIFT cells. Interpolated between a closed face
    (0) and this one, no particle then moves more than half its distance to a wall. The
    low faces of the wet tiles' cells: the gradient of q is 0 on every other face (it is
    set only next to water, and never on the box's high walls)."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok:
        return
    limit = MAX_SHIFT * g.dx
    shift[i, j, k] = wp.clamp(shift[i, j, k], -limit, limit)


@wp.kernel
def displace_particles(g: Grid, du: wp.array3d(dtype=float), dv: wp.array3d(dtype=float),
                       dw: wp.array3d(dtype=float), nodes: wp.array3d(dtype=float), lo: wp.vec3, hi: wp.vec3,
                       x: wp.array(dtype=wp.vec3)):  # fmt: skip
    p = wp.tid()
    x[p] = push_out_of_solids(g, nodes, x[p] + sample_velocity(du, dv, dw, g, x[p]), lo, hi)


NO_FLOOR = 1.0e30  # full-particle mode: the correction reads the whole water column


class DensityCorrection:
    """The density correction's arrays: the particles' density and the displacement
    potential q (carried: it warm-starts the next correction's solve); in narrow-band mode
    also its own unknowns, the water above the band's floor.

    The driver runs it as: ``splat``; in narrow-band mode ``close_at_floor`` and a matrix
    built over those unknowns; ``right_hand_side``; a solve for ``q``; the gradient of q on
    the faces, ``limit``; ``displace_particles``. The cell passes run over the wet tiles only
(tiles.py); the splat and the displacement run over the particles, which are in the water."""

    def __init__(self, grid: Grid, per_cell, device, tiles, band=False):
        shape = (grid.nx, grid.ny, grid.nz)
        self.grid = grid
        self.device = device
        self.tiles = tiles
        self.per_cell = float(per_cell)
        self.density = wp.zeros(shape, dtype=float, device=device)
        self.q = wp.zeros(shape, dtype=float, device=device)
        self.unknowns = wp.zeros(shape, dtype=wp.int8, device=device) if band else None
        self.excess = wp.zeros(1, dtype=wp.float64, device=device)  # the sum of b before the anchor

    def splat(self, particles):
        self.density.zero_()
        wp.launch(splat_density, dim=particles.count, inputs=[self.grid, self.per_cell, particles.x, self.density],
                  device=self.device)  # fmt: skip

    def close_at_floor(self, phi, floor, active):
        """The unknowns in narrow-band mode: ``active`` cells above the band's floor."""
        wp.launch(band_unknowns, dim=phi.shape, inputs=[phi, floor, active, self.unknowns], device=self.device)
        return self.unknowns

    def right_hand_side(self, phi, unknowns, weights, deepest, anchor, b):
        """b from the density; in narrow-band mode (``anchor``: the band's volume sums) made
        to sum to the volume's drift."""
        t = self.tiles
        b.zero_()  # the cells outside the wet tiles: air, b = 0
        tiled = [self.grid, t.tiling, t.wet_list, t.wet_count, RELAXATION, deepest, unknowns, phi]
        wp.launch(compression_rhs, dim=t.cells(), inputs=[*tiled, *weights, self.density, b], device=self.device)
        if anchor is None:
            return
        self.excess.zero_()
        reduce.total(b.flatten(), self.excess)
        wp.launch(anchor_rhs, dim=t.cells(), inputs=[*tiled, anchor, self.excess, b], device=self.device)

    def limit(self, shift):
        """``limit_shift`` on one component's faces."""
        t = self.tiles
        wp.launch(limit_shift, dim=t.cells(), inputs=[self.grid, t.tiling, t.wet_list, t.wet_count, shift],
                  device=self.device)  # fmt: skip
