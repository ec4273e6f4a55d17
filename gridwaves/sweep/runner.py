"""Running a sweep on dask.distributed: ``gridwaves sweep SWEEP.toml``.

Each member is one dask task. The task starts the member in a fresh process,
``python -m gridwaves.sweep.member`` (which runs ``gridwaves.run.run_case``), and
waits for it. Why a process per member and not ``run_case`` in the worker itself:

- Warp is imported and initialised only in that process, with the environment the task
  gives it: ``WARP_CACHE_PATH`` (one kernel cache per worker, so workers that compile at
  the same time never share a cache directory) and the worker's ``CUDA_VISIBLE_DEVICES``
  (its GPU, which Warp then calls cuda:0; see ``gpus``). The dask worker never touches
  CUDA, so nothing depends on how dask starts its processes; the local cluster spawns
  them anyway (no fork after CUDA initialisation).
- A member that crashes the process (a segfault, a CUDA error that poisons the context,
  running out of memory) or runs past the sweep's timeout takes nothing down with it:
  the worker records it as failed and takes the next member.
- Every member starts from a clean device, and its GPU memory is returned when it ends.

The process costs a Python and Warp start-up per member (about a second with a warm
kernel cache), which the timings leave out: ``wall_per_simulated_second`` is measured
within the run.

Members already finished in the sweep folder (completed or broke, with a file that
reaches the case duration; unstable, with its file) are not run again, so an interrupted
sweep resumes where it stopped; failed members run again. The summary is rewritten
after every member.
"""

from __future__ import annotations

import contextlib
import logging
import os
import platform
import subprocess
import sys
import time
import uuid
from pathlib import Path

from ..device import process_kernel_cache
from ..errors import UserError
from ..logs import LOG
from . import status as S
from .gpus import pin_workers, probe_gpus, refusal, select_gpus
from .spec import load_sweep
from .summary import MEMBERS_DIR, SUMMARY_NAME, build_summary, member_paths, write_summary

# how long to wait for a scheduler (and for its first worker) before telling the user
CONNECT_TIMEOUT_S = 10
LOG_TAIL_LINES = 8


def worker_cache_dir(slot):
    """The Warp kernel cache of one worker slot, in ``sweep-workers`` (see
    ``process_kernel_cache``)."""
    return process_kernel_cache("sweep-workers", slot)


def _worker_slot():
    """The name of the dask worker running this task ("local" outside dask)."""
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return "local"


def _log_tail(path):
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return "(no log)"
    return " | ".join(line.strip() for line in lines[-LOG_TAIL_LINES:] if line.strip()) or "(empty log)"


def execute_member(task):
    """Run one member in its own process and return its status record (the dask task).

    Args:
        task: dict with ``id``, ``case``, ``output``, ``record``, ``log`` (paths),
            ``backend``, ``device`` (or None), ``timeout`` (s or None) and ``parameters``.

    Returns:
        The record, as also written to ``task["record"]``. Never raises for a member
        that goes wrong: that is a ``failed`` record.
    """
    slot = _worker_slot()
    env = dict(os.environ)
    env["WARP_CACHE_PATH"] = str(worker_cache_dir(slot))
    for name in ("output", "record"):
        Path(task[name]).unlink(missing_ok=True)  # a fresh start: the writer and the resume check see no old run
    record = None
    start = time.monotonic()
    if not Path(task["case"]).is_file():
        reason = (f"the member's case {task['case']} is not visible on worker {slot} ({platform.node()}); "
                  "the sweep folder must be on a filesystem the workers share")  # fmt: skip
    else:
        cmd = [sys.executable, "-m", "gridwaves.sweep.member", task["case"], "--backend", task["backend"],
               "--out", task["output"], "--status", task["record"]]  # fmt: skip
        if task["device"] is not None:
            cmd += ["--device", task["device"]]
        try:
            with open(task["log"], "w") as log:
                proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                      timeout=task["timeout"])  # fmt: skip
        except subprocess.TimeoutExpired:
            reason = f"ran past the sweep's timeout of {task['timeout']:g} s and was stopped"
        else:
            record = S.read_record(task["record"])
            reason = (f"the member process exited with status {proc.returncode} without a record; "
                      f"end of {task['log']}: {_log_tail(task['log'])}")  # fmt: skip
    if record is None:
        record = {"status": S.FAILED, "reason": reason}
        info = S.inspect_output(task["output"], task["duration"])
        if info is not None:
            record.update({k: v for k, v in info.items() if k != "complete"})
    record.update(member=task["id"], backend=task["backend"], parameters=task["parameters"], worker=slot,
                  duration=task["duration"], process_seconds=round(time.monotonic() - start, 3),
                  command=task["command"])  # fmt: skip
    S.write_record(task["record"], record)
    return record


def _cpu_count():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _plural(n, word):
    return f"{n} {word}{'s' if n != 1 else ''}"


def _local_placement(spec, gpus, workers):
    """The local cluster of a sweep: ``place_workers`` on the GPUs that the sweep file's
    ``device`` and ``--gpus`` allow.

    Args:
        spec: the ``SweepSpec`` (its ``device`` and ``workers_per_gpu``).
        gpus: ``--gpus`` (``all``, a count or a list), or None for every GPU found.
        workers: ``--workers``, or None.
    """
    if spec.device == "cpu":
        if gpus is not None:
            raise UserError(f"--gpus {gpus}: sweep file {spec.path} says device = \"cpu\"; set device = "
                            "\"cuda\" or \"auto\" there, or leave --gpus out")  # fmt: skip
        found = []
    else:
        found = probe_gpus(worker_cache_dir("probe"))
        if gpus is not None:
            found = select_gpus(gpus, found)
    if spec.device == "cuda" and not found:
        raise UserError(f"sweep file {spec.path}: device = \"cuda\" but Warp finds no CUDA device here; "
                        "use device = \"cpu\" or \"auto\"")  # fmt: skip
    return place_workers(found, workers, spec.workers_per_gpu)


def place_workers(gpus, workers=None, workers_per_gpu=1):
    """The local cluster to start: worker name -> its GPU (None for CPU workers), the
    members' device, and a description.

    Args:
        gpus: the GPUs to use (``Gpu`` list); empty for CPU workers.
        workers: worker count, or None: one per GPU times ``workers_per_gpu``, else one
            per CPU core.
        workers_per_gpu: workers sharing each GPU.
    """
    if gpus:
        pins = pin_workers(gpus, workers or len(gpus) * workers_per_gpu)
        used = len({gpu.id for gpu in pins.values()})  # fewer than found where --workers is smaller
        return pins, "cuda:0", f"{_plural(len(pins), 'worker')} on {_plural(used, 'GPU')}"
    # Warp runs a CPU kernel on one thread, so one member per core
    n = workers or _cpu_count()
    return {str(i): None for i in range(n)}, "cpu", _plural(n, "CPU worker")


@contextlib.contextmanager
def local_cluster(pins):
    """A client of a local cluster with one single-threaded worker per entry of ``pins``
    (``place_workers``), each with its GPU in ``CUDA_VISIBLE_DEVICES`` (see ``gpus``)."""
    import dask
    from distributed import Client, Nanny, Scheduler, SpecCluster

    def worker(name, gpu):
        env = {} if gpu is None else {"CUDA_VISIBLE_DEVICES": gpu.id}
        return {"cls": Nanny, "options": {"name": name, "nthreads": 1, "memory_limit": 0, "env": env,
                                          "silence_logs": logging.ERROR}}  # fmt: skip

    specs = {name: worker(name, gpu) for name, gpu in pins.items()}
    # the dashboard on dask's usual port (the next free one when taken): run_sweep prints its address
    scheduler = {"cls": Scheduler, "options": {"host": "127.0.0.1", "port": 0, "dashboard": True,
                                               "dashboard_address": ":8787"}}  # fmt: skip
    # spawn, not fork: the safe way whatever the parent has initialised (dask's default, made explicit)
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        cluster = SpecCluster(workers=specs, scheduler=scheduler, silence_logs=logging.ERROR)
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


@contextlib.contextmanager
def remote_cluster(scheduler):
    """A client of the dask scheduler at ``scheduler``, once it has a worker, and its description."""
    from distributed import Client

    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise UserError(f"--scheduler {scheduler}: cannot reach a dask scheduler there ({exc}); start one "
                        "with `dask scheduler` and workers with `dask worker ADDRESS --nthreads 1`, or leave "
                        "--scheduler out for a local cluster") from None  # fmt: skip
    try:
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            raise UserError(f"--scheduler {scheduler}: the scheduler has no workers; start them with "
                            f"`dask worker {scheduler} --nthreads 1` (one per GPU)") from None  # fmt: skip
        n = len(client.scheduler_info()["workers"])
        yield client, f"the dask cluster at {scheduler} ({_plural(n, 'worker')})"
    finally:
        client.close()


def _refuse(member, files, why):
    """The record of a member refused before it started."""
    record = {"status": S.FAILED, "reason": why, "member": member.id, "backend": member.backend,
              "parameters": member.parameters, "duration": member.case.spec.time.duration,
              "command": _command(member, files)}  # fmt: skip
    S.write_record(files["record"], record)
    return record


def _prepare_folder(out_dir, spec):
    try:
        (out_dir / MEMBERS_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out_dir}: cannot create the sweep folder: {exc.strerror or exc}") from None
    if not os.access(out_dir, os.W_OK):
        raise UserError(f"--out {out_dir}: the folder is not writable")
    (out_dir / "sweep.toml").write_text(spec.text)


def _command(member, files):
    """The ``gridwaves run`` command that repeats a member by hand."""
    return f"gridwaves run {files['case']} --backend {member.backend} --out {files['output']}"


def _line(done, total, member, record):
    seconds = record.get("process_seconds")
    took = f" ({seconds:.0f} s)" if seconds is not None else ""
    why = f": {record['reason']}" if record.get("reason") else ""
    return f"[{done}/{total}] {record['status']:<9} {member.label}{took}{why}"


def submit_member(client, member, files, device, timeout=None):
    """Submit one member to run on ``client``'s cluster (``execute_member``); returns its future.

    Args:
        client: a ``distributed.Client``.
        member: the ``Member``; its case file must be written already (``files["case"]``).
        files: its paths (``summary.member_paths``).
        device: the device its process runs on, or None (the first GPU, else the CPU).
        timeout: wall-clock limit of its process (s), or None.
    """
    task = {"id": member.id, "backend": member.backend, "device": device, "timeout": timeout,
            "parameters": member.parameters, "duration": member.case.spec.time.duration,
            "command": _command(member, files), **{k: str(v) for k, v in files.items()}}  # fmt: skip
    # a fresh key per submission: a long-lived scheduler must not answer with an old result
    key = f"gridwaves-member-{member.id}-{uuid.uuid4().hex[:8]}"
    return client.submit(execute_member, task, key=key, pure=False)


def _run_members(client, todo, spec, out_dir, device, records, summary_path, echo):
    """Submit the members to run, record each as it ends and rewrite the summary after each."""
    from distributed import as_completed

    futures = {}
    for m in todo:
        files = member_paths(out_dir, m)
        futures[submit_member(client, m, files, device, spec.timeout)] = (m, files)
    for done, future in enumerate(as_completed(futures), 1):
        m, files = futures[future]
        try:
            record = future.result()
        except Exception as exc:  # the worker died under it: record it and go on
            record = {"status": S.FAILED, "reason": f"its dask worker was lost ({type(exc).__name__}: {exc})",
                      "member": m.id, "backend": m.backend, "parameters": m.parameters}  # fmt: skip
            S.write_record(files["record"], record)
        records[m.id] = record
        write_summary(build_summary(spec, records, out_dir), summary_path)
        echo(_line(done, len(todo), m, record))


def run_sweep(path, scheduler=None, workers=None, out=None, overrides=(), gpus=None, echo=None):
    """Run a sweep file's members on dask.distributed and write its summary.

    Args:
        path: the sweep file (TOML, docs/sweeps.md).
        scheduler: address of a running dask scheduler (``tcp://host:8786``); None
            starts a local cluster: one worker per GPU (times the file's
            ``workers_per_gpu``), or one per CPU core when there is no GPU or the file
            says device = "cpu".
        workers: worker count of the local cluster (not with ``scheduler``).
        gpus: the local cluster's GPUs (``--gpus``): ``all``, a count ``N`` (the first
            N) or a list ``0,2``; one worker each (times ``workers_per_gpu``), pinned to
            it. None: every GPU found. Not with ``scheduler``.
        out: the sweep folder; default ``./<sweep name>``.
        overrides: ``KEY=VALUE`` texts added to the file's [set] (``--set``).
        echo: where progress lines go (default: the ``gridwaves`` logger, at INFO).

    Returns:
        Path of the summary (``summary.nc`` in the sweep folder).

    Raises:
        UserError: a bad sweep file, folder, worker count or GPU choice, or an unreachable
            scheduler.
    """
    echo = echo or LOG.info
    spec = load_sweep(path, overrides)
    if workers is not None and scheduler is not None:
        raise UserError("--workers sets the size of the local cluster; with --scheduler the cluster's own workers run "
                        "the members: give one or the other")  # fmt: skip
    if gpus is not None and scheduler is not None:
        raise UserError(f"--gpus {gpus} picks this machine's GPUs for a local cluster; with --scheduler each worker "
                        "uses the GPU in its own CUDA_VISIBLE_DEVICES (docs/sweeps.md): give one or the other")
    if workers is not None and workers < 1:
        raise UserError(f"--workers {workers}: must be at least 1")
    out_dir = Path(out).resolve() if out is not None else Path.cwd() / spec.name
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"--out {out_dir}: exists and is not a folder")
    summary_path = out_dir / SUMMARY_NAME
    runs = spec.unique_members()
    records, todo = {}, []
    for m in runs:
        files = member_paths(out_dir, m)
        record = S.read_record(files["record"])
        if S.is_finished(record, files["output"], m.case.spec.time.duration):
            records[m.id] = record
        else:
            records[m.id] = None
            todo.append(m)
    echo(f"sweep {spec.name}: {len(spec.members)} cells, {len(runs)} runs; "
         f"{len(runs) - len(todo)} finished before, {len(todo)} to run; folder {out_dir}")  # fmt: skip

    refused = {}
    if todo and scheduler is None:
        pins, device, what = _local_placement(spec, gpus, workers)
        pinned = {name: gpu for name, gpu in pins.items() if gpu is not None}
        # a member too big for a worker's GPU is refused now, not after its process has started
        refused = {m.id: why for m in todo if pinned and (why := refusal(m, pinned)) is not None}
    run_now = [m for m in todo if m.id not in refused]

    with contextlib.ExitStack() as stack:
        # the cluster first: an unreachable scheduler is reported before anything is written
        if run_now and scheduler is not None:
            client, what = stack.enter_context(remote_cluster(scheduler))
            device = {"auto": None, "cpu": "cpu", "cuda": "cuda"}[spec.device]
        elif run_now:
            client = stack.enter_context(local_cluster(pins))
            what = f"a local cluster of {what}"
        _prepare_folder(out_dir, spec)
        for m in runs:
            case_file, text = member_paths(out_dir, m)["case"], m.case.to_toml()
            if not case_file.is_file() or case_file.read_text() != text:
                case_file.write_text(text)
        for m in todo:
            if m.id in refused:
                records[m.id] = _refuse(m, member_paths(out_dir, m), refused[m.id])
                echo(f"refused before it started: {m.label}: {refused[m.id]}")
        write_summary(build_summary(spec, records, out_dir), summary_path)
        if run_now:
            echo(f"running on {what}")
            echo(f"dask dashboard: {client.dashboard_link}")
            _run_members(client, run_now, spec, out_dir, device, records, summary_path, echo)

    counts = {}
    for m in runs:
        status = (records[m.id] or {}).get("status", S.PENDING)
        counts[status] = counts.get(status, 0) + 1
    echo(f"sweep {spec.name}: " + ", ".join(f"{counts[s]} {s}" for s in S.STATUSES if s in counts)
         + f"; wrote {summary_path}")  # fmt: skip
    return summary_path
