"""Neighbour search: a uniform grid of cells one support radius wide, with the fluid
particles sorted by cell every step, and fixed-capacity neighbour lists.

Cells are numbered x fastest, ``c = ix + nx (iy + ny iz)``. After a stable radix sort of
the particles by cell, ``start[c]`` (a binary search in the sorted keys) is the first
particle of cell c and also the end of cell c - 1, for empty cells too. The three cells
ix - 1 .. ix + 1 of one row are then one contiguous index range, so a query reads 9 ranges
in 3D and 3 in 2D instead of 27 or 9 cells. In 2D the grid has one cell across y and a
query does not look across y at all (``reach_y = 0``): the search is genuinely 2D.

The lists hold, for each fluid particle i, its fluid neighbours j != i and its boundary
neighbours b with |x_i - x_j| < R, stored neighbour-major (``fluid[k, i]``) so that
consecutive threads read consecutive addresses. They are built once per step and read by
every later sum of the step (density, factor, each solver iteration, viscosity).
A particle with more neighbours than the capacity sets ``overflow``; ``health()`` reports it.

Why this and not ``wp.HashGrid``: see ``bench.bench_neighbours`` and docs/sph_solver.md.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .gather import load_xyz, store_list_entry

wp.set_module_options({"enable_backward": False})

# Launch options of the kernels that loop over the lists. A loop's gathers keep a thread
# waiting on L1 loads, so what counts is how many threads an SM holds: at most 32
# registers let 8 blocks of 256 threads share one, so that 250k particles run in one wave
# (a few bytes spill). No grid-stride loop: one particle a thread, fewer registers
# (docs/sph_solver.md, "Threads an SM holds"). The CPU ignores both.
NEIGHBOUR_LOOP = {"grid_stride": False, "launch_bounds": (256, 8)}

# List capacities per particle (fluid, boundary). A disordered fluid has on average
# (4/3) pi 2^3 = 33.5 neighbours in 3D (R = 2 spacings) and pi 2.5^2 = 19.6 in 2D
# (R = 2.5 spacings); a particle in a three-wall corner sees about 30 boundary samples in
# 3D, one in a 2D corner about 24.
CAPACITY = {2: (48, 40), 3: (80, 64)}
# gather.list_entry offsets a list in 32 bits, k * count + i: the most fluid particles
# whose lists stay within that (26.8 million)
MAX_PARTICLES = (2**31 - 1) // max(max(capacities) for capacities in CAPACITY.values())


@wp.struct
class CellGrid:
    """A uniform grid of cubic cells and the sorted particles' cell ranges."""

    origin: wp.vec3  # lower corner (m)
    inv_cell: float  # 1 / cell edge (m^-1)
    nx: int
    ny: int
    nz: int
    reach_y: int  # cells searched on each side along y: 1 in 3D, 0 in 2D
    start: wp.array(dtype=int)  # (nx ny nz + 1,) first sorted particle of each cell


@wp.struct
class NeighbourLists:
    """Fixed-capacity neighbour lists of the fluid particles."""

    fluid: wp.array2d(dtype=int)  # (capacity, N) fluid neighbours j != i
    fluid_count: wp.array(dtype=int)
    boundary: wp.array2d(dtype=int)  # (capacity, N) boundary samples
    boundary_count: wp.array(dtype=int)
    overflow: wp.array(dtype=int)  # (1,) set when a list was full


@wp.func
def cell_of(grid: CellGrid, p: wp.vec3):
    """Cell coordinates of p, clamped into the grid (non-finite points go to cell 0)."""
    u = (p - grid.origin) * grid.inv_cell
    if not (wp.isfinite(u[0]) and wp.isfinite(u[1]) and wp.isfinite(u[2])):
        return wp.vec3i(0, 0, 0)
    ix = wp.clamp(int(wp.floor(u[0])), 0, grid.nx - 1)
    iy = wp.clamp(int(wp.floor(u[1])), 0, grid.ny - 1)
    iz = wp.clamp(int(wp.floor(u[2])), 0, grid.nz - 1)
    return wp.vec3i(ix, iy, iz)


@wp.func
def cell_index(grid: CellGrid, c: wp.vec3i):
    return c[0] + grid.nx * (c[1] + grid.ny * c[2])


@wp.func
def search_rows(grid: CellGrid):
    """Number of cell rows (runs of three cells along x) a query visits."""
    return 3 * (2 * grid.reach_y + 1)


@wp.func
def row_range(grid: CellGrid, c: wp.vec3i, row: int):
    """Sorted-index range [first, last) of the cells ix - 1 .. ix + 1 in query row ``row``
    around cell c; an empty range for rows outside the grid."""
    width_y = 2 * grid.reach_y + 1
    cy = c[1] + row % width_y - grid.reach_y
    cz = c[2] + row / width_y - 1
    if cy < 0 or cy >= grid.ny or cz < 0 or cz >= grid.nz:
        return 0, 0
    base = grid.nx * (cy + grid.ny * cz)
    lo = wp.max(c[0] - 1, 0)
    hi = wp.min(c[0] + 1, grid.nx - 1)
    return grid.start[base + lo], grid.start[base + hi + 1]


@wp.kernel
def assign_cells(
    x: wp.array(dtype=wp.vec3), grid: CellGrid, keys: wp.array(dtype=int), order: wp.array(dtype=int)
):
    """Sort keys (cell index) and the identity permutation, ready for radix sorting."""
    i = wp.tid()
    keys[i] = cell_index(grid, cell_of(grid, x[i]))
    order[i] = i


@wp.kernel
def cell_starts(keys: wp.array(dtype=int), count: int, start: wp.array(dtype=int)):
    """start[c] = the first of the ``count`` sorted keys not below c (a binary search per
    cell: no atomics and no scan, and empty cells get the start of the next filled one)."""
    c = wp.tid()
    lo = int(0)
    hi = count
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] < c:
            lo = mid + 1
        else:
            hi = mid
    start[c] = lo


@wp.kernel
def occupied_blocks(grid: CellGrid, occupied: wp.array(dtype=int)):
    """occupied[c] = 1 where cell c or one of the cells around it holds a point."""
    c = wp.tid()
    cell = wp.vec3i(c % grid.nx, (c / grid.nx) % grid.ny, c / (grid.nx * grid.ny))
    found = int(0)
    for row in range(search_rows(grid)):
        first, last = row_range(grid, cell, row)
        if last > first:
            found = 1
    occupied[c] = found


@wp.kernel(**NEIGHBOUR_LOOP)
def build_lists(
    xp: wp.array(dtype=wp.vec4),
    fluid_grid: CellGrid,
    boundary_xv: wp.array(dtype=wp.vec4),
    boundary_grid: CellGrid,
    boundary_near: wp.array(dtype=int),
    radius: float,
    lists: NeighbourLists,
):
    """Neighbour lists of every fluid particle (positions ``xp``, padded to vec4, sorted
    by cell). The two grids have the same cells; ``boundary_near`` marks the cells with
    boundary samples around them (``UniformGrid.mark_occupied_blocks``), and only their
    particles search for them."""
    i = wp.tid()
    xi = load_xyz(xp, i)
    r2 = radius * radius
    c = cell_of(fluid_grid, xi)
    near = boundary_near[cell_index(fluid_grid, c)] == 1
    cap_f = lists.fluid.shape[0]
    cap_b = lists.boundary.shape[0]
    nf = int(0)
    nb = int(0)
    for row in range(search_rows(fluid_grid)):
        first, last = row_range(fluid_grid, c, row)
        for j in range(first, last):
            d = xi - load_xyz(xp, j)
            if j != i and wp.dot(d, d) < r2:
                if nf < cap_f:
                    store_list_entry(lists.fluid, nf, i, j)
                nf += 1
        if near:
            first, last = row_range(boundary_grid, c, row)
            for b in range(first, last):
                d = xi - load_xyz(boundary_xv, b)
                if wp.dot(d, d) < r2:
                    if nb < cap_b:
                        store_list_entry(lists.boundary, nb, i, b)
                    nb += 1
    lists.fluid_count[i] = wp.min(nf, cap_f)
    lists.boundary_count[i] = wp.min(nb, cap_b)
    if nf > cap_f or nb > cap_b:
        lists.overflow[0] = 1


class UniformGrid:
    """Cell sorting over the box [lower, upper] (m) with cells of edge ``cell`` (m).

    Args:
        lower, upper: corners of the box to cover (3 values each; y ignored in 2D).
        cell: cell edge, the kernel's support radius (m).
        dimensions: 2 or 3.
        capacity: most points it will sort.
        device: Warp device.
    """

    def __init__(self, lower, upper, cell, dimensions, capacity, device):
        self.device = device
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        dims = [max(1, int(math.ceil((upper[a] - lower[a]) / cell))) for a in range(3)]
        origin = lower.copy()
        if dimensions == 2:
            # one cell across y, centred on the plane y = 0 where the particles live
            dims[1] = 1
            origin[1] = -0.5 * cell
        self.ncells = dims[0] * dims[1] * dims[2]
        self.grid = CellGrid()
        self.grid.origin = wp.vec3(*origin)
        self.grid.inv_cell = 1.0 / cell
        self.grid.nx, self.grid.ny, self.grid.nz = dims
        self.grid.reach_y = 1 if dimensions == 3 else 0
        self.grid.start = wp.zeros(self.ncells + 1, dtype=int, device=device)
        # radix_sort_pairs needs twice the sorted length as scratch
        self.keys = wp.zeros(2 * max(capacity, 1), dtype=int, device=device)
        self.order = wp.zeros(2 * max(capacity, 1), dtype=int, device=device)
        self._key_bits = max(1, int(self.ncells).bit_length())

    def sort(self, x: wp.array, count: int):
        """Sort points by cell: afterwards ``order[:count]`` lists the old index of each
        point in cell order (a stable sort, so equal cells keep their order)."""
        wp.launch(assign_cells, dim=count, inputs=[x, self.grid, self.keys, self.order], device=self.device)
        wp.utils.radix_sort_pairs(self.keys, self.order, count, end_bit=self._key_bits)

    def bin(self, count: int):
        """Cell ranges ``grid.start`` of the points sorted by the last ``sort``."""
        wp.launch(cell_starts, dim=self.ncells + 1, inputs=[self.keys, count, self.grid.start], device=self.device)

    def mark_occupied_blocks(self):
        """``occupied``: 1 for each cell with a point in it or in a cell around it, after
        ``bin``. For points that do not move (the boundary samples): a fluid particle
        elsewhere need not search their cells at all."""
        self.occupied = wp.zeros(self.ncells, dtype=int, device=self.device)
        wp.launch(occupied_blocks, dim=self.ncells, inputs=[self.grid, self.occupied], device=self.device)


class Neighbours:
    """Owner of the neighbour lists of ``count`` fluid particles.

    Args:
        count: fluid particles.
        dimensions: 2 or 3 (sets the capacities).
        device: Warp device.
    """

    def __init__(self, count, dimensions, device):
        cap_f, cap_b = CAPACITY[dimensions]
        self.device = device
        self.count = count
        self.lists = NeighbourLists()
        self.lists.fluid = wp.zeros((cap_f, count), dtype=int, device=device)
        self.lists.fluid_count = wp.zeros(count, dtype=int, device=device)
        self.lists.boundary = wp.zeros((cap_b, count), dtype=int, device=device)
        self.lists.boundary_count = wp.zeros(count, dtype=int, device=device)
        self.lists.overflow = wp.zeros(1, dtype=int, device=device)

    def build(self, xp, fluid_grid: UniformGrid, boundary_xv, boundary_grid: UniformGrid, radius):
        """Lists for sorted positions ``xp`` (padded to vec4) binned in ``fluid_grid``,
        and for the boundary samples ``boundary_xv`` (BoundarySamples.xv)."""
        wp.launch(
            build_lists,
            dim=self.count,
            inputs=[xp, fluid_grid.grid, boundary_xv, boundary_grid.grid, boundary_grid.occupied, float(radius),
                    self.lists],
            device=self.device,
        )
