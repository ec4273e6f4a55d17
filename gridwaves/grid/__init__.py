"""The grid backend: a FLIP/level-set free-surface solver on a MAC grid, in Warp."""


# Device bytes per grid cell and per particle, counted from the arrays the solver
# allocates (face and cell fields, pressure and multigrid levels, narrow-band fields;
# particle state, sort keys and scratch).
BYTES_PER_CELL = 230
BYTES_PER_PARTICLE = 64
BYTES_PER_APIC_PARTICLE = 100


def estimate_memory(case):
    """Device memory (bytes) the grid solver will allocate for ``case``, before allocating it."""
    from ..geometry import water_volume_estimate

    dom = case.spec.domain
    nx, ny, nz = dom.shape
    cells = nx * ny * nz
    water_cells = water_volume_estimate(case, samples_per_cell=1) / dom.cell_size**dom.dimensions
    particles = water_cells * case.particles_per_cell
    per_particle = BYTES_PER_APIC_PARTICLE if case.spec.grid.transfer == "apic" else BYTES_PER_PARTICLE
    return int(cells * BYTES_PER_CELL + particles * per_particle)


def make_solver(case, device):
    """The backend's entry point for gridwaves.simulation."""
    from .solver import FlipSolver

    return FlipSolver(case, device)
