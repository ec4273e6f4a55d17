"""Narrow-band FLIP: particles only within a band below the surface, the deep water on the grid.

After Ferstl, Ando, Wojtan, Westermann and Thuerey 2016, "Narrow band FLIP for liquid
simulations". Deep water moves smoothly, so it needs no particles: below the band
the face velocities, the level set and the vertical displacement dz (which the wave
force needs) are advected on the grid by semi-Lagrangian steps. Each step

1. particles that sank below the band are removed, crowded band cells are thinned while
   the band holds more particles than its share, and band cells that the flow emptied
   get new particles, with the grid's velocity and displacement (z0 = z - dz);
2. faces that gathered no particle take the advected grid velocity and dz; faces at
   the band's floor, which particles reach from above only, take the grid's velocity
   for the weight they miss;
3. the level set is the union of the particles' one and the advected one, shrunk by
   a cell;
4. after the projection, dz on the grid advects by D(dz)/Dt = w, taking the
   particles' own dz where they are.

The particles are seeded only in the band (``particles.band_seed_cells``); the grid's
level set starts as water in the deep cells. Five rules keep the water's volume
(docs/grid_solver.md, "Narrow band"):
- The union in 3. The particles' level set alone has a second surface at the band's
  floor, where the particles end; wherever upwelling thins the floor faster than
  refilling, that surface reads as air inside the water, and redistancing from it
  eats the deep water below. The grid's level set covers the floor. Shrinking it by a
  cell where it rises upwards lets water the grid alone carries at the surface, where
  the particles say air, fade within steps; under water it is not shrunk, or a hole
  there (which the particles, absent, do not fill) grows by a cell per step (blocks_3d
  at 4 cm, band 2, lost 45 % of its water in 2.2 s so, from holes at the bed).
- New particles go only into empty cells of the band's lower half, where the deep
  water rises into the band. Topping up cells that merely ran low adds particles where
  the flow has its usual unevenness, and the density correction then spreads that
  surplus upwards as new water (+9 % in 2 s); an emptied cell near the surface is the
  FLIP unevenness the density correction evens out, as in full-particle mode.
- The band keeps, under its surface cells, the particles per cell it held there at the
  start (``share``): while it holds more, the surplus is taken from its crowded cells. The
  refill fills the cells FLIP's clustering empties and leaves the crowded ones as they
  are, a ratchet: in the 2D plunging breaker the band's particles per cell rose by 10
  to 20 % in 8 s, which the density correction pushed out through the surface as new
  water (+2.2 %).
- The density correction reads the band's upper half and is closed at the band's
  floor (density.band_unknowns): it moves particles within the band and its surface,
  and draws none from the floor, which the refill would then make up.
- The density correction keeps the volume (``anchor``): the band's particle count is
  not the water's volume, as the whole column's is in full-particle mode, so the sum of
  the correction's right-hand side, which is what it pushes through the surface, is set
  to the volume's drift from its start. Its density terms alone sum to whatever bias the
  band's particles have: in blocks_3d they pulled water out while the waves broke
  against the blocks, faster than a drift term on top of them put it back (-1.2 %).

Removal and insertion keep the particle arrays dense (a prefix sum gives each kept or
new particle its slot), so the rest of the solver does not know which mode it runs in.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import reduce
from ..geometry import initial_velocity
from .density import corrected_cells, water_fraction
from .layout import Grid, axis_offset, cell_key, cell_of, sample, sample_velocity
from .levelset import FAR
from .particles import compact

wp.set_module_options({"enable_backward": False})


@wp.kernel
def advect_faces(g: Grid, c: int, dt: float, u: wp.array3d(dtype=float), v: wp.array3d(dtype=float),
                 w: wp.array3d(dtype=float), src: wp.array3d(dtype=float), dst: wp.array3d(dtype=float)):  # fmt: skip
    """Semi-Lagrangian step of one velocity component (backtrace by midpoint RK2)."""
    i, j, k = wp.tid()
    o = axis_offset(c)
    p = wp.vec3((float(i) + o[0]) * g.dx, (float(j) + o[1]) * g.dx, (float(k) + o[2]) * g.dx)
    if g.dim == 2:
        p = wp.vec3(p[0], 0.5 * g.dx, p[2])
    mid = p - 0.5 * dt * sample_velocity(u, v, w, g, p)
    back = p - dt * sample_velocity(u, v, w, g, mid)
    dst[i, j, k] = sample(src, g, c, back)


@wp.kernel
def advect_centres(g: Grid, dt: float, u: wp.array3d(dtype=float), v: wp.array3d(dtype=float),
                   w: wp.array3d(dtype=float), src: wp.array3d(dtype=float), dst: wp.array3d(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    p = wp.vec3((float(i) + 0.5) * g.dx, (float(j) + 0.5) * g.dx, (float(k) + 0.5) * g.dx)
    if g.dim == 2:
        p = wp.vec3(p[0], 0.5 * g.dx, p[2])
    mid = p - 0.5 * dt * sample_velocity(u, v, w, g, p)
    back = p - dt * sample_velocity(u, v, w, g, mid)
    dst[i, j, k] = sample(src, g, 3, back)


@wp.kernel
def fill_faces_without_particles(g: Grid, c: int, phi: wp.array3d(dtype=float), deep: float, full: float,
                                 mass: wp.array3d(dtype=float), advected: wp.array3d(dtype=float),
                                 displacement: wp.array3d(dtype=float), vel: wp.array3d(dtype=float),
                                 rest: wp.array3d(dtype=float)):  # fmt: skip
    """Where no particle reached a face in the water, take the grid's advected velocity and
    rest height. Where particles reached it with less than ``full`` weight (a face's weight
    among ``particles_per_cell`` particles a cell) in the band's lower half, the grid's
    velocity makes up the missing weight: at the band's floor the particles all lie above
    the face, and their mean alone is the faster flow higher up, which lifted a swell's
    crest by 3 to 5 % (docs/grid_solver.md). Their mean rest height is kept: blending it
    too changed no crest and let the churned water after a breaker gain more volume."""
    i, j, k = wp.tid()
    m = mass[i, j, k]
    if m >= full:
        return  # the particles' own (most faces in the water: no level-set read)
    o = axis_offset(c)
    p = wp.vec3((float(i) + o[0]) * g.dx, (float(j) + o[1]) * g.dx, (float(k) + o[2]) * g.dx)
    if g.dim == 2:
        p = wp.vec3(p[0], 0.5 * g.dx, p[2])
    depth = sample(phi, g, 3, p)
    if depth >= 0.0 or (m > 0.0 and depth >= -0.5 * deep):
        return  # air (left to the extrapolation, as in full-particle mode), or the particles' own
    f = m / full
    vel[i, j, k] = f * vel[i, j, k] + (1.0 - f) * advected[i, j, k]
    if m == 0.0:
        rest[i, j, k] = p[2] - sample(displacement, g, 3, p)
        mass[i, j, k] = 1.0e-6  # marks the face as carrying water for the body forces


@wp.kernel
def merge_level_sets(g: Grid, advected: wp.array3d(dtype=float), phi: wp.array3d(dtype=float)):
    """Water where the particles or the grid say water, the grid's shrunk by a cell where
    it rises upwards (towards a surface above: not at a hole under water)."""
    i, j, k = wp.tid()
    shrink = g.dx
    if k < g.nz - 1:
        if advected[i, j, k + 1] <= advected[i, j, k]:
            shrink = 0.0
    phi[i, j, k] = wp.min(phi[i, j, k], advected[i, j, k] + shrink)


@wp.kernel
def update_displacement(g: Grid, dt: float, w: wp.array3d(dtype=float), advected: wp.array3d(dtype=float),
                        x: wp.array(dtype=wp.vec3), z0: wp.array(dtype=float), cell_start: wp.array(dtype=wp.int32),
                        cell_end: wp.array(dtype=wp.int32), out: wp.array3d(dtype=float)):  # fmt: skip
    """dz per cell: the mean of its particles' z - z0, else advected dz + w dt."""
    i, j, k = wp.tid()
    key = cell_key(g, wp.vec3i(i, j, k))
    n = cell_end[key] - cell_start[key]
    if n > 0:
        s = float(0.0)
        for p in range(cell_start[key], cell_end[key]):
            s += x[p][2] - z0[p]
        out[i, j, k] = s / float(n)
    else:
        out[i, j, k] = advected[i, j, k] + dt * 0.5 * (w[i, j, k] + w[i, j, k + 1])


@wp.func
def centre(g: Grid, i: int, j: int, k: int):
    xc = wp.vec3((float(i) + 0.5) * g.dx, (float(j) + 0.5) * g.dx, (float(k) + 0.5) * g.dx)
    if g.dim == 2:
        xc = wp.vec3(xc[0], 0.5 * g.dx, xc[2])
    return xc


@wp.func
def refilled(g: Grid, phi: wp.array3d(dtype=float), deep: float, nodes: wp.array3d(dtype=float), i: int, j: int,
             k: int):  # fmt: skip
    """A water cell of the band's lower half, clear of the solids: one the refill fills when it is empty."""
    ph = phi[i, j, k]
    return ph < -0.5 * deep and ph >= -deep and sample(nodes, g, 4, centre(g, i, j, k)) > 0.5 * g.dx


@wp.func
def thinned(g: Grid, phi: wp.array3d(dtype=float), deep: float, nodes: wp.array3d(dtype=float), i: int, j: int,
            k: int):  # fmt: skip
    """A band cell under the surface cell, outside the solids: one whose crowding the band
    thins. The surface cell is left alone: its particles draw the surface, and how many
    it holds depends on where the surface cuts it."""
    ph = phi[i, j, k]
    return ph < -g.dx and ph >= -deep and sample(nodes, g, 4, centre(g, i, j, k)) >= 0.0


@wp.kernel
def band_surplus(g: Grid, phi: wp.array3d(dtype=float), deep: float, nodes: wp.array3d(dtype=float), per_cell: int,
                 share: float, counts: wp.array(dtype=wp.int32), surplus: wp.array3d(dtype=float),
                 crowding: wp.array3d(dtype=float)):  # fmt: skip
    """Per cell the band thins: its particles beyond ``share`` (``surplus``) and beyond
    ``per_cell`` (``crowding``); 0 in every other cell."""
    i, j, k = wp.tid()
    n = counts[cell_key(g, wp.vec3i(i, j, k))]
    surplus[i, j, k] = 0.0
    crowding[i, j, k] = 0.0
    if thinned(g, phi, deep, nodes, i, j, k):
        surplus[i, j, k] = float(n) - share
        if n > per_cell:
            crowding[i, j, k] = float(n - per_cell)


@wp.kernel
def thinned_cells(g: Grid, phi: wp.array3d(dtype=float), deep: float, nodes: wp.array3d(dtype=float),
                  counts: wp.array(dtype=wp.int32), cells: wp.array3d(dtype=float),
                  particles: wp.array3d(dtype=float)):  # fmt: skip
    """1 and the particle count in each cell the band thins, 0 elsewhere."""
    i, j, k = wp.tid()
    on = thinned(g, phi, deep, nodes, i, j, k)
    cells[i, j, k] = wp.where(on, 1.0, 0.0)
    particles[i, j, k] = wp.where(on, float(counts[cell_key(g, wp.vec3i(i, j, k))]), 0.0)


@wp.kernel
def mark_kept(g: Grid, phi: wp.array3d(dtype=float), deep: float, nodes: wp.array3d(dtype=float), per_cell: int,
              seed: int, budget: wp.array(dtype=wp.float64), x: wp.array(dtype=wp.vec3),
              ident: wp.array(dtype=wp.int32), counts: wp.array(dtype=wp.int32),
              keep: wp.array(dtype=wp.int32)):  # fmt: skip
    """Keep the particles above the band's floor, but while the band holds a surplus
    (``budget`` = [surplus, crowding], the sums of ``band_surplus``) take it from the crowded
    cells: a particle of a crowded cell holding n goes with probability
    (n - per_cell) / n * min(1, surplus / crowding), drawn from its id."""
    p = wp.tid()
    ok = sample(phi, g, 3, x[p]) >= -deep
    c = cell_of(g, x[p])
    n = counts[cell_key(g, c)]
    if ok and n > per_cell and budget[0] > wp.float64(0.0) and budget[1] > wp.float64(0.0):
        if thinned(g, phi, deep, nodes, c[0], c[1], c[2]):
            fraction = wp.min(float(budget[0] / budget[1]), 1.0)
            state = wp.rand_init(seed, ident[p])
            ok = wp.randf(state) * float(n) >= float(n - per_cell) * fraction
    keep[p] = wp.where(ok, 1, 0)


@wp.kernel
def count_per_cell(g: Grid, x: wp.array(dtype=wp.vec3), counts: wp.array(dtype=wp.int32)):
    p = wp.tid()
    wp.atomic_add(counts, cell_key(g, cell_of(g, x[p])), 1)


@wp.kernel
def uncount_removed(g: Grid, x: wp.array(dtype=wp.vec3), keep: wp.array(dtype=wp.int32),
                    counts: wp.array(dtype=wp.int32)):  # fmt: skip
    """Take the particles ``mark_kept`` removes out of their cells' counts."""
    p = wp.tid()
    if keep[p] == 0:
        wp.atomic_sub(counts, cell_key(g, cell_of(g, x[p])), 1)


@wp.kernel
def tally(n: int, keep: wp.array(dtype=wp.int32), slot: wp.array(dtype=wp.int32), missing: wp.array(dtype=wp.int32),
          offset: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.int32)):  # fmt: skip
    """[particles kept, particles to spawn] from the two prefix sums, for one read by the host."""
    m = missing.shape[0]
    out[0] = 0
    if n > 0:
        out[0] = slot[n - 1] + keep[n - 1]
    out[1] = offset[m - 1] + missing[m - 1]


@wp.kernel
def missing_per_cell(g: Grid, phi: wp.array3d(dtype=float), deep: float, nodes: wp.array3d(dtype=float),
                     per_cell: int, counts: wp.array(dtype=wp.int32), missing: wp.array(dtype=wp.int32)):  # fmt: skip
    """per_cell for each empty water cell of the band's lower half, else 0."""
    i, j, k = wp.tid()
    key = cell_key(g, wp.vec3i(i, j, k))
    need = int(0)
    if counts[key] == 0 and refilled(g, phi, deep, nodes, i, j, k):
        need = per_cell
    missing[key] = need


@wp.kernel
def spawn_particles(g: Grid, box_nz: int, seed: int, start: int, missing: wp.array(dtype=wp.int32),
                    offset: wp.array(dtype=wp.int32), u: wp.array3d(dtype=float), v: wp.array3d(dtype=float),
                    w: wp.array3d(dtype=float), displacement: wp.array3d(dtype=float), x: wp.array(dtype=wp.vec3),
                    vel: wp.array(dtype=wp.vec3), z0: wp.array(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    key = cell_key(g, wp.vec3i(i, j, k))
    n = missing[key]
    # drawn by the cell's index in the box, not in the part of it stored (extent.py)
    state = wp.rand_init(seed, (i * g.ny + j) * box_nz + k)
    for m in range(n):
        p = wp.vec3((float(i) + wp.randf(state)) * g.dx, (float(j) + wp.randf(state)) * g.dx,
                    (float(k) + wp.randf(state)) * g.dx)  # fmt: skip
        if g.dim == 2:
            p = wp.vec3(p[0], 0.5 * g.dx, p[2])
        slot = start + offset[key] + m
        x[slot] = p
        vel[slot] = sample_velocity(u, v, w, g, p)
        z0[slot] = p[2] - sample(displacement, g, 3, p)


# ``grid.narrow_band = "auto"`` turns the band on in 3D where the still water is at least
# this many band depths deep. Measured on one GPU (docs/grid_solver.md, "Narrow band"): the
# 3D scenes, 16 cells deep with a 4-cell band, ran no faster with it; the 128^3 and 256^3
# benchmark tanks, 45 and 90 cells deep, did.
AUTO_DEPTH_IN_BANDS = 10
THINNING_STREAM = 1_000_003  # the thinning's random draws: a seed apart from the refill's


def narrow_band_choice(case):
    """(on, why): whether the grid solver runs with the narrow band, and the reason in words."""
    spec = case.spec
    gs = spec.grid
    if gs.narrow_band != "auto":
        return gs.narrow_band == "on", f'grid.narrow_band = "{gs.narrow_band}"'
    dom = spec.domain
    if dom.dimensions == 2:
        return False, "auto: off in 2D, where particles over the whole depth cost little"
    x = np.linspace(0.0, dom.length, 65)
    depth = spec.water.level - float(np.min(spec.bed.elevation(x)))
    cells = depth / dom.cell_size
    need = AUTO_DEPTH_IN_BANDS * gs.band_cells
    if cells < need:
        return False, (f"auto: off, the still water is {cells:.0f} cells deep, under {AUTO_DEPTH_IN_BANDS} band "
                       f"depths ({need} cells of grid.band_cells = {gs.band_cells}): the band would not pay")
    return True, (f"auto: on, the still water is {cells:.0f} cells deep, at least {AUTO_DEPTH_IN_BANDS} band depths "
                  f"({need} cells): particles only in the top {gs.band_cells} cells")


class NarrowBand:
    """The grid-side state of narrow-band mode and its resampling of the particles."""

    def __init__(self, grid: Grid, band_cells, per_cell, seed, device, tiles, box_nz):
        shape = (grid.nx, grid.ny, grid.nz)
        n = grid.nx * grid.ny * grid.nz
        self.grid = grid
        self.box_nz = box_nz  # the box's height in cells, which the refill's draws follow
        self.device = device
        self.tiles = tiles  # the volume sums run over the wet tiles
        self.deep = band_cells * grid.dx
        self.per_cell = per_cell
        self.seed = seed
        self.phi = wp.zeros(shape, dtype=float, device=device)  # advected level set
        # the face velocities advected on the grid, for the faces no particle reaches
        nx, ny, nz = shape
        self.faces = [wp.zeros(s, dtype=float, device=device) for s in ((nx + 1, ny, nz), (nx, ny + 1, nz),
                                                                         (nx, ny, nz + 1))]  # fmt: skip
        self.displacement = wp.zeros(shape, dtype=float, device=device)
        self._scalar = wp.zeros(shape, dtype=float, device=device)
        self.counts = wp.zeros(n, dtype=wp.int32, device=device)
        self.missing = wp.zeros(n, dtype=wp.int32, device=device)
        self.offset = wp.zeros(n, dtype=wp.int32, device=device)
        # the density correction's volume anchor, in cells: [target, volume, cells it reads]
        self.anchor = wp.zeros(3, dtype=wp.float64, device=device)
        self.spawned = 0
        self.removed = 0
        # the band's particle budget under its surface cells: [surplus over its share, crowded cells' excess]
        self.budget = wp.zeros(2, dtype=wp.float64, device=device)
        self._crowding = wp.zeros(shape, dtype=float, device=device)
        self.share = 0.0  # particles per cell the band keeps under its surface cells (keep_share)
        self._tally = wp.zeros(2, dtype=wp.int32, device=device)

    def keep_share(self, particles, phi, nodes):
        """Take the particles per cell the band holds now in the cells it thins (t = 0) as the
        share it keeps there (``particles_per_cell`` where it has none). Set from the case at
        every start, so a resumed run has the same."""
        g = self.grid
        self.counts.zero_()
        if particles.count:
            self._launch(count_per_cell, particles.count, [g, particles.x, self.counts])
        self._launch(thinned_cells, phi.shape, [g, phi, self.deep, nodes, self.counts, self._scalar, self._crowding])
        self.budget.zero_()
        reduce.total(self._scalar.flatten(), self.budget[0:1])
        reduce.total(self._crowding.flatten(), self.budget[1:2])
        cells, held = (float(v) for v in self.budget.numpy())
        self.share = held / cells if cells > 0.0 else float(self.per_cell)

    def _measure_surplus(self, phi, nodes):
        """``budget`` from ``counts`` (the particles per cell now); the caller zeroes it."""
        self._launch(band_surplus, phi.shape, [self.grid, phi, self.deep, nodes, self.per_cell, self.share,
                                              self.counts, self._scalar, self._crowding])  # fmt: skip
        reduce.total(self._scalar.flatten(), self.budget[0:1])
        reduce.total(self._crowding.flatten(), self.budget[1:2])

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.device)

    def advect_level_set(self, dt, vel, phi):
        """Start the step's advected level set from the last step's final one."""
        self._launch(advect_centres, phi.shape, [self.grid, dt, vel[0], vel[1], vel[2], phi, self.phi])

    def start(self, case, deep):
        """The deep water at t = 0: the advected level set says water in the ``deep`` cells
        (host bool mask) and air elsewhere, so the particles' level set decides there, and
        the deep faces take the case's initial velocity."""
        g = self.grid
        self.phi.assign(np.where(deep, -self.deep - 2.0 * g.dx, FAR).astype(np.float32))
        if not case.spec.solitary:
            return  # still water
        for c, arr in enumerate(self.faces):
            if g.dim == 2 and c == 1:
                continue
            idx = np.indices(arr.shape, dtype=np.float64)
            pos = [(idx[a] + (0.0 if a == c else 0.5)) * g.dx for a in range(3)]
            if g.dim == 2:
                pos[1] = np.full(arr.shape, 0.5 * g.dx)
            arr.assign(initial_velocity(case, *pos)[c].astype(np.float32))

    def _wet_tiles(self):
        t = self.tiles
        return [t.tiling, t.wet_list, t.wet_count]

    def _volume(self, phi, nodes, scratch, out):
        out.zero_()
        scratch.zero_()
        self._launch(water_fraction, self.tiles.cells(), [self.grid, *self._wet_tiles(), phi, nodes, scratch])
        reduce.total(scratch.flatten(), out)

    def keep_volume(self, phi, nodes, scratch):
        """Take the water's volume now as the one the density correction keeps."""
        self._volume(phi, nodes, scratch, self.anchor[0:1])

    def measure_volume(self, phi, nodes, active, deepest, scratch):
        """The volume now, and the cells the density correction reads, into the anchor."""
        self._volume(phi, nodes, scratch, self.anchor[1:2])
        self.anchor[2:3].zero_()
        scratch.zero_()
        self._launch(corrected_cells, self.tiles.cells(), [*self._wet_tiles(), active, phi, deepest, scratch])
        reduce.total(scratch.flatten(), self.anchor[2:3])

    def advect_displacement(self, dt, vel):
        self._launch(advect_centres, self._scalar.shape, [self.grid, dt, vel[0], vel[1], vel[2], self.displacement,
                                                          self._scalar])  # fmt: skip

    def finish_displacement(self, dt, vel, particles):
        self._launch(update_displacement, self._scalar.shape,
                     [self.grid, dt, vel[2], self._scalar, particles.x, particles.z0, particles.cell_start,
                      particles.cell_end, self.displacement])  # fmt: skip

    def resample(self, particles, phi, nodes, vel, step_index):
        """Remove particles below the band and the band's surplus from its crowded cells, fill
        cells of its lower half that the flow emptied (arrays stay dense)."""
        g = self.grid
        n = particles.count
        keep = particles.keys  # scratch of 2N int32: [0, n) flags, [n, 2n) slots
        flags, slots = keep[:n], particles.order[:n]
        self.counts.zero_()
        if n:
            self._launch(count_per_cell, n, [g, particles.x, self.counts])
            self.budget.zero_()
            if self.share > 0.0:  # not in the first resample, which comes before the share is taken
                self._measure_surplus(phi, nodes)
            self._launch(mark_kept, n, [g, phi, self.deep, nodes, self.per_cell,
                                        self.seed + step_index + THINNING_STREAM, self.budget, particles.x,
                                        particles.ident, self.counts, flags])  # fmt: skip
            self._launch(uncount_removed, n, [g, particles.x, flags, self.counts])
            wp.utils.array_scan(flags, slots, inclusive=False)
            # the kept particles move to their slots; past the last of them the arrays hold
            # leftovers, which the count (read below) leaves out
            vectors = [particles.x, particles.v] + (particles.c if particles.apic else [])
            for arr in vectors:
                self._launch(compact, n, [arr, flags, slots, particles._scratch_vec])
                wp.copy(arr, particles._scratch_vec, count=n)
            self._launch(compact, n, [particles.z0, flags, slots, particles._scratch_float])
            wp.copy(particles.z0, particles._scratch_float, count=n)
            particles.compact_ident(flags, slots)
        shape = (g.nx, g.ny, g.nz)
        self._launch(missing_per_cell, shape, [g, phi, self.deep, nodes, self.per_cell, self.counts, self.missing])
        wp.utils.array_scan(self.missing, self.offset, inclusive=False)
        self._launch(tally, 1, [n, flags, slots, self.missing, self.offset, self._tally])
        kept, new = (int(v) for v in self._tally.numpy())  # the step's one read of the host
        self.removed += n - kept
        particles.count = kept
        if new:
            particles.reserve(particles.count + new)
            self._launch(spawn_particles, shape,
                         [g, self.box_nz, self.seed + step_index, particles.count, self.missing, self.offset, *vel,
                          self.displacement, particles.x, particles.v, particles.z0])  # fmt: skip
            if particles.apic:  # new particles start without an affine part
                for arr in particles.c:
                    arr[particles.count : particles.count + new].zero_()
            particles.number_new(new)
            particles.count += new
            self.spawned += new

