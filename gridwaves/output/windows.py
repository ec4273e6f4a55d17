"""The cells an output writes: the whole grid, a region (a box of cells) or a slice (one plane).

A window is three index ranges in solver order (x, y, z). A region keeps the cells
whose centres lie in its box; a slice keeps the layer of cells whose centres are
nearest to its plane. Surface fields (eta, h: one value per column) are cut along x
and y only, so a z slice keeps them whole.
"""

from __future__ import annotations

import numpy as np

AXES = "xyz"


def cell_window(case, output=None):
    """The (x, y, z) index ranges (``slice`` objects) that ``output`` (an ``Output`` table,
    or None: the whole grid) writes of the case's grid."""
    dom = case.spec.domain
    shape = dom.shape
    window = [slice(0, n) for n in shape]
    h = dom.cell_size
    if output is not None and output.region is not None:
        axes = "xz" if dom.dimensions == 2 else AXES
        for a, lo, hi in zip(axes, output.region.min, output.region.max):
            k = AXES.index(a)
            centres = (np.arange(shape[k]) + 0.5) * h
            inside = np.nonzero((centres >= lo) & (centres <= hi))[0]
            window[k] = slice(int(inside[0]), int(inside[-1]) + 1)
    if output is not None and output.slice is not None:
        a, at = output.slice.axis
        k = AXES.index(a)
        i = int(np.clip(np.floor(at / h), 0, shape[k] - 1))
        window[k] = slice(i, i + 1)
    return tuple(window)


def cut(a, window, staggered=None):
    """A field in solver order, (nx, ny, nz) or a surface field (nx, ny), cut to ``window``;
    ``staggered``: the axis (0, 1, 2) of a face field, which has the window's cells' n + 1 faces along it."""
    a = np.asarray(a)
    window = list(window[: a.ndim])
    if staggered is not None:
        window[staggered] = slice(window[staggered].start, window[staggered].stop + 1)
    return a[tuple(window)]
