"""The grid backend: a FLIP/level-set free-surface solver on a MAC grid, in Warp."""


def make_solver(case, device):
    """The backend's entry point for gridwaves.simulation."""
    from .solver import FlipSolver

    return FlipSolver(case, device)
