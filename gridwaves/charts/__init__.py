"""Charts of a sweep folder (``gridwaves chart``), see docs/sweeps.md.

- ``chart_speed_accuracy(sweep_dir)``: error against wall-clock cost per backend and
  resolution, with the Pareto front (``speed_accuracy.py``);
- ``chart_stability(sweep_dir)``: the outcome of each member over one or two swept
  parameters, per backend, with the seed paper's limits (``stability.py``).

Each writes a PNG and its data as CSV into the sweep folder and returns the PNG's path.
"""

from .speed_accuracy import chart_speed_accuracy
from .stability import chart_stability

__all__ = ["chart_speed_accuracy", "chart_stability"]
