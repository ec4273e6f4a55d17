"""The wave force model of the seed paper, shared by every backend.

Public API:

- ``load_waves(case)``: the case's ``[[wave]]`` tables as resolved ``Wave`` objects;
- ``evaluate(waves, x, y, z, z0, t) -> (ax, ay, az)``: the model on NumPy arrays;
- ``gridwaves.waves.forcing``: the same model as the Warp function
  ``wave_acceleration(table, x, y, z, z0, t)`` that the solvers call, with
  ``upload_waves`` to build its table.
"""

from .model import NO_BREAK, Wave, polyline_integral, polyline_value, resolve_waves
from .reference import evaluate

load_waves = resolve_waves

__all__ = ["Wave", "NO_BREAK", "evaluate", "load_waves", "polyline_integral", "polyline_value"]
