"""Block reductions in Warp: sums and dot products accumulated in float64, and maxima.

``wp.utils.array_inner`` accumulates float32 in float32, which loses the digits a
pressure solve to 1e-5 needs on millions of cells. Each block here sums a chunk in
float64 registers, reduces across its threads with a tile sum and adds one value
per block to the result. The same code runs on the CPU, where a block is one thread.

Chunks: at least MIN_CHUNK values (4 a thread), at most MAX_BLOCKS blocks. Short arrays
get many blocks, since a thread's serial loads are what a sum of 250k values waits on;
long ones get few atomics on the one result.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

BLOCK = 256
MIN_CHUNK = 4 * BLOCK
MAX_BLOCKS = 1024


@wp.kernel
def _dot(a: wp.array(dtype=wp.float32), b: wp.array(dtype=wp.float32), chunk: int, out: wp.array(dtype=wp.float64)):
    blk, lane = wp.tid()
    stride = wp.block_dim()
    start = blk * chunk
    stop = wp.min(start + chunk, a.shape[0])
    acc = wp.float64(0.0)
    i = start + lane
    while i < stop:
        acc += wp.float64(a[i]) * wp.float64(b[i])
        i += stride
    wp.tile_atomic_add(out, wp.tile_sum(wp.tile(acc)))


@wp.kernel
def _max_norm_vec3(a: wp.array(dtype=wp.vec3), chunk: int, out: wp.array(dtype=wp.float32)):
    blk, lane = wp.tid()
    stride = wp.block_dim()
    start = blk * chunk
    stop = wp.min(start + chunk, a.shape[0])
    acc = float(0.0)
    i = start + lane
    while i < stop:
        acc = wp.max(acc, wp.length(a[i]))
        i += stride
    m = wp.tile_max(wp.tile(acc))
    if lane == 0:
        wp.atomic_max(out, 0, m[0])


def chunks(n):
    """(blocks, chunk) for n values."""
    blocks = min(MAX_BLOCKS, max(1, n // MIN_CHUNK))
    return blocks, (n + blocks - 1) // blocks


def dot(a, b, out):
    """out[0] += sum(a * b), in float64; a and b flat float32 arrays (zero ``out`` first)."""
    blocks, chunk = chunks(a.shape[0])
    wp.launch_tiled(_dot, dim=[blocks], inputs=[a, b, chunk, out], block_dim=BLOCK, device=a.device)


def max_norm(a, out):
    """out[0] = max(out[0], max |a_i|) for a vec3 array."""
    blocks, chunk = chunks(a.shape[0])
    wp.launch_tiled(_max_norm_vec3, dim=[blocks], inputs=[a, chunk, out], block_dim=BLOCK, device=a.device)


@wp.kernel
def _sum(a: wp.array(dtype=wp.float32), chunk: int, out: wp.array(dtype=wp.float64)):
    blk, lane = wp.tid()
    stride = wp.block_dim()
    start = blk * chunk
    stop = wp.min(start + chunk, a.shape[0])
    acc = wp.float64(0.0)
    i = start + lane
    while i < stop:
        acc += wp.float64(a[i])
        i += stride
    wp.tile_atomic_add(out, wp.tile_sum(wp.tile(acc)))


def total(a, out):
    """out[0] += sum(a), in float64, for a flat float32 array (zero ``out`` first)."""
    blocks, chunk = chunks(a.shape[0])
    wp.launch_tiled(_sum, dim=[blocks], inputs=[a, chunk, out], block_dim=BLOCK, device=a.device)
