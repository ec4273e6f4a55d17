"""The writer's cost per frame as the file grows: ``python -m gridwaves.output.write_bench OUT.nc``.

Frames of a 3D tank of 250 x 156 cells by ``--nz`` (10) high: eta, h and the crossings,
and a velocity field (4.5 MiB at 10 cells high) that is smooth, with a thousandth of noise
and air (missing) in its top 40 %, go through ``NetCDFWriter.write_frame`` one after
another, ``--frames`` (200) of them, with five gauge rows each. It prints the mean and
median milliseconds per frame, those of the first and last 20 frames, and the file's size.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

CASE = """
title = "writer benchmark"
[domain]
dimensions = 3
length = 4.0
width = 2.496
height = {height}
cell_size = 0.016
[water]
level = {level}
[time]
duration = 1000.0
max_dt = 0.01
[output]
interval = 0.05
fields = ["eta", "h", "velocity"]
gauges = [[1.0, 1.0], [2.0, 1.0]]
"""


def frame(shape, t, rng):
    """One frame's arrays in solver order (x, y, z)."""
    nx, ny, nz = shape
    x = np.linspace(0.0, 4.0, nx)[:, None, None]
    y = np.linspace(0.0, 2.5, ny)[None, :, None]
    z = np.linspace(0.0, 1.0, nz)[None, None, :]
    u = (np.sin(2 * x - t) * np.cos(y) * (1 + z) + 1e-3 * rng.standard_normal(shape)).astype(np.float32)
    u[:, :, int(0.6 * nz) :] = np.nan
    eta = 0.05 * np.sin(2 * x[..., 0] - t) * np.cos(y[..., 0])
    return {"eta": eta.astype(np.float32), "h": (0.1 + eta).astype(np.float32),
            "surface_crossings": np.ones((nx, ny), np.int16), "u": u, "v": 0.5 * u, "w": -0.2 * u}  # fmt: skip


def main(argv=None):
    from ..case import case_from_toml
    from .netcdf import NetCDFWriter

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="the file to write (replaced)")
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--nz", type=int, default=10, help="cells high")
    args = parser.parse_args(argv)
    case = case_from_toml(CASE.format(height=0.016 * args.nz, level=0.0096 * args.nz))
    writer = NetCDFWriter(args.out, case, "grid", "cpu", case.spec.output.fields, command="write_bench")
    shape = case.spec.domain.shape
    rng = np.random.default_rng(0)
    seconds = []
    for k in range(args.frames):
        t = 0.05 * k
        series = [(t - 0.05 + 0.01 * j, {"gauge_eta": np.array([0.01 * j, 0.02], np.float32)}) for j in range(5)]
        arrays = frame(shape, t, rng)
        began = time.perf_counter()
        writer.write_frame(t, arrays, {"steps": 5 * k, "max_speed": 1.0}, series)
        seconds.append(time.perf_counter() - began)
    ms = 1e3 * np.array(seconds)
    raw = sum(arrays[name].nbytes for name in ("u", "v", "w")) / 2**20
    print(f"{args.frames} frames of {shape[0]} x {shape[1]} x {shape[2]} (velocity {raw:.1f} MiB): "
          f"{ms.mean():.1f} ms per frame (median {np.median(ms):.1f}; first 20 {ms[:20].mean():.1f}, "
          f"last 20 {ms[-20:].mean():.1f}); file {os.path.getsize(args.out) / 2**20:.0f} MiB")  # fmt: skip


if __name__ == "__main__":
    main()
