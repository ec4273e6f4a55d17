"""One run per output file, and no output written over a file that is not one.

``OutputLock`` holds ``<out>.lock`` beside the output file for the whole run: an
exclusive ``flock`` on it, and in it the holder's pid, host, start time and command,
so that a second run on the same ``--out`` is refused with a message naming the
first. The kernel drops the ``flock`` when its process dies, however it dies, so the
lock of a killed run is taken over by the next one without anyone deleting a file.

``check_target`` refuses an ``--out`` that is the case file, or an existing file that
is not an output of the same case, unless the user said ``--overwrite``.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import socket
import sys
from pathlib import Path

from ..errors import UserError


def lock_path(out):
    """``<out>.lock``, beside the output file."""
    out = Path(out)
    return out.with_name(out.name + ".lock")


class OutputLock:
    """The lock of one output file, as a context manager.

    Raises:
        UserError: another live run holds it (its pid, host and command are named).
    """

    def __init__(self, out):
        self.out = Path(out)
        self.path = lock_path(out)
        self._fd = None

    def __enter__(self):
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise UserError(f"--out {self.out}: cannot create its lock file {self.path}: "
                                f"{exc.strerror or exc}") from None  # fmt: skip
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                os.close(fd)
                raise UserError(f"--out {self.out}: another run is writing it ({holder}); wait for it to end, "
                                "or give this run another --out") from None  # fmt: skip
            # the last holder may have removed the file between our open and our lock:
            # a lock on a file no longer at the path guards nothing
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        started = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": started,
                "command": " ".join(["gridwaves", *sys.argv[1:]])}  # fmt: skip
        os.ftruncate(fd, 0)
        os.write(fd, (json.dumps(info) + "\n").encode())
        self._fd = fd
        return self

    def __exit__(self, *exc):
        # removed while still held, so the next run never locks a file on its way out
        self.path.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None


def _read_holder(fd):
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode())
        return f"pid {info['pid']} on {info['host']}, started {info['started']}: {info['command']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "a run that has not yet said who it is"


def check_target(out, case, overwrite=False):
    """Refuse to write ``out`` over the case file, or over an existing file that is not
    an output of ``case`` (unless ``overwrite``).

    Raises:
        UserError: naming what the file is and what to do.
    """
    out = Path(out)
    if case.path is not None and out.exists() and out.resolve() == Path(case.path).resolve():
        raise UserError(f"--out {out}: is the case file itself; give the output file another name")
    if overwrite or not out.exists():
        return
    stored = stored_case(out)
    if stored is not None and stored.strip() == case.to_toml().strip():
        return  # a run of this case again: its file is replaced
    what = ("a gridwaves output of another case (or other --set values)" if stored is not None
            else "not a gridwaves output file")  # fmt: skip
    raise UserError(f"--out {out}: exists and is {what}; give another --out, or pass --overwrite to replace it")


def stored_case(path):
    """The ``case`` attribute of a gridwaves output file, or None for any other file."""
    import netCDF4

    try:
        with netCDF4.Dataset(path, "r") as ds:
            case = getattr(ds, "case", None)
    except (OSError, RuntimeError, ValueError):
        return None
    return case if isinstance(case, str) else None
