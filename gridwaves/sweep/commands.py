"""The ``gridwaves sweep`` and ``gridwaves sweep-workers`` commands, for ``gridwaves.cli``.

It takes the parsed arguments and returns the exit status; a ``UserError`` it raises is
reported by ``gridwaves.cli.main`` as for every command (message only, exit status 2).
"""

from __future__ import annotations

from ..errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, UserError


def main_sweep(args):
    """``gridwaves sweep SWEEP.toml [--scheduler ADDRESS] [--workers N] [--gpus all|N|LIST] [--out DIR] [--set ...]``."""
    from .runner import run_sweep

    run_sweep(args.sweep, scheduler=args.scheduler, workers=args.workers, out=args.out, overrides=args.overrides,
              gpus=args.gpus)
    return EXIT_OK


def main_sweep_workers(args, echo=print):
    """``gridwaves sweep-workers ADDRESS [--gpus all|N|LIST]``: this host's dask workers for a
    sweep with ``--scheduler ADDRESS``, one per GPU, each pinned to it; runs until they end."""
    from .gpus import pin_workers, probe_gpus, select_gpus, start_pinned_workers
    from .runner import worker_cache_dir

    found = probe_gpus(worker_cache_dir("probe"))
    if not found:
        raise UserError(f"sweep-workers: Warp finds no CUDA device on this host; for CPU workers start "
                        f"`dask worker {args.address} --nthreads 1` instead")  # fmt: skip
    gpus = select_gpus(args.gpus, found)
    pins = pin_workers(gpus, len(gpus))
    procs = start_pinned_workers(args.address, pins)
    echo(f"started {len(procs)} dask worker{'s' if len(procs) != 1 else ''} for {args.address}: "
         + ", ".join(f"{name} on GPU {gpu.id} ({gpu.name})" for name, gpu in pins.items())
         + "; Ctrl-C stops them")  # fmt: skip
    try:
        codes = [p.wait() for p in procs]
    except KeyboardInterrupt:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait()
        return EXIT_INTERRUPTED
    return EXIT_OK if not any(codes) else EXIT_INTERNAL
