"""The grid backend: a FLIP/level-set free-surface solver on a MAC grid, in Warp."""


# Device bytes per grid cell and per particle, counted from the arrays the solver
# allocates (face and cell fields, pressure and multigrid levels, narrow-band fields;
# particle state, sort keys and scratch).
BYTES_PER_CELL = 232
BYTES_PER_PARTICLE = 64
BYTES_PER_APIC_PARTICLE = 100


# The box-high arrays outside the solver: the surface reader's solid mask (int8), and a
# float per cell for each field a frame extends to the box's height (gridwaves.box_fields;
# the indicator, counted once: velocity and pressure only where they are written).
BYTES_PER_BOX_CELL = 5


def check_notes(case):
    """Lines for ``gridwaves check`` about how this backend would run the case."""
    from .extent import initial_top
    from .narrow_band import narrow_band_choice

    on, why = narrow_band_choice(case)
    dom = case.spec.domain
    top = initial_top(case)
    stored = (f"all {dom.shape[2]} cells of the box's height" if top >= dom.shape[2] else
              f"the lowest {top} of the box's {dom.shape[2]} cells of height ({top * dom.cell_size:.3g} m: the "
              "water's reach and a margin), more as the water rises")  # fmt: skip
    return [f"grid: narrow band {'on' if on else 'off'} ({why})", f"grid: stores {stored}"]


def estimate_memory(case):
    """Device memory (bytes) the grid solver will allocate for ``case``, before allocating it.

    The cell and face fields cover the part of the box's height the solver stores at the
    start (``extent.initial_top``: the water's reach). The particles fill the water, or in
    narrow-band mode only the band: ``band_cells`` + 2 cells under each water column (the
    seeded band and the cells around it), with the half again of capacity that the refill
    may grow."""
    from ..geometry import water_volume_estimate
    from .extent import initial_top
    from .narrow_band import narrow_band_choice

    dom = case.spec.domain
    nx, ny, nz = dom.shape
    cells = nx * ny * initial_top(case)
    water_cells = water_volume_estimate(case, samples_per_cell=1) / dom.cell_size**dom.dimensions
    if narrow_band_choice(case)[0]:
        columns = nx * (ny if dom.dimensions == 3 else 1)
        water_cells = 1.5 * min(water_cells, columns * (case.spec.grid.band_cells + 2))
    particles = water_cells * case.particles_per_cell
    per_particle = BYTES_PER_APIC_PARTICLE if case.spec.grid.transfer == "apic" else BYTES_PER_PARTICLE
    return int(cells * BYTES_PER_CELL + nx * ny * nz * BYTES_PER_BOX_CELL + particles * per_particle)


def make_solver(case, device):
    """The backend's entry point for gridwaves.simulation."""
    from .solver import FlipSolver

    return FlipSolver(case, device)
