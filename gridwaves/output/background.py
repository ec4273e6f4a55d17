"""Frames written on a background thread, so that a step does not wait for the file.

netCDF4 (HDF5) is not thread-safe, so one thread per process, started on first use,
makes every NetCDF call of every output: their frames, in the order they were handed
over, and the few other calls (a file's creation, a history line) run there through
``on_writer``. A frame is handed over as host arrays (``Frame``); the queue holds at most
``QUEUE_FRAMES`` of them, and a frame handed over beyond that waits for room, which
bounds the host memory that frames in flight take.

Each output has its ``Lane``. A frame that cannot be written stops its lane: that frame
and every later one of the output stay in the lane as host payloads (``held``), and the
error is raised in the main thread at the output's next frame or drain. A checkpoint
keeps the held frames, and the run that goes on (the next ``run()``, or a resume) writes
them first, in order, so the file ends as an uninterrupted run's would.
"""

from __future__ import annotations

import atexit
import os
import queue
import threading
import time as _time
from dataclasses import dataclass, field

import numpy as np

QUEUE_FRAMES = 3  # frames waiting for the writer at most (each a full frame of host memory)


@dataclass
class Frame:
    """One frame on its way to the file, on the host.

    Attributes:
        time: simulated time (s).
        fields: name -> array in solver order (cut to the window already with ``cut_already``).
        diagnostics: the frame's ``DIAGNOSTICS`` values.
        series: the series' samples since the previous frame: [(time, {name: values})].
        particles: "position" and "velocity" (N, 3) arrays, or None.
        since: an averaged output's start of the frame's interval (s).
        cut_already: the fields are cut to the output's window.
        copies: more fields, on their way from the device (``gridwaves.output.host_copies.HostFrame``):
            cut and in file order once ``arrive()`` has returned.
        file_order: the names of the fields already cut and in file order.
    """

    time: float
    fields: dict
    diagnostics: dict
    series: list = field(default_factory=list)
    particles: dict | None = None
    since: float | None = None
    cut_already: bool = False
    copies: object = None
    file_order: tuple = ()

    def arrive(self):
        """Wait for the fields copied from the device, and take them into ``fields``."""
        if self.copies is not None and not self.file_order:
            self.copies.wait()
            self.fields = {**self.fields, **self.copies.fields}
            self.file_order = tuple(self.copies.fields)

    def release(self):
        """Hand the host buffers of the device copies back (the frame is written)."""
        if self.copies is not None:
            self.copies.release()
            self.copies = None

    def meta(self):
        """The frame without its arrays, JSON-ready (a checkpoint keeps the arrays beside it)."""
        return {"time": self.time, "fields": sorted(self.fields), "particles": self.particles is not None,
                "diagnostics": {k: None if v is None else float(v) for k, v in self.diagnostics.items()},
                "series": series_to_json(self.series),
                "since": self.since, "cut_already": self.cut_already, "file_order": list(self.file_order)}  # fmt: skip

    def arrays(self):
        """The frame's arrays by name (particles as ``particles.position``, ``particles.velocity``)."""
        out = dict(self.fields)
        if self.particles is not None:
            out.update({f"particles.{k}": self.particles[k] for k in ("position", "velocity")})
        return out

    @classmethod
    def from_saved(cls, meta, arrays):
        """The frame of a ``meta()`` and its ``arrays()``."""
        particles = None
        if meta["particles"]:
            particles = {k: arrays[f"particles.{k}"] for k in ("position", "velocity")}
        return cls(meta["time"], {k: arrays[k] for k in meta["fields"]}, dict(meta["diagnostics"]),
                   series_from_json(meta["series"]),
                   particles, meta["since"], meta["cut_already"], file_order=tuple(meta["file_order"]))  # fmt: skip


def series_from_json(rows):
    """Series rows [(time, {name: values})] with float32 arrays, from their JSON form (or from
    rows of other arrays)."""
    return [(float(t), {k: np.asarray(v, dtype=np.float32) for k, v in row.items()}) for t, row in rows]


def series_to_json(rows):
    """The JSON form of series rows (``series_from_json`` reads it back)."""
    return [(t, {k: [float(x) for x in v] for k, v in row.items()}) for t, row in rows]


class Lane:
    """One output's frames on the writer thread.

    Args:
        write: ``write(frame)`` writes one ``Frame`` (on the writer thread); it raises
            ``OutputError`` when the frame cannot be written.

    Attributes:
        held: frames that a failed write stopped, oldest first: written first when the run goes on.
        seconds: the writer thread's seconds per frame written, latest last (``gridwaves bench``).
    """

    def __init__(self, write):
        self._write = write
        self.held = []
        self.seconds = []
        self._queued = 0  # handed over, not yet taken by the thread
        self._error = None
        self._reported = False

    def submit(self, frame):
        """Hand a frame over (it waits for room in the queue when that is full)."""
        writer = _writer()
        with writer.idle:
            self._queued += 1
        try:
            writer.queue.put((self, frame))
        except BaseException:  # Ctrl-C while it waited for room: the frame was not queued
            with writer.idle:
                self._queued -= 1
            raise

    def wait(self):
        """Block until the thread has taken every frame handed over (written or held)."""
        writer = _writer()
        with writer.idle:
            writer.idle.wait_for(lambda: self._queued == 0)

    def drain(self):
        """``wait()``, then raise a failed write not yet raised (once; its frames stay held)."""
        self.wait()
        if self._error is not None and not self._reported:
            self._reported = True
            raise self._error

    def raise_failure(self):
        """Raise a failed write the thread has met and not yet raised; waits only then (for the
        frames queued behind it to be held)."""
        if self._error is not None and not self._reported:
            self.drain()

    def resubmit(self):
        """Hand the held frames over again (the cause may be gone), first, in order (call
        it once the failure is raised: ``raise_failure``)."""
        if self._error is not None:
            self.wait()  # the thread still holds the frames queued behind the failure
        held, self.held = self.held, []
        self._error, self._reported = None, False
        for frame in held:
            self.submit(frame)

    def drop(self):
        """Forget held frames and a failure (a rewind to before them, or a restart)."""
        self.wait()
        for frame in self.held:
            frame.arrive()  # no copy from the device may still write into buffers about to be freed
        self.held, self._error, self._reported = [], None, False

    def _take(self, frame):
        """On the writer thread: write ``frame``, or hold it behind a failure."""
        if self._error is None:
            t0 = _time.perf_counter()
            try:
                self._write(frame)
                self.seconds.append(_time.perf_counter() - t0)
                return
            except Exception as exc:  # noqa: BLE001 - raised again in the main thread
                self._error = exc
        self.held.append(frame)


class _Writer:
    """The writer thread and its queue (one per process: ``_writer()``)."""

    def __init__(self):
        self.queue = queue.Queue(maxsize=QUEUE_FRAMES)
        self.idle = threading.Condition()
        self.thread = threading.Thread(target=self._serve, name="gridwaves-frame-writer", daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            lane, job = self.queue.get()
            try:
                job() if lane is None else lane._take(job)
            finally:
                if lane is not None:
                    with self.idle:
                        lane._queued -= 1
                        self.idle.notify_all()
            # the last job and its frame are not kept alive while the thread waits for the next
            lane = job = None


_lock = threading.Lock()
_the_writer = None


def _forget_in_child():
    """A forked child has no writer thread (only the forking thread is copied): it starts its own."""
    global _lock, _the_writer
    _lock, _the_writer = threading.Lock(), None


os.register_at_fork(after_in_child=_forget_in_child)


def _writer():
    global _the_writer
    with _lock:
        if _the_writer is None:
            _the_writer = _Writer()
        return _the_writer


def on_writer(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` run on the writer thread (any NetCDF call of this process goes
    there), after the frames handed over before it; returns its result or raises its error."""
    if threading.current_thread() is _writer().thread:
        return fn(*args, **kwargs)
    done = threading.Event()
    result = {}

    def job():
        try:
            result["value"] = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - raised again in the caller
            result["error"] = exc
        finally:
            done.set()

    _writer().queue.put((None, job))
    done.wait()
    if "error" in result:
        raise result["error"]
    return result.get("value")


@atexit.register
def _finish():
    """At exit, the frames still queued reach their files (the thread is a daemon)."""
    if _the_writer is not None and _the_writer.thread.is_alive():
        on_writer(lambda: None)
