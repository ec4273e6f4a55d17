"""gridwaves: controllable swells and breaking waves as a body force in a FLIP/level-set
grid solver and an incompressible SPH solver, both written in NVIDIA Warp."""

import os

# The solvers run one Warp stream; multi-threaded BLAS gains nothing on the small dense
# work scipy and pyamg do here and spins against Warp's thread (measured: 40x slower
# pyamg solves on 2 cores). A value the user set is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__version__ = "0.1.0"

__all__ = ["Simulation", "__version__"]


def __getattr__(name):
    # Simulation imports Warp; ``import gridwaves`` (the CLI's --help, case checks) stays light
    if name == "Simulation":
        from .simulation import Simulation

        return Simulation
    raise AttributeError(f"module 'gridwaves' has no attribute {name!r}")
