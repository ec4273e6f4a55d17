"""A frame's device arrays to the host without stalling the step.

Each field is first copied once on its device, cut to the output's window and already
in file order ((z, y, x), or (y, x) for a surface field): one small kernel per field,
launched in the solver's stream, so the next step may overwrite the solver's buffers at
once. On a CUDA device these snapshots then go to pinned host memory on a stream of
their own, which waits for the snapshots and nothing else; the writer thread waits for
that copy (``HostFrame.wait``) before it writes, making no other CUDA call. On the CPU the
snapshot is already the host copy.

The snapshots and their host buffers are reused: a set per frame in flight, handed back
by the writer thread once its frame is in the file.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import warp as wp

POLL_SECONDS = 2e-4  # between looks at a frame's copy to the host (it takes milliseconds)


@wp.kernel
def volume_in_file_order(src: wp.array3d(dtype=Any), x0: int, y0: int, z0: int, dst: wp.array3d(dtype=Any)):
    k, j, i = wp.tid()
    dst[k, j, i] = src[x0 + i, y0 + j, z0 + k]


@wp.kernel
def surface_in_file_order(src: wp.array2d(dtype=Any), x0: int, y0: int, dst: wp.array2d(dtype=Any)):
    j, i = wp.tid()
    dst[j, i] = src[x0 + i, y0 + j]


class HostFrame:
    """One frame's fields on their way to the host: ``fields`` (name -> NumPy view of a
    host buffer, in file order) hold their values once ``wait()`` returns."""

    def __init__(self, fields, device, event, release):
        self.fields = fields
        self._device = device
        self._event = event
        self._release = release

    def wait(self):
        if self._event is not None:
            # the device's context on this thread only (wp.ScopedDevice would change Warp's
            # default device for every thread); the event polled, as synchronize_event
            # refuses while the solver's thread records a graph on the device
            self._device.make_current()
            while not self._event.is_complete:
                time.sleep(POLL_SECONDS)
            self._event = None

    def release(self):
        """Hand the buffers back for a later frame (after the frame is written)."""
        if self._release is not None:
            self._release()
            self._release = None


class HostCopies:
    """Snapshots and host copies of frames of one output on one device (see the module docstring).

    Args:
        device: the Warp device the fields are on.
        window: the (x, y, z) index ranges the output writes.
    """

    def __init__(self, device, window):
        self.device = wp.get_device(device)
        self.window = window
        self._stream = wp.Stream(self.device) if self.device.is_cuda else None
        self._free = []  # buffer sets of written frames: {name: (snapshot, host buffer)}
        self._lock = threading.Lock()

    def take(self, arrays):
        """Start the copies of ``arrays`` (name -> Warp array in solver order on the device,
        (nx, ny, nz) or a surface field (nx, ny)); returns a ``HostFrame``."""
        shapes = {name: (self._file_shape(a.ndim), a.dtype) for name, a in arrays.items()}
        buffers = self._buffers(shapes)
        starts = [w.start for w in self.window]
        for name, a in arrays.items():
            snapshot = buffers[name][0]
            kernel = volume_in_file_order if a.ndim == 3 else surface_in_file_order
            wp.launch(kernel, dim=snapshot.shape, inputs=[a, *starts[: a.ndim]], outputs=[snapshot], device=self.device)
        event = None
        if self._stream is not None:
            self._stream.wait_stream(wp.get_stream(self.device))
            for snapshot, host in buffers.values():
                wp.copy(host, snapshot, stream=self._stream)
            event = self._stream.record_event()
        fields = {name: host.numpy() for name, (_, host) in buffers.items()}
        return HostFrame(fields, self.device, event, lambda: self._give_back(buffers))

    def _file_shape(self, ndim):
        sizes = [w.stop - w.start for w in self.window[:ndim]]
        return tuple(reversed(sizes))

    def _buffers(self, shapes):
        with self._lock:
            for k, buffers in enumerate(self._free):
                if {name: (s.shape, s.dtype) for name, (s, _) in buffers.items()} == shapes:
                    return self._free.pop(k)
        buffers = {}
        for name, (shape, dtype) in shapes.items():
            snapshot = wp.empty(shape, dtype=dtype, device=self.device)
            host = snapshot if self._stream is None else wp.empty(shape, dtype=dtype, device="cpu", pinned=True)
            buffers[name] = (snapshot, host)
        return buffers

    def _give_back(self, buffers):
        with self._lock:
            self._free.append(buffers)
