"""The incompressible SPH backend (DFSPH or IISPH), see docs/sph_solver.md.

``make_solver(case, device)`` is what gridwaves.simulation calls; the solver implements
the interface documented there.
"""

from .solver import SphSolver


def make_solver(case, device):
    """The SPH solver for ``case`` on the Warp ``device``."""
    return SphSolver(case, device)


__all__ = ["SphSolver", "make_solver"]
