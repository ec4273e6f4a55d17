"""The CPU pressure solver: the stencil assembled into a scipy sparse matrix and solved by
conjugate gradients preconditioned with a pyamg smoothed-aggregation hierarchy.

On one CPU core this beats running the Warp MGPCG on Warp's CPU backend, which is
single-threaded and scalar; the Warp solver still runs there for tests.
"""

from __future__ import annotations

import numpy as np
import pyamg
import scipy.sparse as sp


def assemble(diag, cx, cy, cz):
    """CSR matrix over the cells with a non-zero diagonal, and their flat indices.

    Args:
        diag, cx, cy, cz: (nx, ny, nz) stencil arrays (see gridwaves.grid.pressure).
    """
    shape = diag.shape
    flat = diag.ravel()
    cells = np.flatnonzero(flat)
    index = np.full(flat.size, -1, dtype=np.int64)
    index[cells] = np.arange(cells.size)
    rows, cols, vals = [index[cells]], [index[cells]], [flat[cells]]
    strides = (shape[1] * shape[2], shape[2], 1)
    for coupling, stride in zip((cx, cy, cz), strides):
        c = coupling.ravel()
        src = np.flatnonzero(c)
        dst = src + stride
        a, b = index[src], index[dst]
        keep = (a >= 0) & (b >= 0)
        a, b, v = a[keep], b[keep], -c[src][keep]
        rows += [a, b]
        cols += [b, a]
        vals += [v, v]
    A = sp.csr_matrix((np.concatenate(vals).astype(np.float64), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(cells.size, cells.size))  # fmt: skip
    return A, cells


def solve(diag, cx, cy, cz, b, x0, tol, max_iterations):
    """Solve the stencil system on the host; returns (x (same shape as b), iterations, relative residual)."""
    A, cells = assemble(diag, cx, cy, cz)
    x = np.zeros(b.size, dtype=np.float64)
    if cells.size == 0:
        return x.reshape(b.shape).astype(np.float32), 0, 0.0
    rhs = b.ravel()[cells].astype(np.float64)
    bnorm = np.linalg.norm(rhs)
    if bnorm == 0.0:
        return x.reshape(b.shape).astype(np.float32), 0, 0.0
    ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_coarse=200)
    residuals = []
    sol = ml.solve(rhs, x0=x0.ravel()[cells].astype(np.float64), tol=tol, maxiter=max_iterations, accel="cg",
                   residuals=residuals)  # fmt: skip
    x[cells] = sol
    rel = float(np.linalg.norm(rhs - A @ sol) / bnorm)
    return x.reshape(b.shape).astype(np.float32), max(len(residuals) - 1, 0), rel
