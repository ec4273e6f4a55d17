"""One sweep member in a process of its own: ``python -m gridwaves.sweep.member CASE ...``.

The dask task starts this process with the worker's ``WARP_CACHE_PATH`` (and, on a local
GPU cluster, its ``CUDA_VISIBLE_DEVICES``) in the environment, so Warp is imported and
initialised here, fresh, and nowhere else. It runs the case exactly as ``gridwaves run``
does (``gridwaves.run.run_case``), then writes the status record (see
``gridwaves.sweep.status``) that the sweep reads: the outcome, and for an unstable run
the cause, time, step and place that ``SimulationUnstable`` reported.

Exit status 0 once the record is written, whatever the member's outcome.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import threading
import time
import traceback
from datetime import datetime, timezone

from .. import __version__
from ..errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, NotAvailable, SimulationUnstable, UserError
from ..logs import LOG, configure
from . import status as S

PARENT_POLL_S = 2.0


def _exit_with_parent():
    """End this process when the dask worker that started it goes away.

    A worker that is killed, or a local cluster that is closed, would otherwise leave
    its running members behind, still holding a GPU.
    """
    parent = os.getppid()

    def watch():
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent:
                os._exit(EXIT_INTERRUPTED)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def _now():
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def run_member(case_path, backend, device, out, status_path):
    """Run one member and write its status record.

    Args:
        case_path: the member's resolved case file (TOML).
        backend: ``grid`` or ``sph``.
        device: Warp device name, or None for the first GPU (else the CPU).
        out: the NetCDF file to write.
        status_path: the JSON record to write.

    Returns:
        The record written.
    """
    record = {"status": S.FAILED, "reason": "", "started": _now(), "host": platform.node(), "pid": os.getpid(),
              "gridwaves_version": __version__, "warp_cache": os.environ.get("WARP_CACHE_PATH"),
              "cuda_visible_devices": os.environ.get("CUDA_VISIBLE_DEVICES")}  # fmt: skip
    duration = None
    try:
        from ..case import load_case
        from ..device import device_description, resolve_device
        from ..run import run_case

        case = load_case(case_path)
        duration = case.spec.time.duration
        record["device"] = device_description(resolve_device(device))
        run_case(case, backend=backend, device=device, out_path=out, progress=False)
    except SimulationUnstable as exc:
        # run_case adds where the frames are kept; the record names the file anyway
        cause = exc.cause.removesuffix(f"; {out} keeps the frames written before")
        where = None if exc.location is None else [float(c) for c in exc.location]
        record.update(status=S.UNSTABLE, reason=cause,
                      unstable={"cause": cause, "time": exc.time, "step": exc.step, "location": where})
    except (UserError, NotAvailable) as exc:
        record.update(reason=str(exc))
    except Exception as exc:  # a bug: the traceback goes to the member's log, the sweep goes on
        traceback.print_exc()
        record.update(reason=f"internal error: {type(exc).__name__}: {exc} (traceback in the member's log)")
    else:
        record["status"] = None  # decided from the file below
    info = None if duration is None else S.inspect_output(out, duration, measure=True)
    if info is not None:
        record.update({k: v for k, v in info.items() if k != "complete"})
    if record["status"] is None:
        decided = S.outcome_of(info)
        if decided is None:
            record.update(status=S.FAILED, reason=f"the run ended but {out} does not reach the duration {duration:g} s")
        else:
            record["status"] = decided
    record["finished"] = _now()
    S.write_record(status_path, record)
    return record


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m gridwaves.sweep.member", description=__doc__.splitlines()[0])
    parser.add_argument("case", help="the member's case file (TOML)")
    parser.add_argument("--backend", required=True, choices=("grid", "sph"))
    parser.add_argument("--device", default=None, help="cpu, cuda:N (default: the first GPU, else the CPU)")
    parser.add_argument("--out", required=True, help="NetCDF file to write")
    parser.add_argument("--status", required=True, help="JSON status record to write")
    args = parser.parse_args(argv)
    configure()  # run_case's status lines go to the member's log
    _exit_with_parent()
    try:
        run_member(args.case, args.backend, args.device, args.out, args.status)
    except OSError as exc:  # the record itself could not be written
        LOG.error(f"cannot write {args.status}: {exc}")
        return EXIT_INTERNAL
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
