"""Active tiles: the bricks of TILE^3 cells (TILE^2 x 1 in 2D) near the free surface, on the device.

A step's level set, extrapolation and density correction change nothing in the air far
above the water and little deep below the surface. ``ActiveTiles.update`` flags, from the
level set, every tile holding a cell within the redistancing band (|phi| below the clamp
that redistancing puts on far cells) and the tiles next to those (the surface moves under
a cell per step, a tile is TILE cells), then lists the flagged tiles at the front of
``list`` and their number in ``count``, all on the device: nothing is read back, so the
same launches are recorded into graphs (an atomic counter, no scan, for the same reason).
It flags and lists in the same way the wet tiles (``wet_flags``, ``wet_list``, ``wet_count``):
those holding a cell with phi below the same bound, and their neighbours, i.e. the water
and the near-surface tiles above it; the density correction and the output sums need
every water cell, deep ones included, and nothing in the air above.

A kernel over the active cells is launched over every cell of the box (``cells()``), and
each thread takes the cell ``tile_cell`` gives it: the first ``count * TILE^3`` threads
cover the active tiles and the rest return at once. The launch is the same size every
step (graphs replay it), and on a GPU a thread that returns at once costs a few cycles
where one that reads its neighbours costs their memory traffic. The CPU runs the same code.

Interface for other phases (the wet tiles in the same way, with ``wet_list``, ``wet_count``):
    tiles.update(phi, near)            once per step, at its start
    wp.launch(k, dim=tiles.cells(), inputs=[tiles.tiling, tiles.list, tiles.count, ...])
    inside k:  ok, i, j, k = tile_cell(t, tile_list, tile_count, wp.tid())
    tiles.flags[tile_index(t, i, j, k)]  whether the tile of a cell is active

``flag_reached`` flags the tiles that particles reach (``reached``): the gather from the
particles to the faces skips the others, whose faces it sets as empty without reading a
cell's particle range 27 times.
"""

from __future__ import annotations

import warp as wp

from .layout import Grid, cell_key

wp.set_module_options({"enable_backward": False})

TILE = 8


@wp.struct
class Tiling:
    """Tiles per axis and the edge of a tile in cells along each axis (1 along y in 2D)."""

    tx: int
    ty: int
    tz: int
    ey: int
    nx: int
    ny: int
    nz: int


def make_tiling(grid: Grid) -> Tiling:
    t = Tiling()
    t.ey = TILE if grid.dim == 3 else 1
    t.tx = (grid.nx + TILE - 1) // TILE
    t.ty = (grid.ny + t.ey - 1) // t.ey
    t.tz = (grid.nz + TILE - 1) // TILE
    t.nx, t.ny, t.nz = grid.nx, grid.ny, grid.nz
    return t


@wp.func
def tile_index(t: Tiling, i: int, j: int, k: int):
    """The tile holding cell (i, j, k); a face takes the tile of the cell on its high side,
    clamped into the box."""
    a = wp.min(i, t.nx - 1) // TILE
    b = wp.min(j, t.ny - 1) // t.ey
    c = wp.min(k, t.nz - 1) // TILE
    return (a * t.ty + b) * t.tz + c


@wp.func
def cell_of_tile(t: Tiling, a: int, b: int, c: int, n: int):
    """(in the box, i, j, k) of the n-th of the TILE * ey * TILE cells of tile (a, b, c)."""
    i = a * TILE + n // (t.ey * TILE)
    j = b * t.ey + (n // TILE) % t.ey
    k = c * TILE + n % TILE
    return (i < t.nx and j < t.ny and k < t.nz), i, j, k


@wp.func
def tile_cell(t: Tiling, tile_list: wp.array(dtype=wp.int32), tile_count: wp.array(dtype=wp.int32), tid: int):
    """(in the box, i, j, k) of thread ``tid`` of a launch over ``cells()``: the threads past
    the active tiles' cells, and those of a tile's cells beyond the box, get False."""
    per = TILE * t.ey * TILE
    n = tid // per
    if n >= tile_count[0]:
        return False, 0, 0, 0
    tile = tile_list[n]
    return cell_of_tile(t, tile // (t.tz * t.ty), (tile // t.tz) % t.ty, tile % t.tz, tid - n * per)


@wp.kernel
def flag_tiles(g: Grid, t: Tiling, phi: wp.array3d(dtype=float), near: float, flags: wp.array(dtype=wp.int32),
               wet: wp.array(dtype=wp.int32)):  # fmt: skip
    """1 in ``flags`` for a tile holding a cell with |phi| < near, in ``wet`` for one with phi < near."""
    a, b, c = wp.tid()
    hit = int(0)
    low = int(0)
    for n in range(TILE * t.ey * TILE):
        ok, i, j, k = cell_of_tile(t, a, b, c, n)
        if ok:
            if wp.abs(phi[i, j, k]) < near:
                hit = 1
            if phi[i, j, k] < near:
                low = 1
    flags[(a * t.ty + b) * t.tz + c] = hit
    wet[(a * t.ty + b) * t.tz + c] = low


@wp.kernel
def occupied_tiles(g: Grid, t: Tiling, cell_start: wp.array(dtype=wp.int32), cell_end: wp.array(dtype=wp.int32),
                   flags: wp.array(dtype=wp.int32)):  # fmt: skip
    """1 for a tile holding a particle (by the particles' cell ranges)."""
    a, b, c = wp.tid()
    hit = int(0)
    for n in range(TILE * t.ey * TILE):
        ok, i, j, k = cell_of_tile(t, a, b, c, n)
        if ok:
            key = cell_key(g, wp.vec3i(i, j, k))
            if cell_end[key] > cell_start[key]:
                hit = 1
    flags[(a * t.ty + b) * t.tz + c] = hit


@wp.kernel
def dilate_tiles(t: Tiling, flags: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.int32)):
    a, b, c = wp.tid()
    hit = int(0)
    for da in range(-1, 2):
        for db in range(-1, 2):
            for dc in range(-1, 2):
                x = a + da
                y = b + db
                z = c + dc
                if x >= 0 and x < t.tx and y >= 0 and y < t.ty and z >= 0 and z < t.tz:
                    if flags[(x * t.ty + y) * t.tz + z] == 1:
                        hit = 1
    out[(a * t.ty + b) * t.tz + c] = hit


@wp.kernel
def list_tiles(flags: wp.array(dtype=wp.int32), tile_list: wp.array(dtype=wp.int32),
               tile_count: wp.array(dtype=wp.int32)):  # fmt: skip
    """Append each flagged tile to the list. On a GPU the order varies from run to run; no
    result depends on it, as every cell of a launch is computed on its own."""
    n = wp.tid()
    if flags[n] == 1:
        tile_list[wp.atomic_add(tile_count, 0, 1)] = n


class ActiveTiles:
    """The active tiles of a grid, rebuilt by ``update`` (see the module docstring)."""

    def __init__(self, grid: Grid, device):
        self.grid = grid
        self.device = device
        self.tiling = make_tiling(grid)
        t = self.tiling
        self.shape = (t.tx, t.ty, t.tz)
        n = t.tx * t.ty * t.tz
        self.flags = wp.ones(n, dtype=wp.int32, device=device)  # all active until the first update
        self._near = wp.zeros(n, dtype=wp.int32, device=device)
        self.list = wp.array(range(n), dtype=wp.int32, device=device)
        self.count = wp.array([n], dtype=wp.int32, device=device)
        self.wet_flags = wp.ones(n, dtype=wp.int32, device=device)
        self._wet = wp.zeros(n, dtype=wp.int32, device=device)
        self.wet_list = wp.array(range(n), dtype=wp.int32, device=device)
        self.wet_count = wp.array([n], dtype=wp.int32, device=device)
        self._occupied = wp.zeros(n, dtype=wp.int32, device=device)
        self.reached = wp.ones(n, dtype=wp.int32, device=device)  # tiles a particle's kernel reaches

    def cells(self):
        """The launch size of a kernel over the active cells: every cell of every tile."""
        t = self.tiling
        return t.tx * t.ty * t.tz * TILE * t.ey * TILE

    def update(self, phi, near):
        """Flag the tiles with a cell of |phi| < near, and the wet tiles (a cell of phi < near),
        each with their neighbours; list them."""
        dev = self.device
        wp.launch(flag_tiles, dim=self.shape, inputs=[self.grid, self.tiling, phi, near, self._near, self._wet],
                  device=dev)  # fmt: skip
        for seed, flags, tile_list, count in ((self._near, self.flags, self.list, self.count),
                                              (self._wet, self.wet_flags, self.wet_list, self.wet_count)):  # fmt: skip
            wp.launch(dilate_tiles, dim=self.shape, inputs=[self.tiling, seed, flags], device=dev)
            count.zero_()
            wp.launch(list_tiles, dim=flags.shape[0], inputs=[flags, tile_list, count], device=dev)

    def flag_reached(self, cell_start, cell_end):
        """Flag in ``reached`` the tiles holding a particle and their neighbours: every cell
        or face within a cell of a particle (its transfer kernel's reach) is in one."""
        wp.launch(occupied_tiles, dim=self.shape, inputs=[self.grid, self.tiling, cell_start, cell_end, self._occupied],
                  device=self.device)  # fmt: skip
        wp.launch(dilate_tiles, dim=self.shape, inputs=[self.tiling, self._occupied, self.reached], device=self.device)

    def active_fraction(self):
        """The share of tiles active now (reads the count back: for reports, not the step)."""
        return float(self.count.numpy()[0]) / self.flags.shape[0]

    def wet_fraction(self):
        """The share of tiles wet now (as ``active_fraction``)."""
        return float(self.wet_count.numpy()[0]) / self.flags.shape[0]
