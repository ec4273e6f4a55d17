"""The GPUs of a local sweep: which ones (``--gpus``), which worker has which, what fits.

Each local worker is pinned to one GPU by ``CUDA_VISIBLE_DEVICES`` in its own
environment (the dask Nanny sets it before the worker starts), and its member processes
inherit it. Why the variable and not Warp's device choice (``--device cuda:N``): a
member then sees one GPU only, as ``cuda:0``, so neither its kernels, its memory nor a
CUDA context of its own can land on another card, and a worker on another host is
pinned the same way by starting it with the variable set: ``gridwaves sweep-workers``
(``start_pinned_workers``) does that for each GPU of its host (docs/sweeps.md).

The sweep's own process never initialises CUDA: ``probe_gpus`` asks Warp in a
short-lived child.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from dataclasses import dataclass

from ..device import memory_refusal
from ..errors import UserError
from ..solvers import estimate_memory

PROBE = """import json
from gridwaves.device import init_warp
wp = init_warp()
print(json.dumps([{"name": d.name, "free": int(d.free_memory)} for d in wp.get_cuda_devices()]))
"""


@dataclass(frozen=True)
class Gpu:
    """One GPU of this machine.

    Attributes:
        id: its ``CUDA_VISIBLE_DEVICES`` entry (an index, or a UUID where the sweep's own
            environment lists UUIDs).
        name: the card, e.g. ``NVIDIA H100 80GB HBM3``.
        free: free memory (bytes) when the sweep started.
    """

    id: str
    name: str
    free: int


def probe_gpus(cache_dir):
    """This machine's GPUs, in Warp's order (``cuda:0`` first), found in a child process.

    Args:
        cache_dir: the child's Warp kernel cache.

    Raises:
        UserError: Warp could not be started to count them.
    """
    env = dict(os.environ, WARP_CACHE_PATH=str(cache_dir))
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=300)
    lines = proc.stdout.strip().splitlines()
    try:
        found = json.loads(lines[-1]) if proc.returncode == 0 and lines else None
    except json.JSONDecodeError:
        found = None
    if found is None:
        raise UserError(f"could not count this machine's GPUs with Warp (exit status {proc.returncode}: "
                        f"{proc.stderr.strip()[-300:]}); set device = \"cpu\" in the sweep file to use the CPU")
    # Warp's cuda:i is the i-th entry of CUDA_VISIBLE_DEVICES when that is set
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    ids = [v.strip() for v in visible.split(",") if v.strip()] if visible else [str(i) for i in range(len(found))]
    return [Gpu(i, d["name"], d["free"]) for i, d in zip(ids, found)]


def select_gpus(choice, gpus):
    """The GPUs that ``--gpus CHOICE`` picks.

    Args:
        choice: ``all``; a count ``N`` (the first N); or a comma-separated list of device
            numbers as Warp counts them here (``0,2``; ``3,`` for GPU 3 alone).
        gpus: this machine's GPUs, from ``probe_gpus``.

    Raises:
        UserError: no GPUs, or a choice that is not one of the forms above or names a
            GPU this machine does not have.
    """
    n = len(gpus)
    if n == 0:
        raise UserError(f"--gpus {choice}: Warp finds no CUDA device on this machine; leave --gpus out to run on "
                        "the CPU")  # fmt: skip
    have = f"this machine has {n} GPU{'s' if n != 1 else ''}, numbered 0 to {n - 1}"
    text = choice.strip()
    if text == "all":
        return list(gpus)
    if "," not in text:
        if not text.isdigit() or not 1 <= int(text) <= n:
            raise UserError(f"--gpus {choice}: expected all, a count from 1 to {n}, or a list such as 0,1 ({have})")
        return list(gpus[: int(text)])
    entries = [e.strip() for e in text.split(",") if e.strip()]
    if not entries or not all(e.isdigit() for e in entries):
        raise UserError(f"--gpus {choice}: a list is device numbers separated by commas, e.g. 0,2 ({have})")
    numbers = [int(e) for e in entries]
    if len(set(numbers)) != len(numbers):
        raise UserError(f"--gpus {choice}: a GPU is listed twice")
    bad = [k for k in numbers if k >= n]
    if bad:
        raise UserError(f"--gpus {choice}: there is no GPU {bad[0]} ({have})")
    return [gpus[k] for k in numbers]


def pin_workers(gpus, workers):
    """Worker name -> its GPU, the GPUs dealt out in turn (``workers`` may exceed their count).

    The name says the GPU (``gpu1``, or ``gpu1.0``, ``gpu1.1`` where workers share it), so
    the summary's ``worker`` reads as a placement too.
    """
    shares = {g.id: 0 for g in gpus}
    for i in range(workers):
        shares[gpus[i % len(gpus)].id] += 1
    pins, seen = {}, {g.id: 0 for g in gpus}
    for i in range(workers):
        gpu = gpus[i % len(gpus)]
        name = f"gpu{gpu.id}" if shares[gpu.id] == 1 else f"gpu{gpu.id}.{seen[gpu.id]}"
        seen[gpu.id] += 1
        pins[name] = gpu
    return pins


def refusal(member, pins):
    """Why ``member`` cannot run on every worker's GPU, with its estimate; None when it fits.

    Any worker may take any member, so the member must fit the worker with the least GPU
    memory: its card's free memory shared among the workers pinned to that card.
    """
    needed = estimate_memory(member.case, member.backend)
    if needed is None:
        return None  # the backend gives no estimate; its own check runs when the member starts
    per_gpu = {}
    for gpu in pins.values():
        per_gpu[gpu] = per_gpu.get(gpu, 0) + 1
    gpu, sharing = min(per_gpu.items(), key=lambda item: item[0].free // item[1])
    where = f"GPU {gpu.id} ({gpu.name})" + (f" shared by {sharing} workers" if sharing > 1 else "")
    return memory_refusal(needed, gpu.free // sharing, where, f"the {member.backend} backend for this member")


def start_pinned_workers(address, pins):
    """Start one single-threaded ``dask worker`` per entry of ``pins``, connected to the
    scheduler at ``address``, each with its GPU in ``CUDA_VISIBLE_DEVICES``.

    The workers are named ``<host>-<pin name>`` (names are unique per scheduler).

    Returns:
        The worker processes (``subprocess.Popen``), running.
    """
    host = platform.node()
    procs = []
    for name, gpu in pins.items():
        cmd = [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--nworkers", "1",
               "--name", f"{host}-{name}", "--no-dashboard"]  # fmt: skip
        env = dict(os.environ, CUDA_VISIBLE_DEVICES=gpu.id)
        procs.append(subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL))
    return procs
