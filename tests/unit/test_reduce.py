"""The block reductions: every value counted once, whatever the length and the chunking."""

import numpy as np
import pytest

from gridwaves import reduce
from gridwaves.device import init_warp

wp = init_warp()
DEVICE = "cpu"

# lengths at the chunk edges, and one above MAX_BLOCKS * MIN_CHUNK, where the chunks grow
LENGTHS = [1, reduce.MIN_CHUNK - 1, reduce.MIN_CHUNK, reduce.MIN_CHUNK + 1, 300_001,
           reduce.MAX_BLOCKS * reduce.MIN_CHUNK + 7]  # fmt: skip


@pytest.mark.parametrize("n", LENGTHS)
def test_sum_and_dot_count_every_value_once(n):
    rng = np.random.default_rng(n)
    a = rng.uniform(0.5, 1.5, n).astype(np.float32)
    b = rng.uniform(-1.0, 1.0, n).astype(np.float32)
    out = wp.zeros(2, dtype=wp.float64, device=DEVICE)
    reduce.total(wp.array(a, device=DEVICE), out[0:1])
    reduce.dot(wp.array(a, device=DEVICE), wp.array(b, device=DEVICE), out[1:2])
    total, dot = out.numpy()
    assert total == pytest.approx(a.astype(np.float64).sum(), rel=1e-12)
    assert dot == pytest.approx(np.dot(a.astype(np.float64), b.astype(np.float64)), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("n", LENGTHS)
def test_max_norm_finds_the_largest_vector_anywhere(n):
    v = np.zeros((n, 3), dtype=np.float32)
    v[:, 0] = 1.0
    v[n - 1] = (0.0, 3.0, 4.0)  # the last value: in the last chunk, wherever it ends
    out = wp.zeros(1, dtype=wp.float32, device=DEVICE)
    reduce.max_norm(wp.array(v, dtype=wp.vec3, device=DEVICE), out)
    assert out.numpy()[0] == pytest.approx(5.0)


def test_chunks_cover_the_array_within_the_block_cap():
    for n in LENGTHS + [10**8]:
        blocks, chunk = reduce.chunks(n)
        assert 1 <= blocks <= reduce.MAX_BLOCKS
        assert blocks * chunk >= n > (blocks - 1) * chunk
        assert chunk >= min(n, reduce.MIN_CHUNK)
