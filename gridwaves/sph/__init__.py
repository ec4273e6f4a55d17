"""The incompressible SPH backend (DFSPH or IISPH), see docs/sph_solver.md.

``make_solver(case, device)`` is what gridwaves.simulation calls; the solver implements
the interface documented there. The solver is imported only then, so that asking for
this package (``gridwaves.solvers.estimate_memory``, a sweep's own process) imports no Warp.
"""


def make_solver(case, device):
    """The SPH solver for ``case`` on the Warp ``device``."""
    from .solver import SphSolver

    return SphSolver(case, device)


__all__ = ["make_solver"]
