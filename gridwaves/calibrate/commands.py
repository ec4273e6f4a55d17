"""The ``gridwaves calibrate`` command, for ``gridwaves.cli``.

It takes the parsed arguments and returns the exit status; a ``UserError`` it raises
(a bad target, one out of reach, a search that spent its runs) is reported by
``gridwaves.cli.main`` as for every command: the message alone, exit status 2.
"""

from __future__ import annotations

import contextlib
import copy
from pathlib import Path

from ..errors import EXIT_OK, UserError
from ..logs import LOG

LOCAL_DEVICES = (None, "cpu", "cuda")


@contextlib.contextmanager
def _workers(args, echo, check_gpus):
    """(dask client or None, points to run at once, the members' device) for the options given.

    One worker and no ``--gpus`` or ``--scheduler``: the runs go in this process. Else a
    local cluster as ``gridwaves sweep`` starts one (a worker per GPU, pinned to it, or per
    CPU core), or the cluster at ``--scheduler``. ``check_gpus(pins)`` sees the local
    workers' GPUs (worker name -> ``Gpu``) before the cluster starts.
    """
    from ..sweep.gpus import probe_gpus, select_gpus
    from ..sweep.runner import local_cluster, place_workers, remote_cluster, worker_cache_dir

    if args.scheduler is not None and (args.workers is not None or args.gpus is not None):
        raise UserError("--workers and --gpus set up a local cluster; with --scheduler the cluster's own workers run "
                        "the candidates: give one or the other")  # fmt: skip
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be at least 1")
    if args.scheduler is not None:
        with remote_cluster(args.scheduler) as (client, what):
            echo(f"running on {what}")
            yield client, len(client.scheduler_info()["workers"]), args.device
        return
    if args.workers == 1 and args.gpus is None:
        yield None, 1, args.device
        return
    if args.device not in LOCAL_DEVICES:
        raise UserError(f"--device {args.device}: a local cluster pins each worker to a GPU of its own; give --device "
                        "cuda (each worker's GPU) or cpu, or --workers 1 to run on that device here")  # fmt: skip
    if args.device == "cpu":
        if args.gpus is not None:
            raise UserError(f"--gpus {args.gpus}: --device cpu runs on the CPU; leave one of them out")
        found = []
    else:
        found = probe_gpus(worker_cache_dir("probe"))
        if args.gpus is not None:
            found = select_gpus(args.gpus, found)
        if args.device == "cuda" and not found:
            raise UserError("--device cuda: Warp finds no CUDA device here; use --device cpu")
    pins, device, what = place_workers(found, args.workers)
    check_gpus({name: gpu for name, gpu in pins.items() if gpu is not None})
    if len(pins) == 1 and args.gpus is None:
        yield None, 1, device
        return
    with local_cluster(pins) as client:
        echo(f"running on a local cluster of {what}")
        yield client, len(pins), device


def _refuse_too_big(runs, pairs, pins):
    """Refuse, before any run, a case too big for a worker's GPU (the candidates share its size)."""
    from ..sweep.gpus import refusal

    if pins:
        why = refusal(runs.candidate({p: p.start for _, p in pairs}), pins)
        if why is not None:
            raise UserError(f"the short runs of {runs.case.path}: {why}")


def _table(targets, trial):
    rows = [("target", "wanted", "achieved", "")]
    for t in targets:
        wanted = t.show(t.value) + ("" if t.quantity.categorical else f" +- {t.tolerance:.3g}")
        got = trial.achieved.get(t)
        rows.append((t.label, wanted, t.show(got), "reached" if t.reached(got) else "NOT reached"))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    return ["  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def _parameter_lines(problem, trial):
    return [f"  {p.key} = {trial.values[p]:.6g} {p.units} (start: {p.start:.6g}; searched from {p.lower:.4g} to "
            f"{p.upper:.4g})" for p in problem.parameters]  # fmt: skip


def calibrated_toml(case, targets, trial, overrides=()):
    """The case with the parameters found, as TOML that ``gridwaves run`` takes, its targets in a header.

    The ``--set`` overrides are in it: the response was found at those settings."""
    import tomli_w

    from .parameters import set_parameters

    raw = copy.deepcopy(case.raw)
    set_parameters(raw, trial.values)
    head = [f"# {case.path.name if case.path else 'case'} calibrated by gridwaves calibrate"
            + "".join(f" --set {o}" for o in overrides) + ":"]
    head += [f"#   {t.label}: {t.show(trial.achieved.get(t))} (target {t.show(t.value)})" for t in targets]
    head += [f"#   {p.key} = {v:.6g} {p.units}" for p, v in trial.values.items()]
    return "\n".join(head) + "\n" + tomli_w.dumps(raw)


def main_calibrate(args, echo=print):
    """``gridwaves calibrate CASE --target ... [--wave N] [--from SWEEP_DIR] [...]`` (docs/calibrate.md)."""
    from ..case import load_case
    from ..waves import load_waves
    from .first_guess import first_guess
    from .limits import refuse_unreachable
    from .parameters import assign
    from .runs import FRAME_INTERVAL, Runs
    from .search import NotReached, Problem, search
    from .targets import parse_targets

    case = load_case(args.case, args.overrides)
    if not case.spec.wave:
        raise UserError(f"case file {case.path} has no [[wave]]: calibrate sets a wave's parameters")
    frames = min(case.spec.output.interval, FRAME_INTERVAL)
    targets = parse_targets(args.targets, case, args.wave, frame_interval=frames)
    waves = load_waves(case)
    refuse_unreachable(targets, case, waves)
    pairs, checks = assign(targets, case, waves)
    if args.max_runs < 1:
        raise UserError(f"--max-runs {args.max_runs}: must be at least 1")
    out = Path(args.out or f"{case.name}_calibrated.toml")
    if out.is_dir() or not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise UserError(f"--out {out}: give a file name in an existing folder")
    folder = Path(args.runs) if args.runs else out.with_name(f"{out.stem}_runs")
    if args.source is not None:
        pairs = first_guess(args.source, pairs, args.backend, case, echo)
    runs = Runs(case, targets, args.backend, folder.resolve(), echo=echo)
    with _workers(args, echo, lambda pins: _refuse_too_big(runs, pairs, pins)) as (client, parallel, device):
        runs.client, runs.device = client, device
        problem = Problem(pairs, checks, runs, parallel=parallel, max_runs=args.max_runs)
        echo(f"calibrating {case.name} ({args.backend}): {', '.join(t.text for t in targets)}; moving "
             f"{', '.join(p.key for p in problem.parameters)}; runs in {folder}")  # fmt: skip
        outcome = search(problem)
    echo(f"{len(outcome.trials)} runs; the best:")
    for line in [*_table(targets, outcome.best), *_parameter_lines(problem, outcome.best)]:
        echo(line)
    if not outcome.reached:
        raise NotReached(f"the search ended after {len(outcome.trials)} runs (--max-runs {args.max_runs}) without "
                         f"meeting every target; the best run is {outcome.best.source}; raise --max-runs, widen a "
                         "tolerance (+-TOL) or start elsewhere (--set, --from)")  # fmt: skip
    unmet = [t for t in checks if not t.reached(outcome.best.achieved.get(t))]
    out.write_text(calibrated_toml(case, targets, outcome.best, args.overrides))
    echo(f"wrote {out}")
    for t in unmet:
        LOG.warning(f"--target {t.text!r} is only checked beside the others, and the calibrated case gives "
                    f"{t.show(outcome.best.achieved.get(t))}: give it alone to search for it (docs/calibrate.md)")
    return EXIT_OK
