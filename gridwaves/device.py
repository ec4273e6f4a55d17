"""Warp start-up and device choice, kept at the edge of the program."""

from __future__ import annotations

import contextlib
import os
import platform
import re
from pathlib import Path

from .errors import UserError


@contextlib.contextmanager
def _quiet_stderr():
    # Warp's native library prints a warning on machines without a CUDA driver;
    # that is the normal case on a CPU machine, so keep it off the user's terminal.
    try:
        fd = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


def init_warp():
    """Import and initialise Warp once, quietly; returns the module."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    with _quiet_stderr():
        wp.init()  # a no-op once initialised
    return wp


def process_kernel_cache(group: str, slot: str) -> Path:
    """A Warp kernel cache of its own for one of several processes that compile at once
    (Warp's docs: such processes must not share a cache directory).

    Under ``$WARP_CACHE_PATH`` when that is set, else under ``~/.cache/gridwaves``
    (``$XDG_CACHE_HOME`` honoured), in ``<group>/<host>-<slot>``. It outlives the
    process, so the next one in the same slot starts with compiled kernels.
    """
    root = os.environ.get("WARP_CACHE_PATH")
    if root is None:
        root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "gridwaves"
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", f"{platform.node()}-{slot}")
    return Path(root) / group / name


def resolve_device(name: str | None):
    """The Warp device to run on.

    Args:
        name: "cpu", "cuda", "cuda:N" or None (the first GPU when there is one, else the CPU).

    Raises:
        UserError: a GPU was asked for and there is none, or the name is not a device.
    """
    wp = init_warp()
    if name is None or name == "auto":
        return wp.get_device("cuda:0" if wp.get_cuda_device_count() > 0 else "cpu")
    if name == "cuda":
        name = "cuda:0"
    if name.startswith("cuda"):
        n = wp.get_cuda_device_count()
        if n == 0:
            raise UserError(
                f"--device {name}: this machine has no CUDA device (Warp found no NVIDIA driver); use --device cpu"
            )
        try:
            index = int(name.split(":", 1)[1])
        except ValueError:
            raise UserError(f"--device {name}: expected cuda:N, e.g. cuda:0") from None
        if not 0 <= index < n:
            raise UserError(f"--device {name}: there are {n} CUDA device(s), cuda:0 to cuda:{n - 1}")
        return wp.get_device(name)
    if name != "cpu":
        raise UserError(f"--device {name}: expected cpu, cuda or cuda:N")
    return wp.get_device("cpu")


def available_memory(device) -> int:
    """Free memory (bytes) of a Warp device: the GPU's free memory, or the host's available RAM."""
    if device.is_cuda:
        return int(device.free_memory)
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 0  # unknown: the check is skipped


def memory_refusal(needed, free, where, what):
    """The message refusing a run whose estimate does not fit, with both numbers; None when it fits.

    Args:
        needed: the estimate (bytes).
        free: the memory it may use (bytes); 0 when unknown, which passes.
        where: the device, for the message.
        what: the run, for the message.
    """
    if free and needed > 0.9 * free:  # headroom for what the estimate does not count
        return (f"{what} needs about {_size(needed)} on {where}, which has {_size(free)} free; "
                "make domain.cell_size (or sph.spacing) larger, or use a bigger device")
    return None


def _size(n):
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"


def check_memory(needed, device, what):
    """Refuse a run whose estimate does not fit, with both numbers (exit status 2)."""
    message = memory_refusal(needed, available_memory(device), device_description(device), what)
    if message is not None:
        raise UserError(message)


def device_description(device) -> str:
    """A human name for a Warp device, e.g. 'cuda:0 (NVIDIA H100 80GB HBM3)'."""
    if device.is_cuda:
        return f"{device.alias} ({device.name})"
    import platform

    return f"cpu ({platform.processor() or platform.machine()})"
