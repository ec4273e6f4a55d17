"""The ``gridwaves`` command line (also ``python -m gridwaves``).

Exit status: 0 ok, 1 internal error, 2 bad input, 3 simulation unstable, 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from . import __version__
from .errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, NotAvailable, SimulationUnstable, UserError

BACKENDS = ("grid", "sph")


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
    p.add_argument("case", help="case file (TOML), e.g. cases/plunging_2d.toml")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case value, e.g. --set domain.cell_size=0.02 --set wave.0.height=0.3")  # fmt: skip


def build_parser():
    parser = argparse.ArgumentParser(
        prog="gridwaves",
        description="Controllable swells and breaking waves: a FLIP/level-set grid solver and an SPH solver in Warp.",
    )
    parser.add_argument("--version", action="version", version=f"gridwaves {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="simulate a case and write a NetCDF file")
    _case_args(p)
    p.add_argument("--backend", choices=BACKENDS, default="grid", help="solver (default: grid)")
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the first GPU, else the CPU)")
    p.add_argument("--out", default=None, help="output file (default: <case name>_<backend>.nc here)")

    p = sub.add_parser("check", help="validate a case and print its resolved and derived parameters")
    _case_args(p)

    p = sub.add_parser("forces", help="draw a case's wave forces at one time (PNG)")
    _case_args(p)
    p.add_argument("--time", type=float, default=None, help="simulated time to draw (s); default: half the duration")
    p.add_argument("--out", default=None, help="PNG file (default: <case name>_forces.png here)")

    sub.add_parser("schema", help="print the case file format (markdown)")
    return parser


def cmd_schema(args):
    from .case import schema_markdown

    print(schema_markdown())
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
    if t < 0:
        raise UserError(f"--time {t}: must be >= 0 s")
    out = _writable_output(args.out or f"{case.name}_forces.png")
    draw_forces(case, t, out)
    print(f"wrote {out} (forces at t = {t:g} s)")
    return EXIT_OK


def cmd_run(args):
    from .case import load_case

    case = load_case(args.case, args.overrides)
    out = _writable_output(args.out or f"{case.name}_{args.backend}.nc")
    from .simulation import run_case

    run_case(case, backend=args.backend, device=args.device, out_path=out)
    return EXIT_OK


COMMANDS = {"run": cmd_run, "check": cmd_check, "forces": cmd_forces, "schema": cmd_schema}


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except UserError as exc:
        print(f"gridwaves: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except SimulationUnstable as exc:
        print(f"gridwaves: {exc}", file=sys.stderr)
        return exc.exit_status
    except NotAvailable as exc:
        print(f"gridwaves: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("gridwaves: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:
        traceback.print_exc()
        print("gridwaves: internal error (a bug in gridwaves; please report it with the lines above)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
