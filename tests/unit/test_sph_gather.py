"""The neighbour loops' unchecked loads (gridwaves.sph.gather) read what Warp's indexing reads."""

import numpy as np

from gridwaves.device import init_warp
from gridwaves.sph.gather import list_entry, load_float, load_vec3, load_vec4, load_xyz, store_list_entry

wp = init_warp()


@wp.kernel
def read_through_gather(
    lists: wp.array2d(dtype=int),
    scalars: wp.array(dtype=float),
    vectors: wp.array(dtype=wp.vec3),
    padded: wp.array(dtype=wp.vec4),
    k: int,
    entry: wp.array(dtype=int),
    scalar: wp.array(dtype=float),
    vector: wp.array(dtype=wp.vec3),
    quad: wp.array(dtype=wp.vec4),
    xyz: wp.array(dtype=wp.vec3),
    copy: wp.array2d(dtype=int),
):
    i = wp.tid()
    j = list_entry(lists, k, i)
    entry[i] = j
    scalar[i] = load_float(scalars, j)
    vector[i] = load_vec3(vectors, j)
    quad[i] = load_vec4(padded, j)
    xyz[i] = load_xyz(padded, j)
    store_list_entry(copy, k, i, j)


def test_gathers_read_the_elements_that_indexing_reads():
    rng = np.random.default_rng(3)
    n, cap, k = 37, 5, 3
    lists = rng.integers(0, n, (cap, n)).astype(np.int32)  # neighbour-major, as NeighbourLists
    scalars = rng.normal(size=n).astype(np.float32)
    vectors = rng.normal(size=(n, 3)).astype(np.float32)
    padded = rng.normal(size=(n, 4)).astype(np.float32)
    out = {name: wp.zeros(n, dtype=t, device="cpu") for name, t in
           [("entry", int), ("scalar", float), ("vector", wp.vec3), ("quad", wp.vec4), ("xyz", wp.vec3)]}  # fmt: skip
    copy = wp.full((cap, n), -1, dtype=int, device="cpu")
    wp.launch(read_through_gather, dim=n,
              inputs=[wp.array(lists, dtype=int, device="cpu"), wp.array(scalars, dtype=float, device="cpu"),
                      wp.array(vectors, dtype=wp.vec3, device="cpu"), wp.array(padded, dtype=wp.vec4, device="cpu"),
                      k, *out.values(), copy], device="cpu")  # fmt: skip
    j = lists[k]
    assert np.array_equal(out["entry"].numpy(), j)
    assert np.array_equal(out["scalar"].numpy(), scalars[j])
    assert np.array_equal(out["vector"].numpy(), vectors[j])
    assert np.array_equal(out["quad"].numpy(), padded[j])
    assert np.array_equal(out["xyz"].numpy(), padded[j, :3])
    written = copy.numpy()
    assert np.array_equal(written[k], j) and np.all(np.delete(written, k, axis=0) == -1)
