"""gridwaves: controllable swells and breaking waves as a body force in a FLIP/level-set
grid solver and an incompressible SPH solver, both written in NVIDIA Warp."""

__version__ = "0.1.0"
