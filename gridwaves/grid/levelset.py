"""The free surface as a level set phi at cell centres (negative in water), rebuilt from
the particles every step and redistanced.

1. Particle level set (Zhu and Bridson 2005): phi(x) = |x - xbar| - r, with xbar the
   kernel-weighted mean of the particle positions within R = 1.5 dx,
   k(s) = max(0, 1 - s^2)^3, s = |x - x_p| / R, and r the particle radius. The mean
   position does not count particles, so a cell holding PACKED or more times its share
   is water (phi at most -dx/2) however they lie in it: a cluster in a corner of a cell
   otherwise reads as a droplet, its cell as air, where the extrapolated velocity and
   no density correction let it gather more (measured: the 1 cm plunging breaker
   gathered 554 particles at one point of its bottom-left corner cell, which read
   phi = +0.28 dx; docs/grid_solver.md). It is built over the active tiles only.
2. Redistancing: cells next to a sign change keep their value; every other cell gets
   the distance through its same-sign neighbours by Jacobi iterations of the Godunov
   upwind solution of |grad phi| = 1 (as fast sweeping does, in parallel), out to a band
   of ``band`` cells; beyond it phi is clamped to +-band dx. The iterations run over the
   active tiles (tiles.py), flagged from the last step's level set (``flag_tiles``): the cells outside
   them were clamped then and, a tile away from the surface, are clamped again.
3. Solids are not air: the redistancing neither starts at a sign change against a closed
   cell (all its faces closed: inside a solid) nor passes distances through one, so a
   wall or a bed under the water is no surface (the particles' level set reads the inside
   of a block as air, and deep water next to it took distances from the block's face:
   the narrow band, which takes depth from phi, then read that water as its surface layer
   and lost it, 79 % of blocks_3d's water in 3 s). Each closed cell then takes the
   smallest phi of the open cells beside it, so a wall below the water reads wet and one
   above it dry (as Batty's variational free-surface solver has it, the walls are not
   mistaken for a free surface). A cut cell, partly open, is an open cell, made wet
   (phi at most -dx/2) within half a cell of the water: its few particles in the open part
   otherwise read it as air (left out of the redistancing, such cells left water without
   pressure and the coarse breakwater blew up; read as air, blocks_3d at full size lost
   0.6 % of its water with full particles and 1.3 % with the band, instead of 0.2 % and
   0.6 %).
"""

from __future__ import annotations

import warp as wp

from .layout import Grid, cell_key, sample
from .tiles import Tiling, tile_cell

wp.set_module_options({"enable_backward": False})

FAR = 1.0e6
PACKED = 2  # shares of particles that make a cell water whatever the mean position says


@wp.func
def mirror_index(c: int, n: int):
    if c < 0:
        return -c - 1
    if c >= n:
        return 2 * n - 1 - c
    return c


@wp.func
def mirror_coord(x: float, c: int, n: int, dx: float):
    if c < 0:
        return -x
    if c >= n:
        return 2.0 * float(n) * dx - x
    return x


@wp.kernel
def particle_level_set(
    g: Grid,
    t: Tiling,
    tile_list: wp.array(dtype=wp.int32),
    tile_count: wp.array(dtype=wp.int32),
    radius: float,
    per_cell: int,
    x: wp.array(dtype=wp.vec3),
    cell_start: wp.array(dtype=wp.int32),
    cell_end: wp.array(dtype=wp.int32),
    far: float,
    phi: wp.array3d(dtype=float),
):
    """Over the active tiles' cells: the others keep the last step's phi, clamped then to
    +-band (water deep below the surface, air far above it), which a step cannot change."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok:
        return
    xc = wp.vec3((float(i) + 0.5) * g.dx, (float(j) + 0.5) * g.dx, (float(k) + 0.5) * g.dx)
    support = 1.5 * g.dx
    jl = j - 1
    jh = j + 1
    if g.dim == 2:
        jl = 0
        jh = 0
        xc = wp.vec3(xc[0], 0.5 * g.dx, xc[2])
    sw = float(0.0)
    sx = wp.vec3(0.0)
    for ci in range(i - 1, i + 2):
        for cj in range(jl, jh + 1):
            for ck in range(k - 1, k + 2):
                # Beyond a tank wall, read the mirror image of the cells inside: without
                # it the mean position next to a wall leans inwards and the surface dips there.
                src = wp.vec3i(mirror_index(ci, g.nx), mirror_index(cj, g.ny), mirror_index(ck, g.nz))
                key = cell_key(g, src)
                for p in range(cell_start[key], cell_end[key]):
                    xp = wp.vec3(mirror_coord(x[p][0], ci, g.nx, g.dx), x[p][1], mirror_coord(x[p][2], ck, g.nz, g.dx))
                    if g.dim == 3:
                        xp = wp.vec3(xp[0], mirror_coord(x[p][1], cj, g.ny, g.dx), xp[2])
                    s = wp.length(xp - xc) / support
                    if s < 1.0:
                        q = 1.0 - s * s
                        wgt = q * q * q
                        sw += wgt
                        sx += wgt * xp
    value = far
    if sw > 0.0:
        value = wp.length(xc - sx / sw) - radius
    own = cell_key(g, wp.vec3i(i, j, k))
    if cell_end[own] - cell_start[own] >= PACKED * per_cell:
        value = wp.min(value, -0.5 * g.dx)
    phi[i, j, k] = value


@wp.func
def open_cell(closed: wp.array3d(dtype=wp.int8), i: int, j: int, k: int):
    return closed[i, j, k] == wp.int8(0)


@wp.func
def is_interface(g: Grid, phi: wp.array3d(dtype=float), closed: wp.array3d(dtype=wp.int8), i: int, j: int, k: int):
    """An open cell with an open neighbour of the other sign."""
    if not open_cell(closed, i, j, k):
        return False
    s = phi[i, j, k] < 0.0
    if i > 0 and (phi[i - 1, j, k] < 0.0) != s and open_cell(closed, i - 1, j, k):
        return True
    if i < g.nx - 1 and (phi[i + 1, j, k] < 0.0) != s and open_cell(closed, i + 1, j, k):
        return True
    if k > 0 and (phi[i, j, k - 1] < 0.0) != s and open_cell(closed, i, j, k - 1):
        return True
    if k < g.nz - 1 and (phi[i, j, k + 1] < 0.0) != s and open_cell(closed, i, j, k + 1):
        return True
    if g.dim == 3:
        if j > 0 and (phi[i, j - 1, k] < 0.0) != s and open_cell(closed, i, j - 1, k):
            return True
        if j < g.ny - 1 and (phi[i, j + 1, k] < 0.0) != s and open_cell(closed, i, j + 1, k):
            return True
    return False


@wp.func
def crossing_fraction(p: float, q: float, q_open: bool):
    """Where, as a fraction of the cell spacing, phi changes sign between values p and q
    (1: no change, or q's cell is closed)."""
    if (p < 0.0) == (q < 0.0) or not q_open:
        return 1.0
    return wp.clamp(p / (p - q), 1.0e-3, 1.0)


@wp.kernel
def mark_interface(g: Grid, phi: wp.array3d(dtype=float), closed: wp.array3d(dtype=wp.int8), far: float,
                   fixed: wp.array3d(dtype=wp.int8), dist: wp.array3d(dtype=float)):  # fmt: skip
    """Start of redistancing. Next to the surface the distance comes from where phi changes
    sign towards each neighbour, d = dx / sqrt(sum over axes of 1 / theta_axis^2): the
    particle level set's own values there understate distances (|grad phi| near 0.65
    across a flat surface), while its zero crossings sit where the water ends."""
    i, j, k = wp.tid()
    fixed[i, j, k] = wp.int8(0)
    dist[i, j, k] = far
    if not is_interface(g, phi, closed, i, j, k):
        return
    p = phi[i, j, k]
    inv = float(0.0)
    tx = float(1.0)
    ty = float(1.0)
    tz = float(1.0)
    if i > 0:
        tx = wp.min(tx, crossing_fraction(p, phi[i - 1, j, k], open_cell(closed, i - 1, j, k)))
    if i < g.nx - 1:
        tx = wp.min(tx, crossing_fraction(p, phi[i + 1, j, k], open_cell(closed, i + 1, j, k)))
    if k > 0:
        tz = wp.min(tz, crossing_fraction(p, phi[i, j, k - 1], open_cell(closed, i, j, k - 1)))
    if k < g.nz - 1:
        tz = wp.min(tz, crossing_fraction(p, phi[i, j, k + 1], open_cell(closed, i, j, k + 1)))
    if g.dim == 3:
        if j > 0:
            ty = wp.min(ty, crossing_fraction(p, phi[i, j - 1, k], open_cell(closed, i, j - 1, k)))
        if j < g.ny - 1:
            ty = wp.min(ty, crossing_fraction(p, phi[i, j + 1, k], open_cell(closed, i, j + 1, k)))
    for t in range(3):
        th = wp.where(t == 0, tx, wp.where(t == 1, ty, tz))
        if th < 1.0:
            inv += 1.0 / (th * th)
    fixed[i, j, k] = wp.int8(1)
    dist[i, j, k] = g.dx / wp.sqrt(inv)


@wp.func
def same_sign_min(g: Grid, phi: wp.array3d(dtype=float), dist: wp.array3d(dtype=float), s: bool,
                  i: int, j: int, k: int, far: float):  # fmt: skip
    """Smallest distance of a same-sign neighbour on each axis (far where there is none)."""
    a = far
    b = far
    c = far
    if i > 0 and (phi[i - 1, j, k] < 0.0) == s:
        a = wp.min(a, dist[i - 1, j, k])
    if i < g.nx - 1 and (phi[i + 1, j, k] < 0.0) == s:
        a = wp.min(a, dist[i + 1, j, k])
    if k > 0 and (phi[i, j, k - 1] < 0.0) == s:
        c = wp.min(c, dist[i, j, k - 1])
    if k < g.nz - 1 and (phi[i, j, k + 1] < 0.0) == s:
        c = wp.min(c, dist[i, j, k + 1])
    if g.dim == 3:
        if j > 0 and (phi[i, j - 1, k] < 0.0) == s:
            b = wp.min(b, dist[i, j - 1, k])
        if j < g.ny - 1 and (phi[i, j + 1, k] < 0.0) == s:
            b = wp.min(b, dist[i, j + 1, k])
    return wp.vec3(a, b, c)


@wp.func
def eikonal_update(n: wp.vec3, h: float, dim: int, far: float):
    """Godunov upwind solution of |grad d| = 1 from the per-axis neighbour minima n."""
    a = n[0]
    b = n[2]
    c = n[1]
    if dim == 2:
        c = far
    # sort a <= b <= c
    if a > b:
        t = a
        a = b
        b = t
    if b > c:
        t = b
        b = c
        c = t
    if a > b:
        t = a
        a = b
        b = t
    if a >= far:
        return far
    d = a + h
    if d > b:
        d = 0.5 * (a + b + wp.sqrt(wp.max(2.0 * h * h - (a - b) * (a - b), 0.0)))
        if d > c:
            s = a + b + c
            q = s * s - 3.0 * (a * a + b * b + c * c - h * h)
            d = (s + wp.sqrt(wp.max(q, 0.0))) / 3.0
    return d


@wp.kernel
def redistance_sweep(g: Grid, t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32),
                     phi: wp.array3d(dtype=float), closed: wp.array3d(dtype=wp.int8), fixed: wp.array3d(dtype=wp.int8),
                     src: wp.array3d(dtype=float), dst: wp.array3d(dtype=float), far: float):  # fmt: skip
    """One Jacobi sweep over the active tiles' open cells; the others, and the closed cells,
    stay ``far`` in both buffers (so no distance passes through a solid)."""
    ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    if not ok or not open_cell(closed, i, j, k):
        return
    if fixed[i, j, k] == wp.int8(1):
        dst[i, j, k] = src[i, j, k]
        return
    s = phi[i, j, k] < 0.0
    n = same_sign_min(g, phi, src, s, i, j, k, far)
    dst[i, j, k] = wp.min(src[i, j, k], eikonal_update(n, g.dx, g.dim, far))


@wp.kernel
def finish_redistance(g: Grid, band: float, dist: wp.array3d(dtype=float), phi: wp.array3d(dtype=float)):
    i, j, k = wp.tid()
    d = wp.min(dist[i, j, k], band)
    if phi[i, j, k] < 0.0:
        phi[i, j, k] = -d
    else:
        phi[i, j, k] = d


@wp.kernel
def extend_into_solids(g: Grid, closed: wp.array3d(dtype=wp.int8), solid: wp.array3d(dtype=wp.int8),
                       phi: wp.array3d(dtype=float)):  # fmt: skip
    """A closed cell takes the smallest phi of the open cells beside it (none: it keeps its
    own); a cut cell (centre in a solid, some face open) within half a cell of the water is
    wet (phi at most -dx/2): its few particles in the open part otherwise read it as air."""
    i, j, k = wp.tid()
    if open_cell(closed, i, j, k):
        if solid[i, j, k] == wp.int8(1) and phi[i, j, k] < 0.5 * g.dx:
            phi[i, j, k] = wp.min(phi[i, j, k], -0.5 * g.dx)
        return
    v = float(FAR)
    if i > 0 and open_cell(closed, i - 1, j, k):
        v = wp.min(v, phi[i - 1, j, k])
    if i < g.nx - 1 and open_cell(closed, i + 1, j, k):
        v = wp.min(v, phi[i + 1, j, k])
    if k > 0 and open_cell(closed, i, j, k - 1):
        v = wp.min(v, phi[i, j, k - 1])
    if k < g.nz - 1 and open_cell(closed, i, j, k + 1):
        v = wp.min(v, phi[i, j, k + 1])
    if g.dim == 3:
        if j > 0 and open_cell(closed, i, j - 1, k):
            v = wp.min(v, phi[i, j - 1, k])
        if j < g.ny - 1 and open_cell(closed, i, j + 1, k):
            v = wp.min(v, phi[i, j + 1, k])
    if v < FAR:
        phi[i, j, k] = v


class LevelSet:
    """The level set and its scratch arrays."""

    def __init__(self, grid: Grid, band_cells, device, tiles, closed, solid):
        shape = (grid.nx, grid.ny, grid.nz)
        self.grid = grid
        self.tiles = tiles
        self.closed = closed  # 1 in the cells whose faces are all closed (inside a solid)
        self.solid = solid  # 1 in the cells whose centre lies inside a solid
        self.device = device
        self.band_cells = band_cells
        self.phi = wp.zeros(shape, dtype=float, device=device)
        self._fixed = wp.zeros(shape, dtype=wp.int8, device=device)
        self._d0 = wp.zeros(shape, dtype=float, device=device)
        self._d1 = wp.zeros(shape, dtype=float, device=device)

    def flag_tiles(self):
        """Flag the active tiles from the level set as it is (the last step's): the cells
        within the redistancing band, where |phi| is below its clamp, and a tile around."""
        self.tiles.update(self.phi, self.band_cells * self.grid.dx)

    def build(self, particles, radius, per_cell, merge=None):
        """Rebuild phi from the particles (``per_cell`` of them fill a cell); ``merge(phi)``
        may then replace parts of it (narrow band)."""
        g = self.grid
        shape = self.phi.shape
        t = self.tiles
        wp.launch(particle_level_set, dim=t.cells(),
                  inputs=[g, t.tiling, t.list, t.count, radius, int(per_cell), particles.x, particles.cell_start,
                          particles.cell_end, FAR, self.phi], device=self.device)  # fmt: skip
        if merge is not None:
            merge(self.phi)
        self.redistance()
        wp.launch(extend_into_solids, dim=shape, inputs=[g, self.closed, self.solid, self.phi], device=self.device)

    def redistance(self):
        g = self.grid
        shape = self.phi.shape
        t = self.tiles
        wp.launch(mark_interface, dim=shape, inputs=[g, self.phi, self.closed, FAR, self._fixed, self._d0],
                  device=self.device)  # fmt: skip
        self._d1.fill_(FAR)
        src, dst = self._d0, self._d1
        for _ in range(self.band_cells):
            wp.launch(redistance_sweep, dim=t.cells(),
                      inputs=[g, t.tiling, t.list, t.count, self.phi, self.closed, self._fixed, src, dst, FAR],
                      device=self.device)  # fmt: skip
            src, dst = dst, src
        wp.launch(finish_redistance, dim=shape, inputs=[g, self.band_cells * g.dx, src, self.phi],
                  device=self.device)  # fmt: skip
