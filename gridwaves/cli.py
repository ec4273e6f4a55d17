"""The ``gridwaves`` command line (also ``python -m gridwaves``).

Exit status: 0 ok, 1 internal error, 2 bad input, 3 simulation unstable, 130 interrupted,
141 the output pipe closed (as SIGPIPE would).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__
from .charts import CHARTS
from .errors import (EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, NotAvailable,
                     OutputError, SimulationUnstable, UserError)
from .logs import LOG, configure
from .shipped import shipped_names
from .solvers import BACKENDS

EXPORTS = ("usd", "vdb")


def _writable_output(path, what="--out"):
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{what} {path}: is a directory; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"{what} {path}: folder {parent} does not exist")
    import os

    if not os.access(parent, os.W_OK):
        raise UserError(f"{what} {path}: folder {parent} is not writable")
    return path


def _case_args(p):
    p.add_argument("case", help="case file (TOML), e.g. cases/plunging_2d.toml, or a shipped case's name (plunging_2d)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case value, e.g. --set domain.cell_size=0.02 --set wave.0.height=0.3")  # fmt: skip


def build_parser():
    parser = argparse.ArgumentParser(
        prog="gridwaves",
        description="Controllable swells and breaking waves: a FLIP/level-set grid solver and an SPH solver in Warp.",
    )
    parser.add_argument("--version", action="version", version=f"gridwaves {__version__}")
    # every command takes -q / -v, after its name as users type them
    chatter = argparse.ArgumentParser(add_help=False)
    loud = chatter.add_mutually_exclusive_group()
    loud.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const="quiet", default="normal",
                      help="only warnings and errors (no progress bar)")  # fmt: skip
    loud.add_argument("-v", "--verbose", dest="verbosity", action="store_const", const="verbose",
                      help="debug lines as well")  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, **kwargs):
        return sub.add_parser(name, parents=[chatter], **kwargs)

    p = command("run", help="simulate a case and write a NetCDF file")
    _case_args(p)
    p.add_argument("--backend", choices=BACKENDS, default="grid", help="solver (default: grid)")
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the first GPU, else the CPU)")
    p.add_argument("--out", default=None, help="output file (default: <case name>_<backend>.nc here)")
    p.add_argument("--no-preview", dest="preview", action="store_false",
                   help="draw no previews (default: PNGs in <out stem>_preview/ and an animation <out stem>.gif)")
    p.add_argument("--preview-every", type=int, default=None, metavar="N",
                   help="frames between previews (default: about 40 previews in a run)")
    p.add_argument("--export-mesh", action="store_true",
                   help="write the free surface of every frame as a PLY mesh in <out stem>_mesh/")
    p.add_argument("--export-particles", action="store_true",
                   help="write the particles of every frame as PLY in <out stem>_particles/")
    p.add_argument("--export", action="append", choices=EXPORTS, default=[],
                   help="render caches, written as frames come: usd (one animated stage <out stem>.usdc: surface "
                        "with velocities, particles, solids), vdb (<out stem>_vdb/: the level set as NanoVDB)")  # fmt: skip
    p.add_argument("--control", default=None, metavar="FILE",
                   help="live control: re-read the [[wave]] tables of FILE whenever it changes and use them from "
                        "the next step (created from the case when missing); writes <out stem>_replay.toml")  # fmt: skip
    p.add_argument("--checkpoint-every", type=int, default=0, metavar="N",
                   help="write the full solver state to <out stem>.checkpoint.npz every N frames (default: only "
                        "when interrupted)")  # fmt: skip
    p.add_argument("--resume", default=None, metavar="CHECKPOINT",
                   help="continue a run from its checkpoint, appending to its output file (same case and --set)")
    p.add_argument("--on-unstable", choices=("stop", "retry"), default="stop",
                   help="stop (exit 3), or retry from the last frame with half the time step (default: stop)")
    p.add_argument("--max-retries", type=int, default=3, metavar="N", help="retries in a row before stopping")
    p.add_argument("--allow-cpu-fallback", action="store_true",
                   help="run on the CPU, saying so, when --device asks for a GPU and there is none")
    p.add_argument("--overwrite", action="store_true",
                   help="replace --out even when it is not an output of this case (default: refuse)")

    p = command("check", help="validate a case and print its resolved and derived parameters")
    _case_args(p)

    p = command("forces", help="draw a case's wave forces at one time (PNG)")
    _case_args(p)
    p.add_argument("--time", type=float, default=None, help="simulated time to draw (s); default: half the duration")
    p.add_argument("--out", default=None, help="PNG file (default: <case name>_forces.png here)")

    p = command("bench", help="time a backend's phases, or a case's steps, on a device; print them, write JSON")
    p.add_argument("--backend", choices=BACKENDS, default="grid")
    p.add_argument("--size", type=int, default=64, help="grid: cells per side (default 64)")
    p.add_argument("--dim", type=int, choices=(2, 3), default=3, help="grid: 2D or 3D (default 3)")
    p.add_argument("--particles", type=int, default=100_000, help="sph: particle count (default 100000)")
    p.add_argument("--steps", type=int, default=20, help="timed steps (default 20)")
    p.add_argument("--pressure-solver", choices=("mgpcg", "amg"), default=None, help="grid: force a pressure solver")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value of the benchmark case or of --case, e.g. --set grid.narrow_band=off")  # fmt: skip
    p.add_argument("--case", default=None, metavar="CASE",
                   help="time this case file's steps from --from instead of the flat-water benchmark; --size, --dim "
                        "and --particles do not apply (docs/bench.md)")  # fmt: skip
    p.add_argument("--from", dest="start", type=float, default=None, metavar="T",
                   help="with --case: simulated time to start timing at, s (default: the first wave's breaking "
                        "time, else half the duration)")  # fmt: skip
    p.add_argument("--profile", action="store_true",
                   help="CUDA only: also time every kernel launch of --steps more steps (Warp's activity timing)")
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the first GPU, else the CPU)")
    p.add_argument("--json", default=None,
                   help="JSON file (default: bench_<backend>_<size, particles or case name>.json here)")

    p = command("compare", help="compare two runs of one case: metrics (JSON), a summary and figures")
    p.add_argument("a", help="first output file (NetCDF)")
    p.add_argument("b", help="second output file (NetCDF), a run of the same case")
    p.add_argument("--out", required=True, help="folder for metrics.json, summary.md and the figures (created if missing)")
    p.add_argument("--allow-different-cases", action="store_true",
                   help="compare files whose cases differ beyond [grid] and [sph]")  # fmt: skip

    p = command("sweep", help="run a parameter sweep on dask.distributed and write its summary (docs/sweeps.md)")
    p.add_argument("sweep", help="sweep file (TOML), e.g. cases/sweeps/dam_break_resolution.toml")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running dask scheduler, e.g. tcp://host:8786 (default: a local cluster)")  # fmt: skip
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local cluster size (default: one worker per GPU, else one per CPU core)")  # fmt: skip
    p.add_argument("--gpus", default=None, metavar="all|N|LIST",
                   help="local cluster: one worker per GPU, pinned to it: all, the first N, or a list such as 0,2 "
                        "(default: every GPU found)")  # fmt: skip
    p.add_argument("--out", default=None, metavar="DIR", help="sweep folder (default: ./<sweep name>)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="add to the sweep file's [set], e.g. --set domain.cell_size=0.04 (not a swept key)")  # fmt: skip

    p = command("calibrate", help="find wave parameters whose runs meet targets (crest height, speed, breaking), "
                                  "write the calibrated case (docs/calibrate.md)",
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_calibrate_epilog())  # fmt: skip
    _case_args(p)
    p.add_argument("--target", dest="targets", action="append", default=[], metavar="TARGET",
                   help="what the water should do, [WAVE:]QUANTITY=VALUE[+-TOL][@x=X]; repeat for several")
    p.add_argument("--wave", default="0", metavar="N",
                   help="the wave (number or name) of targets naming none (default 0)")
    p.add_argument("--from", dest="source", default=None, metavar="SWEEP_DIR",
                   help="a response-map sweep folder whose summary gives the first guess")
    p.add_argument("--backend", choices=BACKENDS, default="grid", help="solver of the runs (default: grid)")
    p.add_argument("--device", default=None, help="cpu or cuda; with --workers 1 also cuda:N (default: the first GPU, "
                   "else the CPU)")  # fmt: skip
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local cluster size; 1 runs here (default: one worker per GPU, else one per CPU core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--gpus", default=None, metavar="all|N|LIST",
                   help="local cluster: one worker per GPU, pinned to it: all, the first N, or a list such as 0,2")
    p.add_argument("--max-runs", type=int, default=12, metavar="N", help="the most short runs (default 12)")
    p.add_argument("--out", default=None, metavar="FILE", help="calibrated case (default: <case name>_calibrated.toml)")
    p.add_argument("--runs", default=None, metavar="DIR",
                   help="folder of the short runs, kept; a second calibration reuses them (default: <out stem>_runs)")

    p = command("sweep-workers", help="start this host's dask workers for gridwaves sweep --scheduler, "
                                      "one per GPU, each pinned to it (docs/sweeps.md)")  # fmt: skip
    p.add_argument("address", metavar="ADDRESS", help="the dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--gpus", default="all", metavar="all|N|LIST",
                   help="which GPUs: all (default), the first N, or a list such as 0,2")

    p = command("chart", help="draw a sweep's chart (PNG) and write its data (CSV) into the sweep folder")
    p.add_argument("chart", choices=CHARTS, help="which chart")
    p.add_argument("sweep_dir", metavar="SWEEP_DIR", help="sweep folder written by gridwaves sweep")

    p = command("studio", help="edit the waves of a case in the browser while it runs (docs/studio.md)")
    _case_args(p)
    p.add_argument("--backend", choices=BACKENDS, default="grid", help="solver (default: grid)")
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the first GPU, else the CPU)")
    p.add_argument("--port", type=int, default=8080, help="port of the page (default 8080; the next free one if busy)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1, this machine only; see docs/studio.md for SSH)")

    p = command("schema", help="print the case file format (markdown, or JSON Schema with --json)")
    p.add_argument("--json", action="store_true", help="JSON Schema (draft 2020-12) for editors' validation")

    p = command("postprocess", help="run a shipped postprocess script by name, e.g. eta_xt FILE.nc")
    p.add_argument("script", help=f"one of: {', '.join(shipped_names('postprocess'))}")
    p.add_argument("script_args", nargs=argparse.REMAINDER, metavar="ARGS", help="the script's own arguments")
    return parser


def _calibrate_epilog():
    from .calibrate.targets import QUANTITIES, SYNTAX

    lines = [f"targets: {SYNTAX}"]
    lines += [f"  {q.name:<13} {q.what}" + (f" ({q.units})" if q.units else "") for q in QUANTITIES.values()]
    lines += ["  WAVE: the wave's number or name; +-TOL: how close counts (default: the quantity's own);",
              "  @x=X: where a crest height is read (m). Examples:",
              "  gridwaves calibrate plunging_2d --target crest_height=0.15@x=2.0",
              "  gridwaves calibrate plunging_2d --target break_x=3.0 --target break_t=1.6 --gpus all"]  # fmt: skip
    return "\n".join(lines)


def cmd_calibrate(args):
    from .calibrate.commands import main_calibrate

    return main_calibrate(args, echo=LOG.info)


def cmd_schema(args):
    if args.json:
        import json

        from .case import schema_json

        print(json.dumps(schema_json(), indent=2))
    else:
        from .case import schema_markdown

        print(schema_markdown())
    return EXIT_OK


def cmd_postprocess(args):
    import runpy

    from .shipped import find_postprocess

    script = find_postprocess(args.script)
    argv = sys.argv
    sys.argv = [str(script), *args.script_args]
    try:
        runpy.run_path(str(script), run_name="__main__")
    except SystemExit as exc:  # argparse's exit status, or a script's sys.exit("error: ...") on bad input
        if isinstance(exc.code, str):
            LOG.error(f"{args.script}: {exc.code}")
            return EXIT_BAD_INPUT
        return exc.code or EXIT_OK
    finally:
        sys.argv = argv
    return EXIT_OK


def cmd_check(args):
    from .case import load_case
    from .describe import describe_case

    case = load_case(args.case, args.overrides)
    print(describe_case(case))
    return EXIT_OK


def cmd_forces(args):
    from .case import load_case
    from .figures.forces import draw_forces

    case = load_case(args.case, args.overrides)
    t = case.spec.time.duration / 2 if args.time is None else args.time
    if not 0 <= t < float("inf"):
        raise UserError(f"--time {t}: must be a time >= 0 s")
    out = _writable_output(args.out or f"{case.name}_forces.png")
    draw_forces(case, t, out)
    LOG.info(f"wrote {out} (forces at t = {t:g} s)")
    return EXIT_OK


def cmd_run(args):
    from .case import load_case

    case = load_case(args.case, args.overrides)
    out = _writable_output(args.out or f"{case.name}_{args.backend}.nc")
    if args.preview_every is not None and args.preview_every < 1:
        raise UserError(f"--preview-every {args.preview_every}: must be at least 1 (frames)")
    if args.control is not None:
        _writable_output(args.control, "--control")
    if args.checkpoint_every < 0 or args.max_retries < 0:
        raise UserError("--checkpoint-every and --max-retries must be >= 0")
    if args.resume is not None and not Path(args.out or out).exists():
        raise UserError(f"--resume: output file {out} not found; give the interrupted run's file with --out")
    from .case_checks import case_warnings

    for note in case_warnings(case):
        LOG.warning(note)
    from .output.guard import OutputLock, check_target
    from .run import Interrupted, run_case

    try:
        with OutputLock(out):
            check_target(out, case, overwrite=args.overwrite or args.resume is not None)  # a resume appends
            run_case(case, backend=args.backend, device=args.device, out_path=out, previews=args.preview,
                     preview_every=args.preview_every, export_mesh=args.export_mesh,
                     export_particles=args.export_particles, exports=args.export, control=args.control,
                     checkpoint_every=args.checkpoint_every, resume=args.resume, on_unstable=args.on_unstable,
                     max_retries=args.max_retries, allow_cpu_fallback=args.allow_cpu_fallback,
                     progress=args.verbosity != "quiet")  # fmt: skip
    except Interrupted as exc:
        LOG.warning(f"{exc}; {out} holds every frame so far. {_resume_command(args, out, exc.checkpoint)}")
        return EXIT_INTERRUPTED
    except OutputError as exc:
        if exc.checkpoint is None:
            raise
        LOG.error(f"error: {exc}\ngridwaves: the state at that frame is saved. Once the cause is fixed, "
                  f"{_resume_command(args, out, exc.checkpoint)}")  # fmt: skip
        return EXIT_BAD_INPUT
    return EXIT_OK


def _resume_command(args, out, checkpoint):
    from shlex import quote

    sets = "".join(f" --set {quote(o)}" for o in args.overrides)
    device = "" if args.device is None else f" --device {quote(args.device)}"
    return (f"Resume with:\n  gridwaves run {quote(args.case)} --backend {args.backend}{device} "
            f"--out {quote(str(out))} --resume {quote(str(checkpoint))}{sets}")  # fmt: skip


def cmd_bench(args):
    import json

    from .device import resolve_device

    if args.steps < 1:
        raise UserError(f"--steps {args.steps}: must be at least 1")
    if args.start is not None and args.case is None:
        raise UserError("--from: only with --case (the flat-water benchmark starts at t = 0)")
    if args.case is None and args.backend == "grid" and args.size < 8:
        raise UserError(f"--size {args.size}: must be at least 8 cells per side")
    if args.case is None and args.backend == "sph" and args.particles < 1000:
        raise UserError(f"--particles {args.particles}: must be at least 1000")
    if args.case is None and args.backend == "sph" and args.overrides:
        raise UserError("--set: the SPH benchmark's dam break takes no overrides; time a case of yours with --case")
    case = None
    if args.case is not None:
        from .case import load_case

        solver = [f'grid.pressure_solver="{args.pressure_solver}"'] if args.pressure_solver else []
        case = load_case(args.case, solver + args.overrides)
    label = case.name if case else f"{args.dim}d_{args.size}" if args.backend == "grid" else str(args.particles)
    out = _writable_output(args.json or f"bench_{args.backend}_{label}.json", "--json")
    device = resolve_device(args.device)
    if args.profile:
        from .profiling import require_cuda

        require_cuda(device)
    if case is not None:
        from .scene_bench import bench_scene, format_report

        result = bench_scene(case, args.backend, device, start=args.start, steps=args.steps, profile=args.profile)
        result["set"] = list(args.overrides)
        print(format_report(result))
    elif args.backend == "grid":
        from .grid.bench import bench_grid, format_report

        result = bench_grid(args.size, device, dim=args.dim, steps=args.steps, pressure_solver=args.pressure_solver,
                            overrides=args.overrides, profile=args.profile)  # fmt: skip
        print(format_report(result))
    else:
        from .sph.bench import bench_sph

        result = bench_sph(args.particles, device, steps=args.steps, profile=args.profile)
        print(json.dumps({k: v for k, v in result.items() if k != "profile"}, indent=2))
        if "profile" in result:
            from .profiling import format_report

            print(format_report(result["profile"]))
        if result["health"] is not None:
            LOG.warning(f"the benchmark's dam break went bad ({result['health']}); its times are not a measurement "
                        "of a healthy run")  # fmt: skip
    out.write_text(json.dumps(result, indent=2))
    LOG.info(f"wrote {out}")
    return EXIT_OK


def cmd_studio(args):
    from .case import load_case

    case = load_case(args.case, args.overrides)
    if not 0 < args.port < 65536:
        raise UserError(f"--port {args.port}: expected a port number from 1 to 65535")
    try:
        from .studio.app import serve
    except ModuleNotFoundError as exc:
        raise NotAvailable(f"the studio needs {exc.name}: pip install -e . installs it") from None
    serve(case, backend=args.backend, device=args.device, host=args.host, port=args.port)
    return EXIT_OK


def cmd_compare(args):
    from .analysis.compare import compare_files

    metrics = compare_files(args.a, args.b, args.out, allow_different_cases=args.allow_different_cases)
    print((Path(args.out) / "summary.md").read_text())
    LOG.info(f"wrote {args.out}: metrics.json, summary.md, {', '.join(metrics['figures'])}")
    return EXIT_OK


def cmd_sweep(args):
    from .sweep.commands import main_sweep

    return main_sweep(args)


def cmd_sweep_workers(args):
    from .sweep.commands import main_sweep_workers

    return main_sweep_workers(args)


def cmd_chart(args):
    from .charts import draw_chart

    png = draw_chart(args.chart, args.sweep_dir)
    LOG.info(f"wrote {png} and its data {png.with_suffix('.csv')}")
    return EXIT_OK


COMMANDS = {
    "studio": cmd_studio, "sweep": cmd_sweep, "sweep-workers": cmd_sweep_workers, "chart": cmd_chart,
    "calibrate": cmd_calibrate,
    "bench": cmd_bench, "compare": cmd_compare, "run": cmd_run, "check": cmd_check, "forces": cmd_forces,
    "schema": cmd_schema, "postprocess": cmd_postprocess,
}


def main(argv=None):
    args = build_parser().parse_args(argv)
    configure(args.verbosity)
    try:
        return COMMANDS[args.command](args)
    except UserError as exc:
        LOG.error(f"error: {exc}")
        return exc.exit_status
    except (SimulationUnstable, NotAvailable) as exc:
        LOG.error(str(exc))
        return exc.exit_status
    except KeyboardInterrupt:
        LOG.error("interrupted")
        return EXIT_INTERRUPTED
    except MemoryError as exc:
        # a case too big for the host that no estimate caught before it was allocated
        LOG.error(f"error: the host ran out of memory ({exc or 'MemoryError'}); make domain.cell_size or "
                  "sph.spacing larger, or run on a machine with more memory")  # fmt: skip
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        # the reader of the output went away (`gridwaves check CASE | head`): stop without
        # a word, as a C tool stopped by SIGPIPE does; stdout goes to /dev/null so that
        # Python's final flush does not complain either
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except Exception:
        LOG.error("internal error (a bug in gridwaves; please report it with the traceback below)", exc_info=True)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
