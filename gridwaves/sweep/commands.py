"""The ``gridwaves sweep`` command, for ``gridwaves.cli``.

It takes the parsed arguments and returns the exit status; a ``UserError`` it raises is
reported by ``gridwaves.cli.main`` as for every command (message only, exit status 2).
"""

from __future__ import annotations

from ..errors import EXIT_OK


def main_sweep(args):
    """``gridwaves sweep SWEEP.toml [--scheduler ADDRESS] [--workers N] [--gpus all|N|LIST] [--out DIR] [--set ...]``."""
    from .runner import run_sweep

    run_sweep(args.sweep, scheduler=args.scheduler, workers=args.workers, out=args.out, overrides=args.overrides,
              gpus=args.gpus)
    return EXIT_OK
