"""FLIP particles: seeding and the per-step sort by cell.

Particles are seeded 2^dim per water cell (one per sub-cell, jittered by up to a
quarter of the sub-cell so that the lattice does not imprint on the flow) and carry
position, velocity, rest height z0 (their initial z: the wave model's dz = z - z0
needs it), a persistent id (kept through the sorts and the narrow band's compaction;
a particle the band creates takes the next unused id) and, for APIC, the affine
velocity of each component.

Every step the particles are sorted by cell (radix sort on the cell index) and each
cell's range in the sorted order is recorded, so that transfers and the level set can
gather from neighbouring cells without atomics.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from ..geometry import initial_velocity, initial_water
from .layout import Grid, cell_key, cell_of

wp.set_module_options({"enable_backward": False})

AIR, WATER, SOLID = 0, 1, 2  # what a cell holds at t = 0 (initial_cells)


def initial_cells(case, grid: Grid, nodes):
    """What each cell holds at t = 0, by its centre: WATER, SOLID or AIR (int8, (nx, ny, nz)).

    Args:
        case: the Case.
        grid: the MAC grid.
        nodes: the solid signed distance at the nodes (host array): a centre is inside a
            solid where the mean of its cell's corners is negative, as the solver samples it.
    """
    nz, dx = grid.nz, grid.dx
    out = np.full((grid.nx, grid.ny, grid.nz), AIR, np.int8)
    y = (np.arange(grid.ny) + 0.5) * dx if grid.dim == 3 else np.array([0.5 * dx])
    z = (np.arange(nz) + 0.5) * dx
    Y, Z = np.meshgrid(y, z, indexing="ij")
    for i in range(grid.nx):  # one slab at a time
        corners = nodes[i : i + 2]
        corners = corners[:, :-1] + corners[:, 1:]  # 8 times the mean of the cell's corners
        centre = (corners[0] + corners[1])[:, :-1] + (corners[0] + corners[1])[:, 1:]
        water = initial_water(case, np.full(Y.shape, (i + 0.5) * dx), Y, Z, solids=False)
        out[i] = np.where(centre < 0.0, SOLID, np.where(water, WATER, AIR))
    return out


def band_seed_cells(cells, band_cells):
    """(seeded, deep): the cells that get particles in narrow-band mode and the water cells
    the grid alone carries. A water cell is deep when every cell within ``band_cells`` + 1
    of it along each axis holds water or a solid (beyond a tank wall, its mirror: water);
    only cells within one cell of water that are not deep get particles."""
    wet = cells != AIR
    deep = cells == WATER
    reach = band_cells + 1
    for axis in range(3):
        n = cells.shape[axis]
        if n == 1:
            continue
        for s in range(1, reach + 1):
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(0, n - s), slice(s, n)
            up = np.ones_like(wet)
            down = np.ones_like(wet)
            up[tuple(lo)] = wet[tuple(hi)]  # the cell s above (+axis) ...
            down[tuple(hi)] = wet[tuple(lo)]  # ... and s below; beyond the walls count as wet
            if axis == 2:
                up[tuple([slice(None), slice(None), slice(n - s, n)])] = False  # above the box: air
            deep &= up & down
    water = cells == WATER
    near = water.copy()
    for axis in range(3):
        if cells.shape[axis] > 1:
            near[tuple(slice(1, None) if a == axis else slice(None) for a in range(3))] |= water[
                tuple(slice(None, -1) if a == axis else slice(None) for a in range(3))]
            near[tuple(slice(None, -1) if a == axis else slice(None) for a in range(3))] |= water[
                tuple(slice(1, None) if a == axis else slice(None) for a in range(3))]
    return near & ~deep, deep


def seed_particles(case, grid: Grid, per_cell, cells=None):
    """Jittered particle positions (N, 3), velocities (N, 3) and rest heights (N,).

    Args:
        case: the Case.
        grid: the MAC grid.
        per_cell: particles per cell (``case.particles_per_cell``); rounded to a whole number per axis.
        cells: if given, a (nx, ny, nz) bool mask: only these cells get particles (narrow band).
    """
    rng = np.random.default_rng(case.spec.seed)
    dim = grid.dim
    per_axis = max(1, round(per_cell ** (1.0 / dim)))
    dx = grid.dx
    sub = (np.arange(per_axis) + 0.5) / per_axis
    if dim == 2:
        oi, ok = np.meshgrid(sub, sub, indexing="ij")
        offsets = np.stack([oi.ravel(), np.full(oi.size, 0.5), ok.ravel()], axis=1)
    else:
        oi, oj, ok = np.meshgrid(sub, sub, sub, indexing="ij")
        offsets = np.stack([oi.ravel(), oj.ravel(), ok.ravel()], axis=1)
    jitter = 0.25 / per_axis
    out_x, out_v, out_z0 = [], [], []
    # the jitter is drawn over the box's cells, however much of its height the grid stores
    # (extent.py), so that the particles do not depend on it
    nz = case.spec.domain.shape[2]
    jk = np.stack(np.meshgrid(np.arange(grid.ny), np.arange(nz), indexing="ij"), axis=-1).reshape(-1, 2)
    for i in range(grid.nx):  # one slab of cells at a time
        slab = jk if cells is None else jk[np.pad(cells[i], ((0, 0), (0, nz - grid.nz))).reshape(-1)]
        if len(slab) == 0:
            continue
        lattice = (np.column_stack([np.full(len(slab), i), slab])[:, None, :] + offsets[None, :, :]).reshape(-1, 3)
        lattice *= dx
        shake = rng.uniform(-jitter, jitter, size=lattice.shape) * dx
        if dim == 2:
            shake[:, 1] = 0.0
        # Within two cells of the initial surface, jitter only horizontally: a vertical
        # jitter there would start the run with a rough surface, i.e. with spurious
        # capillary-scale waves of a tenth of a cell.
        below_top = initial_water(case, lattice[:, 0], lattice[:, 1], lattice[:, 2] + 2.0 * dx)
        shake[:, 2] *= below_top
        pos = lattice + shake
        pos = pos[initial_water(case, lattice[:, 0], lattice[:, 1], lattice[:, 2])]
        if len(pos) == 0:
            continue
        u, v, w = initial_velocity(case, pos[:, 0], pos[:, 1], pos[:, 2])
        out_x.append(pos.astype(np.float32))
        out_v.append(np.stack([u, v, w], axis=1).astype(np.float32))
        out_z0.append(pos[:, 2].astype(np.float32))
    if not out_x:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.float32)
    return np.concatenate(out_x), np.concatenate(out_v), np.concatenate(out_z0)


@wp.kernel
def cell_keys_kernel(g: Grid, x: wp.array(dtype=wp.vec3), keys: wp.array(dtype=wp.int32),
                     order: wp.array(dtype=wp.int32)):  # fmt: skip
    p = wp.tid()
    keys[p] = cell_key(g, cell_of(g, x[p]))
    order[p] = p


@wp.kernel
def cell_ranges_kernel(keys: wp.array(dtype=wp.int32), n: int, start: wp.array(dtype=wp.int32),
                       end: wp.array(dtype=wp.int32)):  # fmt: skip
    p = wp.tid()
    key = keys[p]
    if p == 0 or keys[p - 1] != key:
        start[key] = p
    if p == n - 1 or keys[p + 1] != key:
        end[key] = p + 1


@wp.kernel
def gather_vec3(src: wp.array(dtype=wp.vec3), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=wp.vec3)):
    p = wp.tid()
    dst[p] = src[order[p]]


@wp.kernel
def gather_float(src: wp.array(dtype=float), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=float)):
    p = wp.tid()
    dst[p] = src[order[p]]


@wp.kernel
def gather_int(src: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=wp.int32)):
    p = wp.tid()
    dst[p] = src[order[p]]


@wp.kernel
def compact(src: wp.array(dtype=Any), keep: wp.array(dtype=wp.int32), slot: wp.array(dtype=wp.int32),
            dst: wp.array(dtype=Any)):  # fmt: skip
    """Move the entries flagged in ``keep`` to their ``slot``: one kernel for every particle array."""
    p = wp.tid()
    if keep[p] == 1:
        dst[slot[p]] = src[p]


for _dtype in (wp.vec3, float, wp.int32):  # compiled with the module, not at a first launch
    wp.overload(compact, {"src": wp.array(dtype=_dtype), "dst": wp.array(dtype=_dtype)})


@wp.kernel
def number_from(first_slot: int, first_id: int, ident: wp.array(dtype=wp.int32)):
    p = wp.tid()
    ident[first_slot + p] = first_id + p


class ParticleSet:
    """Device arrays of the particles, with capacity for the radix sort (2N)."""

    def __init__(self, x, v, z0, grid: Grid, device, apic=False, capacity=None):
        n = len(x)
        cap = max(capacity or n, 1)
        self.device = device
        self.grid = grid
        self.count = n
        self.apic = apic
        self.capacity = cap
        self.generation = 0  # bumped whenever the arrays are replaced (recorded graphs hold pointers)
        self.x = wp.zeros(cap, dtype=wp.vec3, device=device)
        self.v = wp.zeros(cap, dtype=wp.vec3, device=device)
        self.z0 = wp.zeros(cap, dtype=float, device=device)
        self.ident = wp.zeros(cap, dtype=wp.int32, device=device)
        self.next_ident = n  # the id the next particle created gets
        if n:
            self.ident.assign(np.arange(cap, dtype=np.int32))
            self.x.assign(np.pad(x, ((0, cap - n), (0, 0))))
            self.v.assign(np.pad(v, ((0, cap - n), (0, 0))))
            self.z0.assign(np.pad(z0, (0, cap - n)))
        # APIC: the affine velocity of u, v and w, one gradient vector each
        self.c = [wp.zeros(cap if apic else 1, dtype=wp.vec3, device=device) for _ in range(3)]
        self.keys = wp.zeros(2 * cap, dtype=wp.int32, device=device)
        self.order = wp.zeros(2 * cap, dtype=wp.int32, device=device)
        ncell = grid.nx * grid.ny * grid.nz
        self.cell_start = wp.zeros(ncell, dtype=wp.int32, device=device)
        self.cell_end = wp.zeros(ncell, dtype=wp.int32, device=device)
        self._scratch_vec = wp.zeros(cap, dtype=wp.vec3, device=device)
        self._scratch_float = wp.zeros(cap, dtype=float, device=device)
        self._scratch_int = wp.zeros(cap, dtype=wp.int32, device=device)

    def regrid(self, grid: Grid):
        """Sort into the cells of ``grid`` from the next sort on (a taller stored part)."""
        self.grid = grid
        ncell = grid.nx * grid.ny * grid.nz
        self.cell_start = wp.zeros(ncell, dtype=wp.int32, device=self.device)
        self.cell_end = wp.zeros(ncell, dtype=wp.int32, device=self.device)

    def reserve(self, n):
        """Grow the arrays (by half again) so that at least n particles fit."""
        if n > self.capacity:
            self._reallocate(int(1.5 * n))

    def fit(self):
        """Give back capacity the particles no longer need (the narrow band's first resample
        leaves a fraction of the seeded particles): keep half again their count."""
        if self.capacity > 2 * self.count:
            self._reallocate(max(int(1.5 * self.count), 1))

    def _reallocate(self, cap):
        dev = self.device

        def moved(arr, dtype):
            new = wp.zeros(cap, dtype=dtype, device=dev)
            wp.copy(new, arr, count=min(self.count, cap))
            return new

        self.x = moved(self.x, wp.vec3)
        self.v = moved(self.v, wp.vec3)
        self.z0 = moved(self.z0, float)
        self.ident = moved(self.ident, wp.int32)
        if self.apic:
            self.c = [moved(a, wp.vec3) for a in self.c]
        self.keys = wp.zeros(2 * cap, dtype=wp.int32, device=dev)
        self.order = wp.zeros(2 * cap, dtype=wp.int32, device=dev)
        self._scratch_vec = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self._scratch_float = wp.zeros(cap, dtype=float, device=dev)
        self._scratch_int = wp.zeros(cap, dtype=wp.int32, device=dev)
        self.capacity = cap
        self.generation += 1

    def compact_ident(self, keep, slot):
        """Keep the ids of the particles flagged in ``keep`` (1), moved to their ``slot``, as a
        compaction of the other arrays does (the caller then sets ``count`` to those kept)."""
        wp.launch(compact, dim=self.count, inputs=[self.ident, keep, slot, self._scratch_int], device=self.device)
        wp.copy(self.ident, self._scratch_int, count=self.count)

    def number_new(self, new):
        """Give the ``new`` particles after the first ``count`` the next unused ids."""
        wp.launch(number_from, dim=new, inputs=[self.count, self.next_ident, self.ident], device=self.device)
        self.next_ident += new

    def _permute(self, arr, scratch, kernel):
        n = self.count
        wp.launch(kernel, dim=n, inputs=[arr, self.order, scratch], device=self.device)
        wp.copy(arr, scratch, count=n)

    def sort_by_cell(self):
        """Reorder all particle arrays by cell and fill cell_start / cell_end."""
        n = self.count
        self.cell_start.zero_()
        self.cell_end.zero_()
        if n == 0:
            return
        wp.launch(cell_keys_kernel, dim=n, inputs=[self.grid, self.x, self.keys, self.order], device=self.device)
        wp.utils.radix_sort_pairs(self.keys, self.order, n)
        for arr in [self.x, self.v] + (self.c if self.apic else []):
            self._permute(arr, self._scratch_vec, gather_vec3)
        self._permute(self.z0, self._scratch_float, gather_float)
        self._permute(self.ident, self._scratch_int, gather_int)
        wp.launch(cell_ranges_kernel, dim=n, inputs=[self.keys, n, self.cell_start, self.cell_end],
                  device=self.device)  # fmt: skip
