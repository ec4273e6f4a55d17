"""The ``gridwaves sweep`` and ``gridwaves chart`` commands, for ``gridwaves.cli``.

Both take the parsed arguments and return the exit status; a ``UserError`` they raise is
reported by ``gridwaves.cli.main`` as for every command (message only, exit status 2).
"""

from __future__ import annotations

from ..errors import EXIT_OK

CHARTS = ("speed-accuracy", "stability")


def main_sweep(args):
    """``gridwaves sweep SWEEP.toml [--scheduler ADDRESS] [--workers N] [--out DIR] [--set KEY=VALUE ...]``."""
    from .runner import run_sweep

    run_sweep(args.sweep, scheduler=args.scheduler, workers=args.workers, out=args.out, overrides=args.overrides)
    return EXIT_OK


def main_chart(args):
    """``gridwaves chart speed-accuracy|stability SWEEP_DIR``."""
    from ..charts import chart_speed_accuracy, chart_stability

    draw = {"speed-accuracy": chart_speed_accuracy, "stability": chart_stability}[args.chart]
    png = draw(args.sweep_dir)
    print(f"wrote {png} and its data {png.with_suffix('.csv')}")
    return EXIT_OK
