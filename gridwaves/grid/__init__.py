"""The grid backend: a FLIP/level-set free-surface solver on a MAC grid, in Warp."""


# Device bytes per grid cell and per particle, counted from the arrays the solver
# allocates (face and cell fields, pressure and multigrid levels, narrow-band fields;
# particle state, sort keys and scratch).
BYTES_PER_CELL = 230
BYTES_PER_PARTICLE = 64
BYTES_PER_APIC_PARTICLE = 100


# ``grid.narrow_band = "auto"`` turns the band on in 3D where the still water is at least
# this many band depths deep. Measured on one GPU (docs/grid_solver.md, "Narrow band"): the
# 3D scenes, 16 cells deep with a 4-cell band, ran no faster with it; the 128^3 and 256^3
# benchmark tanks, 45 and 90 cells deep, did.
AUTO_DEPTH_IN_BANDS = 10


def narrow_band_choice(case):
    """(on, why): whether the grid solver runs with the narrow band, and the reason in words."""
    spec = case.spec
    gs = spec.grid
    if gs.narrow_band != "auto":
        return gs.narrow_band == "on", f'grid.narrow_band = "{gs.narrow_band}"'
    dom = spec.domain
    if dom.dimensions == 2:
        return False, "auto: off in 2D, where particles over the whole depth cost little"
    import numpy as np

    x = np.linspace(0.0, dom.length, 65)
    depth = spec.water.level - float(np.min(spec.bed.elevation(x)))
    cells = depth / dom.cell_size
    need = AUTO_DEPTH_IN_BANDS * gs.band_cells
    if cells < need:
        return False, (f"auto: off, the still water is {cells:.0f} cells deep, under {AUTO_DEPTH_IN_BANDS} band "
                       f"depths ({need} cells of grid.band_cells = {gs.band_cells}): the band would not pay")
    return True, (f"auto: on, the still water is {cells:.0f} cells deep, at least {AUTO_DEPTH_IN_BANDS} band depths "
                  f"({need} cells): particles only in the top {gs.band_cells} cells")


def check_notes(case):
    """Lines for ``gridwaves check`` about how this backend would run the case."""
    on, why = narrow_band_choice(case)
    return [f"grid: narrow band {'on' if on else 'off'} ({why})"]


def estimate_memory(case):
    """Device memory (bytes) the grid solver will allocate for ``case``, before allocating it:
    its peak, at the start, when the particles are seeded through the whole water also in
    narrow-band mode (the first resampling then keeps the band's and frees the rest)."""
    from ..geometry import water_volume_estimate

    dom = case.spec.domain
    nx, ny, nz = dom.shape
    cells = nx * ny * nz
    water_cells = water_volume_estimate(case, samples_per_cell=1) / dom.cell_size**dom.dimensions
    particles = water_cells * (case.spec.grid.particles_per_cell or 2**dom.dimensions)
    per_particle = BYTES_PER_APIC_PARTICLE if case.spec.grid.transfer == "apic" else BYTES_PER_PARTICLE
    return int(cells * BYTES_PER_CELL + particles * per_particle)


def make_solver(case, device):
    """The backend's entry point for gridwaves.simulation."""
    from .solver import FlipSolver

    return FlipSolver(case, device)
