"""Charts of a sweep folder (``gridwaves chart``), see docs/sweeps.md.

- ``chart_speed_accuracy(sweep_dir)``: error against wall-clock cost per backend and
  resolution, with the Pareto front (``speed_accuracy.py``);
- ``chart_stability(sweep_dir)``: the outcome of each member over one or two swept
  parameters, per backend, with the seed paper's limits (``stability.py``);
- ``chart_response(sweep_dir)``: what the water did with each member's wave (crest
  speed and height, where and when it broke, breaker type) over the forcing speed as a
  Froude number and H / d, with a row per further parameter (``response.py``).

Each writes a PNG and its data as CSV into the sweep folder and returns the PNG's path.
``draw_chart(name, sweep_dir)`` draws one by its name in ``CHARTS``; the modules are
imported only then, so the command line can list the names without them.
"""

import importlib

# chart name (``gridwaves chart NAME``): the module of this package and its function
CHARTS = {"speed-accuracy": ("speed_accuracy", "chart_speed_accuracy"), "stability": ("stability", "chart_stability"),
          "response": ("response", "chart_response")}


def draw_chart(name, sweep_dir):
    """Draw chart ``name`` (a key of ``CHARTS``) of a sweep folder; returns the PNG's path."""
    module, function = CHARTS[name]
    return getattr(importlib.import_module(f"{__name__}.{module}"), function)(sweep_dir)
